"""Tests for sphkit.io.swift: SWIFT initial conditions, parameter files, snapshots.

SWIFT itself is not available here: the files are checked against the layout
SWIFT's documentation and source describe (see sphkit/io/swift.py), through
h5py and swiftsimio round trips.
"""
import math
import os
import re
import shutil

import numpy as np
import pytest

h5py = pytest.importorskip("h5py")

from sphkit.errors import OutputError, ParameterError  # noqa: E402
from sphkit.io import swift as sw  # noqa: E402
from sphkit.io.swift import (read_swift_snapshot, swift_h_factor,  # noqa: E402
                             write_swift_ics, write_swift_parameters)

EARTH = {"length": 6.371e8, "mass": 5.972e27, "time": 1.0}   # R_earth, M_earth, s
G_CGS_TEST = 6.674e-8
GAMMA_CUBIC_3D = 1.825742  # SWIFT src/kernel_hydro.h


def particles(seed, n=64, dim=3, centre=(-3.0, 2.0, 0.5)):
    print(f"seed={seed}")
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, dim)) + np.asarray(centre[:dim])
    return dict(x=x, v=rng.normal(size=(n, dim)), m=rng.random(n) + 0.5,
                h=0.1 + 0.05 * rng.random(n), u=rng.random(n) * 3.0)


def leftovers(directory):
    return [f for f in os.listdir(directory) if ".tmp-" in f]


# ----------------------------------------------------------------------------------------
# h5py round trip
def test_ics_layout_and_values_through_h5py(tmp_path):
    p = particles(seed=11)
    n = p["x"].shape[0]
    rng = np.random.default_rng(12)
    ids = rng.permutation(np.arange(1000, 1000 + n))
    rho = rng.random(n) + 1.0
    mat = np.where(rng.random(n) < 0.5, 400, 402)
    path = write_swift_ics(tmp_path / "ics.hdf5", **p, ids=ids, rho=rho, material_ids=mat,
                           units=EARTH, time=0.25)
    assert path == tmp_path / "ics.hdf5"
    assert leftovers(tmp_path) == []

    with h5py.File(path, "r") as f:
        assert {"Header", "Units", "PartType0"} <= set(f)
        hdr = f["Header"].attrs
        expect = {  # name: (dtype, shape)
            "BoxSize": (np.float64, (3,)),
            "NumPart_ThisFile": (np.int64, (7,)),
            "NumPart_Total": (np.uint32, (7,)),
            "NumPart_Total_HighWord": (np.uint32, (7,)),
            "MassTable": (np.float64, (7,)),
            "Flag_Entropy_ICs": (np.uint32, (7,)),
            "NumFilesPerSnapshot": (np.int32, (1,)),
            "Dimension": (np.int32, (1,)),
            "Time": (np.float64, (1,)),
            "sphkit_shift": (np.float64, (3,)),
        }
        for name, (dtype, shape) in expect.items():
            assert name in hdr, name
            assert hdr[name].dtype == dtype, name
            assert hdr[name].shape == shape, name
        np.testing.assert_array_equal(hdr["NumPart_ThisFile"], [n, 0, 0, 0, 0, 0, 0])
        np.testing.assert_array_equal(hdr["NumPart_Total"], [n, 0, 0, 0, 0, 0, 0])
        np.testing.assert_array_equal(hdr["NumPart_Total_HighWord"], np.zeros(7))
        np.testing.assert_array_equal(hdr["MassTable"], np.zeros(7))
        np.testing.assert_array_equal(hdr["Flag_Entropy_ICs"], np.zeros(7))
        assert hdr["NumFilesPerSnapshot"][0] == 1
        assert hdr["Dimension"][0] == 3
        assert hdr["Time"][0] == 0.25

        units = f["Units"].attrs
        for attr, value in (("Unit length in cgs (U_L)", EARTH["length"]),
                            ("Unit mass in cgs (U_M)", EARTH["mass"]),
                            ("Unit time in cgs (U_t)", EARTH["time"]),
                            ("Unit current in cgs (U_I)", 1.0),
                            ("Unit temperature in cgs (U_T)", 1.0)):
            assert units[attr].shape == (1,) and units[attr][0] == value, attr

        box = hdr["BoxSize"]
        shift = hdr["sphkit_shift"]
        assert box[0] == box[1] == box[2] > 0  # a cube
        g = f["PartType0"]
        datasets = {"Coordinates": (np.float64, (n, 3)), "Velocities": (np.float64, (n, 3)),
                    "Masses": (np.float64, (n,)), "SmoothingLength": (np.float64, (n,)),
                    "InternalEnergy": (np.float64, (n,)), "ParticleIDs": (np.uint64, (n,)),
                    "Density": (np.float64, (n,)), "MaterialIDs": (np.int32, (n,))}
        assert set(g) == set(datasets)
        for name, (dtype, shape) in datasets.items():
            assert g[name].dtype == dtype and g[name].shape == shape, name
            # the attributes SWIFT writes in snapshots (swiftsimio reads them)
            for a in ("U_M exponent", "U_L exponent", "U_t exponent", "U_I exponent",
                      "U_T exponent", "a-scale exponent", "Description"):
                assert a in g[name].attrs, (name, a)
        assert g["Coordinates"].attrs["U_L exponent"][0] == 1
        assert g["Velocities"].attrs["U_t exponent"][0] == -1
        assert g["InternalEnergy"].attrs["U_L exponent"][0] == 2
        assert g["Density"].attrs["U_L exponent"][0] == -3
        assert g["Masses"].attrs["U_M exponent"][0] == 1

        pos = g["Coordinates"][()]
        assert (pos >= 0).all() and (pos < box).all()   # SWIFT needs 0 <= x < L
        np.testing.assert_allclose(pos - shift, p["x"], rtol=0, atol=1e-13 * box[0])
        # centred: the cloud's midpoint sits in the middle of the box
        np.testing.assert_allclose(0.5 * (pos.min(0) + pos.max(0)), 0.5 * box, rtol=1e-13)
        # the box has room beyond the particles: at least one kernel support H = 2 h_max
        assert ((pos.min(0) >= 2 * p["h"].max()) & (box - pos.max(0) >= 2 * p["h"].max())).all()
        np.testing.assert_array_equal(g["Velocities"][()], p["v"])
        np.testing.assert_array_equal(g["Masses"][()], p["m"])
        np.testing.assert_array_equal(g["InternalEnergy"][()], p["u"])
        np.testing.assert_allclose(g["SmoothingLength"][()], p["h"] * 2.0 / GAMMA_CUBIC_3D,
                                   rtol=1e-15)
        np.testing.assert_array_equal(g["ParticleIDs"][()], ids)
        np.testing.assert_array_equal(g["Density"][()], rho)
        np.testing.assert_array_equal(g["MaterialIDs"][()], mat)
        meta = f["ICs_parameters"].attrs   # SWIFT copies this group into its snapshots
        np.testing.assert_array_equal(meta["sphkit_shift"], shift)
        assert meta["sphkit_kernel_gamma"][0] == GAMMA_CUBIC_3D

    back = read_swift_snapshot(path, reader="h5py")
    assert back["reader"] == "h5py"
    assert back["n"] == n and back["dim"] == 3
    np.testing.assert_allclose(back["x"], p["x"], rtol=0, atol=1e-13 * box[0])
    np.testing.assert_array_equal(back["v"], p["v"])
    np.testing.assert_array_equal(back["m"], p["m"])
    np.testing.assert_allclose(back["h"], p["h"], rtol=1e-15)
    assert back["h_convention"] == "sphkit"
    np.testing.assert_array_equal(back["u"], p["u"])
    np.testing.assert_array_equal(back["rho"], rho)
    np.testing.assert_array_equal(back["ids"], ids)
    np.testing.assert_array_equal(back["material_ids"], mat)
    np.testing.assert_array_equal(back["shift"], shift)
    np.testing.assert_array_equal(back["box_size"], box)
    assert back["time"] == 0.25
    assert back["units"] == {**EARTH, "current": 1.0, "temperature": 1.0}


