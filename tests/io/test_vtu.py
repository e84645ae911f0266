"""Tests for sphkit.io: atomic writes, VTU snapshots, PVD collections."""
import json
import os

import meshio
import numpy as np
import pytest

from sphkit.errors import ParameterError
from sphkit.io import (PVDCollection, SnapshotWriter, atomic_path, atomic_write_text,
                       particle_fields, write_json, write_vtu)
from sphkit.io import vtu as vtu_mod
from sphkit.particles import Particles

FIELDS = ("density", "internal_energy", "velocity", "mass", "smoothing_length",
          "id", "fixed", "pressure", "acceleration")


def make_particles(dim, n=7, seed=0):
    rng = np.random.default_rng(seed + dim)
    return Particles(x=rng.random((n, dim)), v=rng.normal(size=(n, dim)),
                     m=rng.random(n) + 0.5, u=rng.random(n), h=rng.random(n) + 0.1,
                     rho=rng.random(n) + 1.0, fixed=rng.random(n) < 0.3,
                     ids=np.arange(100, 100 + n))


def make_extra(p):
    return {"pressure": np.linspace(1.0, 2.0, p.n),
            "acceleration": np.arange(p.n * p.dim, dtype=float).reshape(p.n, p.dim)}


def padded(a):
    out = np.zeros((a.shape[0], 3))
    out[:, : a.shape[1]] = a
    return out


def leftovers(directory):
    return [f for f in os.listdir(directory) if ".tmp-" in f]


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_vtu_round_trip_meshio(tmp_path, dim):
    p = make_particles(dim)
    extra = make_extra(p)
    path = write_vtu(tmp_path / "snap.vtu", p, 0.125, extra=extra)
    mesh = meshio.read(path)
    assert mesh.points.shape == (p.n, 3)
    np.testing.assert_array_equal(mesh.points, padded(p.x))
    assert len(mesh.cells) == 1
    assert mesh.cells[0].type == "vertex"
    np.testing.assert_array_equal(mesh.cells[0].data.ravel(), np.arange(p.n))
    pd = mesh.point_data
    assert set(FIELDS) <= set(pd)
    assert pd["velocity"].shape == (p.n, 3)
    np.testing.assert_array_equal(pd["velocity"], padded(p.v))
    assert pd["acceleration"].shape == (p.n, 3)
    np.testing.assert_array_equal(pd["acceleration"], padded(extra["acceleration"]))
    for name, ref in (("density", p.rho), ("internal_energy", p.u), ("mass", p.m),
                      ("smoothing_length", p.h), ("pressure", extra["pressure"])):
        assert pd[name].shape == (p.n,), name
        np.testing.assert_array_equal(pd[name], ref, err_msg=name)
    assert pd["id"].dtype == np.int64
    np.testing.assert_array_equal(pd["id"], p.ids)
    assert pd["fixed"].dtype == np.uint8
    np.testing.assert_array_equal(pd["fixed"], p.fixed.astype(np.uint8))
    np.testing.assert_array_equal(mesh.field_data["TIME"], [0.125])
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_vtu_read_by_vtk(tmp_path, dim):
    vtk = pytest.importorskip("vtk")
    p = make_particles(dim)
    path = write_vtu(tmp_path / "snap.vtu", p, 0.5, extra=make_extra(p))
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    grid = reader.GetOutput()
    assert grid.GetNumberOfPoints() == p.n
    assert grid.GetNumberOfCells() == p.n
    assert all(grid.GetCellType(i) == vtk.VTK_VERTEX == 1 for i in range(p.n))
    pd = grid.GetPointData()
    components = {"velocity": 3, "acceleration": 3}
    for name in FIELDS:
        arr = pd.GetArray(name)
        assert arr is not None, name
        assert arr.GetNumberOfTuples() == p.n, name
        assert arr.GetNumberOfComponents() == components.get(name, 1), name
    assert pd.GetArray("velocity").GetTuple3(2) == pytest.approx(tuple(padded(p.v)[2]))
    time = grid.GetFieldData().GetArray("TIME")
    assert time is not None and time.GetValue(0) == 0.5