def test_default_ids_optional_fields_and_swift_h_convention(tmp_path):
    p = particles(seed=21, n=10)
    path = write_swift_ics(tmp_path / "a.hdf5", **p, units=EARTH, h_convention="swift")
    with h5py.File(path, "r") as f:
        g = f["PartType0"]
        np.testing.assert_array_equal(g["ParticleIDs"][()], np.arange(1, 11))
        assert "Density" not in g and "MaterialIDs" not in g
        np.testing.assert_array_equal(g["SmoothingLength"][()], p["h"])   # unchanged
    back = read_swift_snapshot(path)
    assert back["h_convention"] == "swift"
    np.testing.assert_array_equal(back["h"], p["h"])
    assert "rho" not in back and "material_ids" not in back
    # told the kernel, the reader converts a SWIFT h to sphkit's
    conv = read_swift_snapshot(path, kernel="cubic")
    np.testing.assert_allclose(conv["h"], p["h"] * GAMMA_CUBIC_3D / 2.0, rtol=1e-15)


def test_given_box_origin_and_periodic(tmp_path):
    print("seed=31")
    rng = np.random.default_rng(31)
    n = 40
    x = rng.random((n, 3)) * 2.0 - 1.0           # in [-1, 1)
    kw = dict(v=np.zeros((n, 3)), m=np.ones(n), h=np.full(n, 0.05), u=np.ones(n),
              units=EARTH)
    path = write_swift_ics(tmp_path / "p.hdf5", x, box_size=2.0, origin=[-1, -1, -1],
                           periodic=True, **kw)
    with h5py.File(path, "r") as f:
        np.testing.assert_array_equal(f["Header"].attrs["BoxSize"], [2.0, 2.0, 2.0])
        np.testing.assert_array_equal(f["Header"].attrs["sphkit_shift"], [1.0, 1.0, 1.0])
        np.testing.assert_allclose(f["PartType0/Coordinates"][()], x + 1.0, rtol=1e-15)
    # periodic without origin: particles must already be in [0, L)
    with pytest.raises(ParameterError, match=r"^x: .*origin="):
        write_swift_ics(tmp_path / "q.hdf5", x, box_size=2.0, periodic=True, **kw)
    path = write_swift_ics(tmp_path / "r.hdf5", x + 1.0, box_size=[2.0, 2.0, 2.0],
                           periodic=True, **kw)
    assert np.all(read_swift_snapshot(path)["shift"] == 0)
    # non-periodic box given: the cloud is centred in it
    path = write_swift_ics(tmp_path / "s.hdf5", x, box_size=10.0, **kw)
    with h5py.File(path, "r") as f:
        pos = f["PartType0/Coordinates"][()]
    np.testing.assert_allclose(0.5 * (pos.min(0) + pos.max(0)), 5.0, rtol=1e-14)


@pytest.mark.parametrize("dim", [1, 2])
def test_lower_dimensions(tmp_path, dim):
    p = particles(seed=40 + dim, n=30, dim=dim)
    path = write_swift_ics(tmp_path / "d.hdf5", **p, units=EARTH, dim=dim)
    gamma = {1: 1.732051, 2: 1.778002}[dim]
    with h5py.File(path, "r") as f:
        assert f["Header"].attrs["Dimension"][0] == dim
        pos = f["PartType0/Coordinates"][()]
        assert pos.shape == (30, 3)
        np.testing.assert_array_equal(pos[:, dim:], 0.0)
        np.testing.assert_allclose(f["PartType0/SmoothingLength"][()], p["h"] * 2 / gamma,
                                   rtol=1e-15)
    back = read_swift_snapshot(path)
    assert back["reader"] == "swiftsimio" and back["dim"] == dim
    np.testing.assert_allclose(back["x"][:, :dim], p["x"], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(back["x"][:, dim:], 0.0)
    np.testing.assert_allclose(back["h"], p["h"], rtol=1e-15)


def test_h_factor_matches_swift_neighbour_number():
    # SWIFT docs: resolution_eta 1.2348 ~ 48 neighbours, cubic spline 3D, (eta gamma)^3 4pi/3
    n_ngb = 4 * math.pi / 3 * (1.2348 * GAMMA_CUBIC_3D) ** 3
    assert abs(n_ngb - 48.0) < 0.05
    assert swift_h_factor("cubic", 3) == pytest.approx(2 / GAMMA_CUBIC_3D, rel=1e-15)
    assert swift_h_factor("quintic", 3) == pytest.approx(3 / 2.195775, rel=1e-15)
    with pytest.raises(ParameterError, match="wendland4"):
        swift_h_factor("wendland4", 1)    # SWIFT has no Wendland C4 in 1D


# ----------------------------------------------------------------------------------------
# swiftsimio
def test_ics_read_through_swiftsimio(tmp_path):
    swiftsimio = pytest.importorskip("swiftsimio")
    import unyt

    p = particles(seed=51, n=100)
    mat = np.full(100, 401)
    path = write_swift_ics(tmp_path / "ics.hdf5", **p, material_ids=mat, units=EARTH)
    with h5py.File(path, "r") as f:
        box = f["Header"].attrs["BoxSize"][()]
        stored = {k: f["PartType0"][k][()] for k in f["PartType0"]}

    data = swiftsimio.load(str(path))
    md = data.metadata
    assert md.n_gas == 100
    assert int(md.num_part[0]) == 100
    # masses in the file's units, exactly
    np.testing.assert_array_equal(data.gas.masses.v, p["m"])
    # and in cgs through unyt; swiftsimio rounds the unit to 5 significant figures
    # (swiftsimio.metadata.unit_types.find_nearest_base_unit), hence rtol 1e-5
    np.testing.assert_allclose(data.gas.masses.to("g").v, p["m"] * EARTH["mass"], rtol=1e-5)
    assert data.gas.masses.units.dimensions == unyt.dimensions.mass
    # units: exact in the metadata's raw dictionary, rounded in the unyt units
    assert md.units.units["Unit length in cgs (U_L)"].to("cm").v == EARTH["length"]
    assert md.units.units["Unit mass in cgs (U_M)"].to("g").v == EARTH["mass"]
    assert md.units.units["Unit time in cgs (U_t)"].to("s").v == EARTH["time"]
    assert float(md.units.length.to("cm").v) == pytest.approx(EARTH["length"], rel=1e-5)
    assert float(md.units.mass.to("g").v) == pytest.approx(EARTH["mass"], rel=1e-5)
    # box
    np.testing.assert_array_equal(md.boxsize.v, box)
    np.testing.assert_allclose(md.boxsize.to("cm").v, box * EARTH["length"], rtol=1e-5)
    assert float(md.time.v) == 0.0
    # every field, as stored
    np.testing.assert_array_equal(data.gas.coordinates.v, stored["Coordinates"])
    np.testing.assert_array_equal(data.gas.velocities.v, stored["Velocities"])
    np.testing.assert_array_equal(data.gas.smoothing_length.v, stored["SmoothingLength"])
    np.testing.assert_array_equal(data.gas.internal_energy.v, stored["InternalEnergy"])
    np.testing.assert_array_equal(data.gas.particle_ids.v, stored["ParticleIDs"])
    np.testing.assert_array_equal(data.gas.material_ids.v, mat)
    assert data.gas.internal_energy.units.dimensions == \
        unyt.dimensions.length**2 / unyt.dimensions.time**2

    back = read_swift_snapshot(path)
    assert back["reader"] == "swiftsimio"
    ref = read_swift_snapshot(path, reader="h5py")
    for key in ("x", "v", "m", "h", "u", "ids", "material_ids", "box_size", "shift"):
        np.testing.assert_array_equal(back[key], ref[key], err_msg=key)
    assert back["units"] == ref["units"] and back["n"] == ref["n"] == 100
    np.testing.assert_allclose(back["x"], p["x"], rtol=0, atol=1e-13 * box[0])


def test_what_swiftsimio_needs_and_the_h5py_fallback(tmp_path):
    """A GADGET-style IC file as SWIFT's own examples write it (scalar header values,
    no dataset attributes): SWIFT reads it, swiftsimio 12.4 does not."""
    pytest.importorskip("swiftsimio")
    p = particles(seed=61, n=20)
    path = write_swift_ics(tmp_path / "ok.hdf5", **p, units=EARTH)
    plain = tmp_path / "plain.hdf5"
    shutil.copy(path, plain)
    with h5py.File(plain, "r+") as f:
        for name in f["PartType0"]:
            for a in list(f["PartType0"][name].attrs):
                del f["PartType0"][name].attrs[a]
    with pytest.raises(OutputError, match="swiftsimio cannot load"):
        read_swift_snapshot(plain, reader="swiftsimio")
    back = read_swift_snapshot(plain)
    assert back["reader"] == "h5py"
    assert any("swiftsimio cannot load" in note for note in back["notes"])
    np.testing.assert_array_equal(back["m"], p["m"])
    np.testing.assert_allclose(back["x"], p["x"], rtol=0, atol=1e-12)

    scalar = tmp_path / "scalar.hdf5"
    shutil.copy(path, scalar)
    with h5py.File(scalar, "r+") as f:
        f["Header"].attrs["Time"] = 0.0          # a scalar, as in SWIFT's makeIC.py scripts
        f["Header"].attrs["Dimension"] = 3
    with pytest.raises(OutputError, match="swiftsimio cannot load"):
        read_swift_snapshot(scalar, reader="swiftsimio")
    assert read_swift_snapshot(scalar)["reader"] == "h5py"
    assert read_swift_snapshot(path)["reader"] == "swiftsimio"


def test_reads_a_file_from_swiftsimio_writer(tmp_path):
    swiftsimio = pytest.importorskip("swiftsimio")
    import unyt
    from swiftsimio.metadata.writer.unit_systems import cosmo_units

    print("seed=71")
    rng = np.random.default_rng(71)
    n = 32
    a = 1.0
    box = swiftsimio.cosmo_array([10.0, 10.0, 10.0], unyt.Mpc, comoving=True,
                                 scale_factor=a, scale_exponent=1)
    w = swiftsimio.Writer(unit_system=cosmo_units, boxsize=box, scale_factor=a)
    pos = rng.random((n, 3)) * 10.0
    vel = rng.normal(size=(n, 3)) * 100.0
    mass = rng.random(n) + 1.0             # in 1e10 Msun
    u_kms2 = rng.random(n) * 1e4           # (km/s)^2
    w.gas.coordinates = swiftsimio.cosmo_array(pos, unyt.Mpc, comoving=True,
                                               scale_factor=a, scale_exponent=1)
    w.gas.velocities = swiftsimio.cosmo_array(vel, unyt.km / unyt.s, comoving=True,
                                              scale_factor=a, scale_exponent=0)
    w.gas.masses = swiftsimio.cosmo_array(mass * 1e10, unyt.Msun, comoving=True,
                                          scale_factor=a, scale_exponent=0)
    w.gas.internal_energy = swiftsimio.cosmo_array(u_kms2, unyt.km**2 / unyt.s**2,
                                                   comoving=True, scale_factor=a,
                                                   scale_exponent=-2)
    w.gas.generate_smoothing_lengths()
    path = tmp_path / "writer.hdf5"
    w.write(str(path))

    back = read_swift_snapshot(path)
    assert back["reader"] == "swiftsimio"
    assert back["n"] == n
    np.testing.assert_allclose(back["x"], pos, rtol=1e-12)
    np.testing.assert_allclose(back["v"], vel, rtol=1e-12)
    np.testing.assert_allclose(back["m"], mass, rtol=1e-12)   # file units: 1e10 Msun
    np.testing.assert_allclose(back["u"], u_kms2, rtol=1e-12)
    np.testing.assert_allclose(back["box_size"], [10.0, 10.0, 10.0], rtol=1e-12)
    np.testing.assert_array_equal(back["ids"], np.arange(1, n + 1))
    mips = 10.0 / n ** (1 / 3)                # the Writer's guess: 2 x the mean spacing
    np.testing.assert_allclose(back["h"], 2 * mips, rtol=1e-12)
    assert back["h_convention"] == "swift"
    assert back["units"]["length"] == pytest.approx(float((1 * unyt.Mpc).to("cm").v),
                                                    rel=1e-12)
    assert back["units"]["mass"] == pytest.approx(float((1e10 * unyt.Msun).to("g").v),
                                                  rel=1e-12)
    assert back["time"] is None              # the Writer writes no Header/Time
    np.testing.assert_array_equal(back["shift"], 0.0)
    ref = read_swift_snapshot(path, reader="h5py")
    for key in ("x", "v", "m", "h", "u", "ids"):
        np.testing.assert_array_equal(back[key], ref[key], err_msg=key)


def test_metadata_survives_into_a_swift_snapshot(tmp_path):
    """A file laid out as SWIFT writes snapshots (src/single_io.c: plural names,
    float32 fields, Header/Shift, HydroScheme, the ICs_parameters group copied
    from the ICs): the shift and the h conversion still come back right."""
    p = particles(seed=81, n=25)
    ics = write_swift_ics(tmp_path / "ics.hdf5", **p, units=EARTH)
    snap = tmp_path / "snapshot_0000.hdf5"
    extra_shift = np.array([0.5, -0.25, 1.0])          # InitialConditions:shift
    with h5py.File(ics, "r") as fi, h5py.File(snap, "w") as fo:
        g = fi["PartType0"]
        hdr = fo.create_group("Header")
        for k in ("BoxSize", "NumPart_ThisFile", "NumPart_Total", "Dimension", "Time"):
            hdr.attrs[k] = fi["Header"].attrs[k]
        hdr.attrs["Shift"] = extra_shift
        fi.copy("Units", fo)
        fi.copy("Units", fo, name="InternalCodeUnits")
        fi.copy("ICs_parameters", fo)
        hs = fo.create_group("HydroScheme")
        hs.attrs["Kernel function"] = "Cubic spline (M4)"
        hs.attrs["Kernel gamma"] = np.array([GAMMA_CUBIC_3D], dtype=np.float32)
        out = fo.create_group("PartType0")
        out["Coordinates"] = g["Coordinates"][()] + extra_shift
        out["Velocities"] = g["Velocities"][()].astype(np.float32)
        out["Masses"] = g["Masses"][()].astype(np.float32)
        out["SmoothingLengths"] = g["SmoothingLength"][()].astype(np.float32)
        out["InternalEnergies"] = g["InternalEnergy"][()].astype(np.float32)
        out["Densities"] = np.ones(25, dtype=np.float32)
        out["ParticleIDs"] = g["ParticleIDs"][()]
    back = read_swift_snapshot(snap, reader="h5py")
    np.testing.assert_allclose(back["x"], p["x"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(back["h"], p["h"], rtol=2e-7)       # float32 in between
    np.testing.assert_allclose(back["m"], p["m"], rtol=1e-7)
    np.testing.assert_array_equal(back["rho"], 1.0)
    assert back["h_convention"] == "sphkit"
    with h5py.File(ics, "r") as f:
        np.testing.assert_allclose(back["shift"], f["Header"].attrs["sphkit_shift"] + extra_shift,
                                   rtol=1e-15)
    # SWIFT configured with another kernel than the ICs were written for: the run's
    # kernel_gamma gives the support radius of the h that SWIFT wrote
    with h5py.File(snap, "r+") as f:
        f["HydroScheme"].attrs["Kernel function"] = "Wendland C2"
        f["HydroScheme"].attrs["Kernel gamma"] = np.array([1.936492], dtype=np.float32)
    other = read_swift_snapshot(snap, reader="h5py")
    h_file = p["h"] * 2 / GAMMA_CUBIC_3D
    np.testing.assert_allclose(other["h"], h_file * 1.936492 / 2, rtol=2e-7)
    assert any("not the one the ICs were written for" in note for note in other["notes"])


# ----------------------------------------------------------------------------------------
# parameter file
def parse_swift_yaml(text):
    """A minimal reader with the rules of SWIFT's src/parser.c: '#' starts a comment
    anywhere, sections are unindented 'Name:', parameters are indented consistently
    within a section, lines have at most 255 characters."""
    out, section, indent = {}, None, None
    for line in text.splitlines():
        assert len(line) <= 255, line
        body = line.split("#", 1)[0].rstrip()
        if not body.strip():
            continue
        if not body.startswith((" ", "\t")):
            name, _, value = body.partition(":")
            assert value.strip() == "", f"standalone parameter {body!r}"
            assert name not in out, f"duplicate section {name}"
            section, indent = name, None
            out[section] = {}
            continue
        assert section is not None, line
        ind = len(body) - len(body.lstrip(" "))
        indent = ind if indent is None else indent
        assert ind == indent, f"inconsistent indentation: {line!r}"
        key, _, value = body.strip().partition(":")
        assert value.strip(), f"empty value: {line!r}"
        assert key not in out[section], f"duplicate {section}:{key}"
        out[section][key] = value.strip()
    return out


def test_parameter_file_ideal_gas(tmp_path):
    units = {"length": 6.371e8, "mass": 5.972e27, "time": 3600.0}   # time unit: 1 hour
    path = write_swift_parameters(tmp_path / "params.yml", ics_file="ics.hdf5", units=units,
                                  t_end=3600.0, n_outputs=12, box_size=20.0, eos="ideal",
                                  gamma=5 / 3, softening=0.01, output_basename="planet")
    assert path == tmp_path / "params.yml" and leftovers(tmp_path) == []
    text = path.read_text()
    par = parse_swift_yaml(text)
    iu = par["InternalUnitSystem"]
    assert float(iu["UnitMass_in_cgs"]) == units["mass"]
    assert float(iu["UnitLength_in_cgs"]) == units["length"]
    assert float(iu["UnitVelocity_in_cgs"]) == units["length"] / units["time"]
    assert float(iu["UnitCurrent_in_cgs"]) == 1.0 and float(iu["UnitTemp_in_cgs"]) == 1.0
    ti = par["TimeIntegration"]
    assert float(ti["time_begin"]) == 0.0 and float(ti["time_end"]) == 3600.0
    assert 0 < float(ti["dt_min"]) < float(ti["dt_max"]) <= 3600.0
    assert par["Snapshots"]["basename"] == "planet"
    assert float(par["Snapshots"]["time_first"]) == 0.0
    assert float(par["Snapshots"]["delta_time"]) == 300.0
    assert float(par["Statistics"]["delta_time"]) > 0
    ic = par["InitialConditions"]
    assert ic["file_name"] == "ics.hdf5" and ic["periodic"] == "0" and ic["replicate"] == "1"
    assert "shift" not in ic           # write_swift_ics files are shifted already
    assert float(par["SPH"]["resolution_eta"]) == 1.2348
    assert float(par["SPH"]["CFL_condition"]) == 0.2
    grav = par["Gravity"]
    assert grav["MAC"] == "geometric" and float(grav["theta_cr"]) == 0.7
    assert float(grav["max_physical_baryon_softening"]) == 0.01 and float(grav["eta"]) > 0
    assert "PhysicalConstants" not in par   # G comes from the units
    # G in internal units, from the header comment
    g_int = float(re.search(r"G in internal units .*= (\S+)$", text, re.M).group(1))
    expect = G_CGS_TEST * units["mass"] * units["time"] ** 2 / units["length"] ** 3
    assert g_int == pytest.approx(expect, rel=1e-4)
    # configure options the run needs
    conf = re.search(r"^#\s+\./configure (.*)$", text, re.M).group(1).split()
    assert "--with-equation-of-state=ideal-gas" in conf
    assert "--with-adiabatic-index=5/3" in conf
    assert "--with-kernel=cubic-spline" in conf
    assert "--with-hydro=minimal" in conf
    assert re.search(r"^#\s+\./swift --hydro --self-gravity", text, re.M)
    try:
        import yaml
    except ImportError:
        return
    doc = yaml.safe_load(text)        # also plain YAML, with the same values
    assert doc["TimeIntegration"]["time_end"] == 3600.0
    assert doc["InternalUnitSystem"]["UnitLength_in_cgs"] == units["length"]
    assert isinstance(doc["TimeIntegration"]["dt_min"], float)


def test_parameter_file_planetary_with_G_and_extra(tmp_path):
    units = {"length": 1e8, "mass": 1e27, "time": 1.0}
    g_code = G_CGS_TEST * 1e27 / 1e8 ** 3
    path = write_swift_parameters(tmp_path / "impact.yml", ics_file="impact.hdf5",
                                  units=units, t_end=1e4, n_outputs=5, box_size=[100.0] * 3,
                                  eos="planetary", G=g_code, softening=0.1,
                                  materials=np.array([400, 402, 400]), h_max=1.0,
                                  extra={"Scheduler": {"max_top_level_cells": 32},
                                         "SPH": {"CFL_condition": 0.1},
                                         "Statistics": {"time_first": None}})
    text = path.read_text()
    par = parse_swift_yaml(text)
    assert float(par["PhysicalConstants"]["G"]) == g_code
    g_int = float(re.search(r"G in internal units .*= (\S+)$", text, re.M).group(1))
    assert g_int == pytest.approx(g_code, rel=1e-4)
    eos = par["EoS"]
    assert eos["planetary_use_ANEOS_forsterite"] == "1"
    assert eos["planetary_use_ANEOS_Fe85Si15"] == "1"
    assert eos["planetary_ANEOS_forsterite_table_file"] == "./EoSTables/ANEOS_forsterite_S19.txt"
    assert eos["planetary_ANEOS_Fe85Si15_table_file"] == "./EoSTables/ANEOS_Fe85Si15_S20.txt"
    assert len([k for k in eos if k.startswith("planetary_use_")]) == 2
    assert float(par["SPH"]["h_max"]) == 1.0
    assert float(par["SPH"]["CFL_condition"]) == 0.1
    assert par["Scheduler"]["max_top_level_cells"] == "32"
    assert "time_first" not in par["Statistics"]
    conf = re.search(r"^#\s+\./configure (.*)$", text, re.M).group(1).split()
    assert "--with-equation-of-state=planetary" in conf and "--with-hydro=planetary" in conf
    assert "MaterialIDs" in text


GOLDEN = os.path.join(os.path.dirname(__file__), "data", "swift")


@pytest.mark.parametrize("name, kwargs", [
    ("impact.yml", dict(ics_file="impact.hdf5", units={"length": 1e8, "mass": 1e27, "time": 1.0},
                        t_end=1e4, n_outputs=5, box_size=[100.0] * 3, eos="planetary",
                        gamma=5 / 3, G=6.6743e-5, softening=0.1, materials=[0, 400, 402, 400],
                        h_max=1.0, hydro="remix", run_name="sphkit planet-collision",
                        kernel="wendland2",
                        extra={"Scheduler": {"max_top_level_cells": 32},
                               "SPH": {"CFL_condition": 0.1},
                               "Statistics": {"time_first": None}})),
    ("box.yml", dict(ics_file="box.hdf5", units={"length": 1, "mass": 1, "time": 1}, t_end=2.0,
                     time_begin=0.5, n_outputs=3, box_size=[1.0, 2.0], eos="ideal",
                     gamma=7 / 5, gravity=True, softening=0.05, theta=0.5, periodic=True,
                     mesh_side_length=32, dim=2, shift=[0.5, 0, 0], dt_min=1e-9, dt_max=0.01,
                     statistics_delta=0.05, cfl=0.1, eta=1.487)),
])
def test_parameter_file_text_is_pinned(tmp_path, name, kwargs):
    """The whole text, byte for byte, as the writer gave it before it was written from
    a table (tests/io/data/swift/): every section, conditional key, comment and header line."""
    path = write_swift_parameters(tmp_path / name, **kwargs)
    with open(os.path.join(GOLDEN, name), "rb") as f:
        assert path.read_bytes() == f.read()


@pytest.mark.parametrize("key, value", [("eta", "1.2"), ("eta", True), ("t_end", "1"),
                                        ("theta", "0.5"), ("G", "1")])
def test_parameter_file_refuses_strings_and_bools_as_numbers(tmp_path, key, value):
    kw = dict(ics_file="ics.hdf5", units={"length": 1.0, "mass": 1.0, "time": 1.0}, t_end=1.0,
              n_outputs=2, box_size=1.0, eos="ideal", gamma=5 / 3, softening=0.01)
    with pytest.raises(ParameterError, match=fr"^{key} = {re.escape(repr(value))}; expected"):
        write_swift_parameters(tmp_path / "p.yml", **{**kw, key: value})
    assert os.listdir(tmp_path) == []


def test_parameter_table_lists_every_section_once():
    names = [section for section, _ in sw._PARAMETER_TABLE]
    assert len(names) == len(set(names))
    assert names[:2] == ["MetaData", "InternalUnitSystem"] and names[-1] == "EoS"
    for section, rows in sw._PARAMETER_TABLE:
        if rows is not None:
            keys = [key for key, _, _ in rows]
            assert len(keys) == len(set(keys)), section


def test_parameter_file_periodic_2d_without_gravity(tmp_path):
    path = write_swift_parameters(tmp_path / "kh.yml", ics_file="kh.hdf5",
                                  units={"length": 1, "mass": 1, "time": 1}, t_end=2.0,
                                  n_outputs=4, box_size=1.0, eos="ideal", gamma=7 / 5,
                                  gravity=False, periodic=True, dim=2, shift=[0.5, 0, 0])
    text = path.read_text()
    par = parse_swift_yaml(text)
    assert "Gravity" not in par and par["InitialConditions"]["periodic"] == "1"
    assert par["InitialConditions"]["shift"] == "[0.5, 0.0, 0.0]"
    conf = re.search(r"^#\s+\./configure (.*)$", text, re.M).group(1).split()
    assert "--with-hydro-dimension=2" in conf and "--with-adiabatic-index=7/5" in conf
    assert re.search(r"^#\s+\./swift --hydro --threads", text, re.M)


# ----------------------------------------------------------------------------------------
# errors
def base(n=8):
    rng = np.random.default_rng(91)
    return dict(x=rng.random((n, 3)), v=np.zeros((n, 3)), m=np.ones(n),
                h=np.full(n, 0.05), u=np.ones(n), units=EARTH)


def _with(**changes):
    def make():
        kw = base()
        for key, value in changes.items():
            kw[key] = value(kw) if callable(value) else value
        return kw
    return make


def _set(key, index, value):
    def f(kw):
        a = np.array(kw[key], dtype=float)
        a[index] = value
        return a
    return f


@pytest.mark.parametrize("make, pattern", [
    (_with(x=_set("x", (3, 1), np.nan)), r"^x: particles \[3\]"),
    (_with(v=_set("v", (5, 0), np.inf)), r"^v: particles \[5\]"),
    (_with(m=_set("m", 2, 0.0)), r"^m: particles \[2\].*m > 0"),
    (_with(h=_set("h", 6, -1.0)), r"^h: particles \[6\].*h > 0"),
    (_with(u=_set("u", 1, -1e-3)), r"^u: particles \[1\].*u >= 0"),
    (_with(rho=lambda kw: np.r_[np.ones(7), 0.0]), r"^rho: particles \[7\]"),
    (_with(v=np.zeros((7, 3))), r"^v has shape \(7, 3\)"),
    (_with(m=np.ones((8, 2))), r"^m has shape"),
    (_with(ids=np.array([1, 2, 3, 3, 5, 6, 7, 7])), r"^ids: particles \[3, 7\].*unique"),
    (_with(ids=np.arange(-1, 7)), r"^ids: particles \[0\]"),
    (_with(material_ids=np.r_[np.full(7, 400.0), 400.5]), r"^material_ids: particles \[7\]"),
    (_with(units={"length": 1.0, "mass": 1.0}), r"^units: no 'time'"),
    (_with(units={"length": -1.0, "mass": 1.0, "time": 1.0}), r"^units\['length'\]"),
    (_with(units={"lenght": 1.0, "mass": 1.0, "time": 1.0}), r"did you mean 'length'"),
    (_with(dim=4), r"^dim = 4"),
    (_with(dim=2), r"^x: .*components beyond the first 2"),
    (_with(box_size=0.05), r"^box_size .* too small"),
    (_with(box_size=[1.0, 1.0, -1.0]), r"^box_size = "),
    (_with(box_size=1.0, origin=[0.5, 0.5, 0.5]), r"^x: particles .*inside the box"),
    (_with(periodic=True), r"^box_size: required for a periodic box"),
    (_with(h_convention="gadget"), r"^h_convention"),
    (_with(kernel="cubik"), r"did you mean 'cubic'"),
    (_with(m=_set("m", 4, 1e39)), r"^m: particles \[4\].*32-bit"),
    (_with(extra_header={"BoxSize": 1.0}), r"^extra_header\['BoxSize'\]"),
])
def test_bad_ics_input_names_the_field(tmp_path, make, pattern):
    kw = make()
    x = kw.pop("x")
    with pytest.raises(ParameterError, match=pattern):
        write_swift_ics(tmp_path / "bad.hdf5", x, **kw)
    assert os.listdir(tmp_path) == []      # nothing written


def test_first_few_offending_indices(tmp_path):
    kw = base(n=40)
    kw["m"] = np.where(np.arange(40) % 3 == 0, -1.0, 1.0)
    with pytest.raises(ParameterError, match=r"m: particles \[0, 3, 6, 9, 12, 15, 18, 21, "
                                             r"\.\.\.\] \(14 in all\)"):
        write_swift_ics(tmp_path / "bad.hdf5", kw.pop("x"), **kw)


PAR = dict(ics_file="ics.hdf5", units=EARTH, t_end=10.0, n_outputs=2, box_size=10.0,
           eos="ideal", gamma=5 / 3, softening=0.1)


@pytest.mark.parametrize("changes, pattern", [
    (dict(eos="isothermal"), r"^eos = 'isothermal'"),
    (dict(gamma=1.5), r"^gamma = 1.5; .*5/3, 7/5, 4/3, 2"),
    (dict(gamma=None), r"^gamma: required"),
    (dict(softening=None), r"^softening: required"),
    (dict(softening=20.0), r"^softening = 20.0 is not smaller than the box"),
    (dict(n_outputs=0), r"^n_outputs = 0"),
    (dict(t_end=-1.0), r"^t_end = -1.0"),
    (dict(theta=1.2), r"^theta = 1.2"),
    (dict(dt_max=100.0), r"^dt_max = 100.0"),
    (dict(units={"length": 1.0, "mass": 0.0, "time": 1.0}), r"^units\['mass'\]"),
    (dict(ics_file="a#b.hdf5"), r"^InitialConditions:file_name = 'a#b.hdf5'"),
    (dict(eos="planetary", materials=[400, 123]), r"unknown planetary material ID 123"),
    (dict(materials=[400]), r"^materials: only for eos='planetary'"),
    (dict(periodic=True, mesh_side_length=15), r"^mesh_side_length = 15"),
    (dict(extra={"SPH": {"bad key": 1}}), r"key 'bad key' is not usable"),
])
def test_bad_parameters_name_the_field(tmp_path, changes, pattern):
    with pytest.raises(ParameterError, match=pattern):
        write_swift_parameters(tmp_path / "p.yml", **{**PAR, **changes})
    assert os.listdir(tmp_path) == []


def test_read_errors(tmp_path):
    with pytest.raises(OutputError, match=re.escape(str(tmp_path / "none.hdf5"))):
        read_swift_snapshot(tmp_path / "none.hdf5")
    junk = tmp_path / "junk.hdf5"
    junk.write_text("not hdf5")
    with pytest.raises(OutputError, match=re.escape(str(junk))):
        read_swift_snapshot(junk)
    empty = tmp_path / "empty.hdf5"
    with h5py.File(empty, "w") as f:
        f.create_group("Header")
    with pytest.raises(OutputError, match="no Header or PartType0"):
        read_swift_snapshot(empty)
    with pytest.raises(ParameterError, match="^reader"):
        read_swift_snapshot(empty, reader="pandas")


def test_unwritable_places_raise_output_error(tmp_path, monkeypatch):
    kw = base()
    x = kw.pop("x")
    missing = tmp_path / "no" / "such" / "dir" / "ics.hdf5"
    with pytest.raises(OutputError, match=re.escape(str(missing))):
        write_swift_ics(missing, x, **kw)
    with pytest.raises(OutputError, match=re.escape(str(missing))):
        write_swift_parameters(missing, **PAR)
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(OutputError, match="afile"):
        write_swift_ics(afile / "ics.hdf5", x, **kw)
    # the target is a directory: the final rename fails, nothing is left behind
    (tmp_path / "isdir.hdf5").mkdir()
    with pytest.raises(OutputError, match="isdir.hdf5"):
        write_swift_ics(tmp_path / "isdir.hdf5", x, **kw)
    assert leftovers(tmp_path) == []

    # a read-only directory, simulated so that it also fails for root
    def no_rename(src, dst):
        raise PermissionError(13, "Permission denied", str(dst))
    monkeypatch.setattr(os, "replace", no_rename)
    ro = tmp_path / "ro"
    ro.mkdir()
    with pytest.raises(OutputError, match="Permission denied"):
        write_swift_ics(ro / "ics.hdf5", x, **kw)
    with pytest.raises(OutputError, match="Permission denied"):
        write_swift_parameters(ro / "p.yml", **PAR)
    assert os.listdir(ro) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_directory(tmp_path):
    kw = base()
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    try:
        with pytest.raises(OutputError, match=re.escape(str(d / "ics.hdf5"))):
            write_swift_ics(d / "ics.hdf5", kw.pop("x"), **kw)
    finally:
        d.chmod(0o700)


def test_missing_h5py_is_a_parameter_error(monkeypatch, tmp_path):
    import builtins
    real = builtins.__import__

    def fake(name, *args, **kwargs):
        if name == "h5py":
            raise ImportError("no h5py")
        return real(name, *args, **kwargs)
    monkeypatch.setattr(builtins, "__import__", fake)
    kw = base()
    with pytest.raises(ParameterError, match=r"pip install 'sphkit\[swift\]'"):
        write_swift_ics(tmp_path / "a.hdf5", kw.pop("x"), **kw)
    assert sw.G_CGS == 6.67430e-8


# ----------------------------------------------------------------------------------------
# malformed files: a named OutputError, never a traceback
def _set_attr(name, value):
    def change(f):
        f["Header"].attrs[name] = value
    return change


def _replace(name, value):
    def change(f):
        del f["PartType0"][name]
        f["PartType0"][name] = value
    return change


def _delete(name):
    def change(f):
        del f["PartType0"][name]
    return change


def _group(name):
    def change(f):
        del f["PartType0"][name]
        f["PartType0"].create_group(name)
    return change


@pytest.mark.parametrize("change, pattern", [
    (_set_attr("BoxSize", "wide"), r"Header attribute 'BoxSize' = .*expected numbers"),
    (_set_attr("BoxSize", [1.0, 2.0]), r"'BoxSize' = \[1.0, 2.0\]; expected 1 or 3 finite"),
    (_set_attr("Dimension", 7), r"'Dimension' = 7.0; expected 1, 2 or 3"),
    (_set_attr("Time", "soon"), r"attribute 'Time' = .*expected a number"),
    (_set_attr("Time", np.zeros(0)), r"attribute 'Time' = .*expected a number"),
    (_set_attr("Shift", [1.0]), r"'Shift' = \[1.0\]; expected 3 finite"),
    (_replace("Coordinates", np.zeros((8, 2))),
     r"PartType0/Coordinates has shape \(8, 2\); expected \(N, 3\)"),
    (_replace("Coordinates", np.zeros((6, 4))),          # 24 numbers: not 8 particles
     r"PartType0/Coordinates has shape \(6, 4\); expected \(N, 3\)"),
    (_replace("Masses", np.ones(7)), r"PartType0/Masses has 7 particles; "
                                     r"PartType0/Coordinates has 8"),
    (_replace("SmoothingLength", np.ones((8, 1))),
     r"PartType0/SmoothingLength has shape \(8, 1\); expected \(N,\)"),
    (_replace("ParticleIDs", np.linspace(1, 8, 8)),
     r"PartType0/ParticleIDs has dtype float64; expected integers"),
    (_replace("InternalEnergy", np.array([b"a"] * 8)),
     r"PartType0/InternalEnergy has dtype \|S1; expected numbers"),
    (_delete("ParticleIDs"), r"PartType0 has no ParticleIDs dataset"),
    (_group("Masses"), r"PartType0/Masses is a group; expected a dataset"),
])
@pytest.mark.parametrize("reader", ["h5py", "auto"])
def test_malformed_files_name_what_is_wrong(tmp_path, change, pattern, reader):
    path = write_swift_ics(tmp_path / "ics.hdf5", **base())
    with h5py.File(path, "a") as f:
        change(f)
    with pytest.raises(OutputError) as e:
        read_swift_snapshot(path, reader=reader)
    assert str(path) in str(e.value) and re.search(pattern, str(e.value)), str(e.value)