def test_empty_snapshot_is_valid_vtk(tmp_path):
    vtk = pytest.importorskip("vtk")
    p = Particles(x=np.zeros((0, 2)), v=np.zeros((0, 2)), m=[], u=[], h=[])
    path = write_vtu(tmp_path / "empty.vtu", p, 0.0)
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetOutput().GetNumberOfPoints() == 0
    assert reader.GetOutput().GetPointData().GetArray("density") is not None


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_write_leaves_particles_unchanged(tmp_path, dim):
    p = make_particles(dim)
    extra = make_extra(p)
    before = p.copy()
    extra_before = {k: v.copy() for k, v in extra.items()}
    write_vtu(tmp_path / "a.vtu", p, 1.0, extra=extra)
    fields = particle_fields(p, extra)
    for a in fields.values():  # the fields must be copies, not views
        a[...] = 0
    SnapshotWriter(tmp_path / "out").write(p, 2.0, extra=extra)
    for name in ("x", "v", "m", "u", "h", "rho", "fixed", "ids"):
        a, b = getattr(p, name), getattr(before, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    for k in extra:
        assert np.array_equal(extra[k], extra_before[k]), k


def test_snapshot_writer_and_pvd(tmp_path):
    out = tmp_path / "new" / "dir"
    writer = SnapshotWriter(out, prefix="run")
    assert out.is_dir()
    times = [0.0, 0.1, 1 / 3]
    paths = [writer.write(make_particles(2, seed=k), t) for k, t in enumerate(times)]
    assert [q.name for q in paths] == ["run_0000.vtu", "run_0001.vtu", "run_0002.vtu"]
    coll = PVDCollection.read(out / "run.pvd")
    assert coll.entries == [(t, f"run_{k:04d}.vtu") for k, t in enumerate(times)]
    assert coll.entries[2][0] == 1 / 3  # repr precision survives the round trip
    assert all(q.is_file() for q in coll.paths)
    assert coll.entries == writer.pvd.entries
    for q, t in zip(coll.paths, times):
        assert meshio.read(q).field_data["TIME"][0] == t
    assert leftovers(out) == []


def test_pvd_read_independently(tmp_path):
    """The .pvd read without our reader: vtkXMLCollectionReader where this VTK
    has it (ParaView builds), else a plain DOM parse plus VTK's .vtu reader."""
    vtk = pytest.importorskip("vtk")
    writer = SnapshotWriter(tmp_path)
    times = [0.0, 0.25, 0.5]
    for k, t in enumerate(times):
        writer.write(make_particles(3, n=4 + k), t)
    pvd = tmp_path / "snapshot.pvd"
    if hasattr(vtk, "vtkXMLCollectionReader"):  # pragma: no cover - ParaView VTK
        reader = vtk.vtkXMLCollectionReader()
        reader.SetFileName(str(pvd))
        reader.UpdateInformation()
        steps = reader.GetOutputInformation(0).Get(
            vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS())
        assert tuple(steps) == tuple(times)
    from xml.dom import minidom
    doc = minidom.parse(str(pvd))
    (root,) = doc.getElementsByTagName("VTKFile")
    assert root.getAttribute("type") == "Collection"
    sets = doc.getElementsByTagName("DataSet")
    assert [float(d.getAttribute("timestep")) for d in sets] == times
    for k, d in enumerate(sets):
        assert d.getAttribute("part") == "0" and d.getAttribute("group") == ""
        f = tmp_path / d.getAttribute("file")
        assert f.is_file()
        vreader = vtk.vtkXMLUnstructuredGridReader()
        vreader.SetFileName(str(f))
        vreader.Update()
        assert vreader.GetOutput().GetNumberOfPoints() == 4 + k
        assert vreader.GetOutput().GetFieldData().GetArray("TIME").GetValue(0) == \
            times[k]


def test_pvd_survives_failed_fourth_write(tmp_path, monkeypatch):
    writer = SnapshotWriter(tmp_path)
    for k in range(3):
        writer.write(make_particles(2, seed=k), 0.1 * k)
    pvd_before = (tmp_path / "snapshot.pvd").read_bytes()

    def broken_write(path, mesh, **kw):  # leaves a partial file, then fails
        with open(path, "wb") as f:
            f.write(b"<VTKFile trunc")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(vtu_mod.meshio, "write", broken_write)
    with pytest.raises(OSError, match="No space"):
        writer.write(make_particles(2), 0.3)
    monkeypatch.undo()
    assert (tmp_path / "snapshot.pvd").read_bytes() == pvd_before
    assert len(PVDCollection.read(tmp_path / "snapshot.pvd").entries) == 3
    assert not (tmp_path / "snapshot_0003.vtu").exists()
    assert leftovers(tmp_path) == []
    assert writer.count == 3
    # a failure while rewriting the .pvd also keeps the old index
    monkeypatch.setattr(vtu_mod, "atomic_write_text",
                        lambda *a, **k: (_ for _ in ()).throw(OSError("disk gone")))
    with pytest.raises(OSError, match="disk gone"):
        writer.write(make_particles(2), 0.3)
    monkeypatch.undo()
    assert len(PVDCollection.read(tmp_path / "snapshot.pvd").entries) == 3
    assert len(writer.pvd.entries) == 3 and writer.count == 3
    # and the writer carries on afterwards
    writer.write(make_particles(2), 0.3)
    assert [t for t, _ in PVDCollection.read(tmp_path / "snapshot.pvd").entries] == \
        [0.0, 0.1, 0.2, 0.3]


def test_atomic_path_failure_keeps_old_content(tmp_path):
    target = tmp_path / "snap.vtu"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_path(target) as tmp:
            assert tmp.parent == tmp_path and tmp.suffix == ".vtu"
            assert tmp.name.startswith(".snap.tmp-") and tmp != target
            tmp.write_text("half-writ")
            raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["snap.vtu"]
    with atomic_path(target) as tmp:
        tmp.write_text("new")
        assert target.read_text() == "old"
    assert target.read_text() == "new"
    assert sorted(os.listdir(tmp_path)) == ["snap.vtu"]


def test_atomic_write_missing_directory_raises_oserror(tmp_path):
    with pytest.raises(OSError):
        atomic_write_text(tmp_path / "nope" / "a.txt", "x")


def test_write_json_numpy(tmp_path):
    obj = {"b": np.float64(1.5), "a": np.arange(3), "c": [np.int32(2), np.bool_(True)],
           "d": {np.int64(1): np.float32(0.5)}}
    path = write_json(tmp_path / "meta.json", obj)
    text = path.read_text()
    assert json.loads(text) == {"a": [0, 1, 2], "b": 1.5, "c": [2, True],
                                "d": {"1": 0.5}}
    assert text.index('"a"') < text.index('"b"') and '\n  "a": [' in text
    with pytest.raises(TypeError):
        write_json(tmp_path / "meta.json", {"x": object()})
    assert json.loads((tmp_path / "meta.json").read_text())["b"] == 1.5
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("t", [float("nan"), float("inf"), "soon"])
def test_bad_time_raises(tmp_path, t):
    with pytest.raises(ParameterError, match="time"):
        write_vtu(tmp_path / "a.vtu", make_particles(2), t)
    with pytest.raises(ParameterError, match="time"):
        PVDCollection(tmp_path / "a.pvd").add(t, tmp_path / "a.vtu")
    assert os.listdir(tmp_path) == []


def test_bad_extra_raises(tmp_path):
    p = make_particles(2, n=5)
    with pytest.raises(ParameterError, match=r"'pressure'.*\(4,\)"):
        write_vtu(tmp_path / "a.vtu", p, 0.0, extra={"pressure": np.ones(4)})
    with pytest.raises(ParameterError, match="'density'"):
        particle_fields(p, {"density": np.ones(5)})
    with pytest.raises(ParameterError, match="name"):
        particle_fields(p, {'bad"name': np.ones(5)})
    writer = SnapshotWriter(tmp_path)
    with pytest.raises(ParameterError, match=r"\(5, 2, 2\)"):
        writer.write(p, 0.0, extra={"tensor": np.ones((5, 2, 2))})
    assert os.listdir(tmp_path) == [] and writer.count == 0


def test_pvd_read_rejects_non_pvd(tmp_path):
    (tmp_path / "x.pvd").write_text("<foo/>")
    with pytest.raises(ParameterError, match="not a PVD"):
        PVDCollection.read(tmp_path / "x.pvd")
    (tmp_path / "y.pvd").write_text("<VTKFile")
    with pytest.raises(ParameterError, match="not valid XML"):
        PVDCollection.read(tmp_path / "y.pvd")
