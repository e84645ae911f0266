"""Per-particle fields (sphkit.fields): declared once, carried by every room.

A toy component declares one field of each kind on the Sod tube: an evolved
tracer ``q`` with dq/dt = -k q (exact: q0 exp(-k t)), an evolved copy of the
internal energy ``q_u`` (rate du/dt: it must end bit-equal to u, since every
integrator advances the evolved fields exactly as it advances u), a derived
``speed2`` = |v|^2 and a derived ``rho_copy`` = rho; the particles carry a
constant ``material`` id. They go through a run with each integrator, a
snapshot, a checkpoint and a bit-identical resume, the compiled engine and
the SWIFT export.
"""
from __future__ import annotations

import attrs
import meshio
import numpy as np
import pytest

from sphkit import ParameterError, ParticleError, Particles, Simulation, get_scenario
from sphkit.checkpoint import load
from sphkit.errors import NumericalError
from sphkit.fields import MATERIAL, Field, FieldOwner
from sphkit.forces import Force
from sphkit.integrators import RK4, Heun, Leapfrog, SolveIVP
from sphkit.observers import SnapshotObserver
from sphkit.testing import Interrupt

K = 3.0
Q = Field("q", "evolved", default=1.0, doc="a tracer decaying at rate K")
Q_U = Field("q_u", "evolved", doc="advanced with du/dt")
SPEED2 = Field("speed2", "derived", doc="|v|^2")
RHO = Field("rho_copy", "derived", doc="the density")


@attrs.define(frozen=True)
class Toy(Force):
    """No force; one field of each kind."""

    fields = (Q, Q_U, SPEED2, RHO)
    _calls: list = attrs.field(factory=list, eq=False)   # (private: not a parameter)

    def acceleration(self, sim, x, v, t):
        return np.zeros_like(x)

    def update_fields(self, ev, fields):
        self._calls.append(1)
        return {"q": -K * fields["q"], "q_u": ev.dudt,
                "speed2": np.einsum("ij,ij->i", ev.v, ev.v), "rho_copy": ev.rho}


def _tube(integrator=None, n_left=80, engine="auto", toy=True):
    sc = get_scenario("sod")
    params = sc.resolve({"n_left": n_left})
    base = sc.build(params)
    p = base.particles
    p.add_field(MATERIAL, np.where(p.x[:, 0] < 0, 400, 401))
    if toy:
        p.add_field(Q_U, p.u.copy())
    kw = {} if integrator is None else {"integrator": integrator}
    sim = attrs.evolve(base, particles=p, forces=(Toy(),) if toy else (), engine=engine, **kw)
    return sim, sc, params


@pytest.mark.parametrize("integrator", [RK4(dt=0.002), Heun(dt=0.001), Leapfrog(),
                                        SolveIVP(rtol=1e-8, atol=1e-10)],
                         ids=lambda i: type(i).__name__)
def test_each_kind_through_every_integrator(integrator):
    sim, sc, params = _tube(integrator)
    assert sim.field_set.evolved == ("q", "q_u")
    assert sim.field_set.derived == ("speed2", "rho_copy")
    mat0 = sim.particles.fields["material"].copy()
    report = sim.run(0.1, [0.05])
    p = sim.particles
    assert report.status == "ok"
    # constant: untouched, in its dtype
    assert p.fields["material"].dtype == np.int32
    assert np.array_equal(p.fields["material"], mat0)
    # evolved: the tracer's exact decay, to the integrator's accuracy
    tol = {"RK4": 1e-9, "Heun": 1e-5, "Leapfrog": 1e-3, "SolveIVP": 1e-7}[type(integrator).__name__]
    mov = ~p.fixed
    assert mov.sum() >= 90
    assert np.max(np.abs(p.fields["q"][mov] / np.exp(-K * 0.1) - 1)) < tol
    assert np.all(p.fields["q"][~mov] == 1.0)     # frozen gas keeps its fields, as its u
    # evolved like u, by the same arithmetic: bit-equal to u
    assert np.array_equal(p.fields["q_u"], p.u)
    # derived: of the state the run ended on
    assert np.array_equal(p.fields["speed2"], np.einsum("ij,ij->i", p.v, p.v))
    assert np.array_equal(p.fields["rho_copy"], p.rho)
    assert report.components["fields"]["q"] == {"kind": "evolved", "dtype": "<f8",
                                                 "owner": "Toy"}


def test_a_scene_without_fields_pays_nothing():
    sim, _, _ = _tube(toy=False)
    plain = get_scenario("sod")
    s0 = plain.build(plain.resolve({"n_left": 80}))
    assert not s0.field_set and s0.field_set.providers == ()
    assert s0.get_state()[3].shape == (s0.particles.n, 0)
    r0 = s0.run(0.05)
    assert s0.last.fields is None and "fields" not in r0.components
    # a constant field alone calls no hook and changes no bit of the physics
    assert sim.field_set.providers == ()
    sim.run(0.05)
    assert np.array_equal(sim.particles.x, s0.particles.x)
    assert np.array_equal(sim.particles.u, s0.particles.u)


def test_hooks_run_once_per_evaluation():
    sim, _, _ = _tube(RK4(dt=0.005))
    toy = sim.forces[0]
    sim.run(0.02)
    assert len(toy._calls) == sim.rhs_evals > 0


def test_snapshot_carries_fields_in_their_dtypes(tmp_path):
    sim, _, _ = _tube()
    sim.run(0.02, observers=[SnapshotObserver(tmp_path)])
    mesh = meshio.read(sorted(tmp_path.glob("*.vtu"))[-1])
    d = mesh.point_data
    assert d["material"].dtype == np.int32
    assert np.array_equal(d["material"], sim.particles.fields["material"])
    for name in ("q", "q_u", "speed2", "rho_copy"):
        assert np.array_equal(d[name], sim.particles.fields[name]), name
    from sphkit.observers import Recorder
    rec = Recorder.from_snapshots(tmp_path / "snapshot.pvd", dim=1)
    assert np.array_equal(rec.frames[-1]["fields"]["material"], d["material"])


@pytest.mark.parametrize("mid", [False, True], ids=["at-output", "mid-interval"])
def test_resume_is_bit_identical_with_fields(tmp_path, mid):
    def build():
        sim, _, _ = _tube(Leapfrog())
        sim.sync_steps = 7 if mid else 10_000
        return sim

    full = build()
    full.run(0.1, [0.03, 0.06])
    ck = tmp_path / "ck.npz"
    sim2 = build()
    stop = Interrupt(step=30) if mid else Interrupt(output=3)
    with pytest.raises(KeyboardInterrupt):
        sim2.run(0.1, [0.03, 0.06], [stop], checkpoint=ck,
                 checkpoint_every=7 if mid else None)
    saved = load(ck)
    assert saved.mid is mid and saved.t > 0.02
    sim3 = build()
    sim3.run(0.1, [0.03, 0.06], resume=saved)
    for name, a in full.particles.fields.items():
        assert np.array_equal(sim3.particles.fields[name], a), name
        assert sim3.particles.fields[name].dtype == a.dtype
    assert np.array_equal(sim3.particles.u, full.particles.u)


def test_resume_refuses_other_fields(tmp_path):
    sim, _, _ = _tube()
    ck = tmp_path / "ck.npz"
    sim.run(0.01, checkpoint=ck)
    other, _, _ = _tube(toy=False)
    with pytest.raises(ParameterError, match=r"belongs to another run: .*components.fields "
                                              r"\(checkpoint \{'material'.*'q'"):
        other.run(0.01, resume=load(ck))


@pytest.mark.filterwarnings("ignore::numba.NumbaPerformanceWarning")
def test_compiled_engine_carries_fields_as_numpy_does():
    a, _, _ = _tube(RK4(dt=0.0005), n_left=1280, engine="compiled")
    b, _, _ = _tube(RK4(dt=0.0005), n_left=1280, engine="numpy")
    a.run(0.002)
    b.run(0.002)
    assert a.describe()["engine"]["class"] != "numpy"
    pa, pb = a.particles.fields, b.particles.fields
    assert np.array_equal(pa["material"], pb["material"])
    for name in ("q", "q_u", "speed2", "rho_copy"):
        scale = np.max(np.abs(pb[name])) or 1.0
        assert np.max(np.abs(pa[name] - pb[name])) <= 1e-12 * scale, name


def test_swift_ics_carry_fields(tmp_path):
    pytest.importorskip("h5py")
    from sphkit.io.swift import read_swift_fields, write_swift_ics

    n = 50
    rng = np.random.default_rng(7)
    print("seed 7")
    x = rng.random((n, 3))
    mat = np.where(x[:, 0] < 0.5, 400, 401)
    q = rng.random(n)
    path = write_swift_ics(tmp_path / "ics.hdf5", x, np.zeros((n, 3)), np.ones(n),
                           np.full(n, 0.1), np.ones(n), units={"length": 1.0, "mass": 1.0,
                                                                "time": 1.0},
                           fields={MATERIAL: mat, Q: q})
    back = read_swift_fields(path, [MATERIAL, Q])
    assert back["material"].dtype == np.int32 and np.array_equal(back["material"], mat)
    assert np.array_equal(back["q"], q)
    import h5py
    with h5py.File(path) as f:
        assert f["PartType0/MaterialIDs"].dtype == np.int32     # SWIFT's own name and type
        assert "sphkit_q" in f["PartType0"]


def test_export_and_import_carry_the_collision_body(tmp_path):
    pytest.importorskip("h5py")
    from sphkit.export import export_swift, import_swift

    info = export_swift("planet-collision", {"n": 40, "cache_dir": str(tmp_path / "c")},
                        out=tmp_path / "swift")
    assert info["fields"][0]["name"] == "body"
    # the ICs read back as a "snapshot": the body comes back by particle id
    out, _ = import_swift(tmp_path / "swift", [info["ics"]], out=tmp_path / "back",
                          figures=False)
    mesh = meshio.read(sorted(out.glob("*.vtu"))[0])
    body = mesh.point_data["body"]
    assert body.dtype == np.int8 and body.sum() == info["n"] - np.count_nonzero(body == 0)
    sc = get_scenario("planet-collision")
    ref = sc.build(sc.resolve({"n": 40, "cache_dir": str(tmp_path / "c")})).particles
    assert np.array_equal(body, ref.fields["body"])


# ---------------------------------------------------------------- refusals
def test_declarations_are_checked():
    with pytest.raises(ParameterError, match="floating point"):
        Field("bin", "evolved", dtype=np.int8)
    with pytest.raises(ParameterError, match="built-in"):
        Field("rho", "derived")
    with pytest.raises(ParameterError, match="did you mean 'evolved'"):
        Field("a", "evolve")
    with pytest.raises(ParameterError, match="identifier"):
        Field("my field", "constant")


def test_particle_values_are_checked():
    base = dict(x=np.arange(4.0), v=np.zeros(4), m=np.ones(4), u=np.ones(4), h=np.ones(4))
    with pytest.raises(ParticleError, match=r"'material' = 1\.5 at particle\(s\) \[2\]"):
        Particles(**base, fields={MATERIAL: [0, 1, 1.5, 2]})
    with pytest.raises(ParticleError, match="no declaration"):
        Particles(**base, fields={"material": [0, 0, 0, 0]})
    with pytest.raises(ParticleError, match=r"shape \(3,\)"):
        Particles(**base, fields={MATERIAL: [0, 0, 0]})
    p = Particles(**base, fields={Q: [1.0, np.nan, 1.0, 1.0]})
    with pytest.raises(ParticleError, match=r"field 'q' is not finite at particle\(s\) \[1\]"):
        p.validate()
    c = Particles(**base, fields={MATERIAL: 7}).copy()
    assert np.array_equal(c.fields["material"], [7, 7, 7, 7]) and c.specs["material"] is MATERIAL


def test_two_declarations_of_one_name_must_agree():
    @attrs.define(frozen=True)
    class Other(Force):
        fields = (Field("q", "evolved", default=2.0),)

        def acceleration(self, sim, x, v, t):
            return np.zeros_like(x)

    sim, _, _ = _tube()
    with pytest.raises(ParameterError, match="declared twice, differently"):
        attrs.evolve(sim, forces=(Toy(), Other()))


def test_a_derived_field_needs_an_owner():
    base = dict(x=np.arange(4.0) / 4, v=np.zeros(4), m=np.ones(4), u=np.ones(4),
                h=np.ones(4))
    sim, _, _ = _tube(toy=False)
    p = Particles(**base, fields={SPEED2: 0.0})
    with pytest.raises(ParameterError, match="no component declares it"):
        Simulation(particles=p, kernel=sim.kernel, eos=sim.eos)


def test_a_bad_hook_is_named():
    @attrs.define(frozen=True)
    class Wrong(Toy):
        def update_fields(self, ev, fields):
            return {"q": -K * fields["q"]}

    @attrs.define(frozen=True)
    class Diverges(Toy):
        def update_fields(self, ev, fields):
            out = Toy.update_fields(self, ev, fields)
            out["q"] = out["q"] / 0.0 * np.where(np.arange(ev.rho.size) == 5, 1.0, 0.0)
            return out

    sim, _, _ = _tube()
    with pytest.raises(ParameterError, match=r"Wrong.update_fields returned \['q'\]"):
        attrs.evolve(sim, forces=(Wrong(),)).run(0.01)
    with np.errstate(divide="ignore", invalid="ignore"):
        with pytest.raises(NumericalError, match=r"field 'q' \(evolved\) from Diverges is not "
                                                 r"finite at particle\(s\) \[0"):
            attrs.evolve(sim, forces=(Diverges(),)).run(0.01)


def test_field_owner_is_every_component_base():
    from sphkit.eos import EquationOfState
    from sphkit.gravity import Gravity
    from sphkit.kernels import Kernel
    from sphkit.smoothing import SmoothingLength
    from sphkit.viscosity import Viscosity

    for base in (Kernel, EquationOfState, Viscosity, Gravity, SmoothingLength, Force):
        assert issubclass(base, FieldOwner) and base.fields == ()


# ---------------------------------------------------------------- probe classes
def test_an_evolved_or_derived_field_has_one_owner():
    @attrs.define(frozen=True)
    class Twin(Toy):
        pass

    sim, _, _ = _tube()
    with pytest.raises(ParameterError, match=r"'q' \(evolved\) is declared by Toy and by Twin"):
        attrs.evolve(sim, forces=(Toy(), Twin()))


@pytest.mark.parametrize("dtype, value, match", [
    (np.int8, 1000.0, r"expected whole numbers in \[-128, 127\]"),
    (np.int8, np.nan, r"expected whole numbers"),
    (np.bool_, 0.3, r"expected 0 or 1"),
    (np.bool_, 2.0, r"expected 0 or 1"),
    (np.float32, 1e50, r"overflows dtype float32"),
])
def test_derived_values_must_fit_their_dtype(dtype, value, match):
    spec = Field("odd", "derived", dtype=dtype)

    @attrs.define(frozen=True)
    class Odd(Force):
        fields = (spec,)

        def acceleration(self, sim, x, v, t):
            return np.zeros_like(x)

        def update_fields(self, ev, fields):
            return {"odd": np.where(np.arange(ev.rho.size) == 3, value, 1.0)}

    sim, _, _ = _tube(toy=False)
    with pytest.raises(NumericalError, match=r"Odd.update_fields: field 'odd' = .* at "
                                             r"particle\(s\) \[3\].? " + match):
        attrs.evolve(sim, forces=(Odd(),)).run(0.01)


@pytest.mark.parametrize("kwargs, match", [
    ({"dtype": np.int32, "default": 2**40}, r"default = 1099511627776 does not fit"),
    ({"dtype": np.uint8, "default": -1}, r"default = -1 does not fit"),
    ({"dtype": np.int32, "default": 1.5}, r"default = 1.5 does not fit"),
    ({"dtype": np.bool_, "default": 2}, r"default = 2 does not fit"),
    ({"default": "abc"}, r"default = 'abc' does not fit"),
    ({"default": True}, r"default = True; expected a number"),
    ({"dtype": np.float16}, r"expected bool, integer, float32 or float64"),
    ({"swift_name": 123}, r"swift_name = 123; expected a non-empty dataset name"),
    ({"swift_name": "a/b"}, r"swift_name = 'a/b'"),
])
def test_declarations_refuse_what_their_dtype_cannot_hold(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        Field("f", "constant", **kwargs)


@pytest.mark.parametrize("values, match", [
    (["a", "b", "c", "d"], r"values of dtype <U1"),
    ([None, 2, 2, 2], r"values of dtype object"),
    ([0, 2**70, 0, 0], r"values of dtype object"),
    ([1j, 2, 2, 2], r"values of dtype complex128"),
])
def test_field_values_refuse_non_numbers(values, match):
    base = dict(x=np.arange(4.0), v=np.zeros(4), m=np.ones(4), u=np.ones(4), h=np.ones(4))
    with pytest.raises(ParticleError, match=match):
        Particles(**base, fields={MATERIAL: values})


def test_hooks_read_fields_they_cannot_write():
    @attrs.define(frozen=True)
    class Writer(Toy):
        def update_fields(self, ev, fields):
            fields["material"][:] = 99
            return Toy.update_fields(self, ev, fields)

    sim, _, _ = _tube()
    with pytest.raises(ValueError, match="read-only"):
        attrs.evolve(sim, forces=(Writer(),)).run(0.01)


@pytest.mark.parametrize("bad, match", [
    (None, r"the rate of 'q' is NoneType of shape \(\); expected an \(126,\) array"),
    ("abc", r"the rate of 'q' is str"),
])
def test_a_bad_hook_value_is_named(bad, match):
    @attrs.define(frozen=True)
    class Bad(Toy):
        def update_fields(self, ev, fields):
            out = Toy.update_fields(self, ev, fields)
            out["q"] = bad
            return out

    sim, _, _ = _tube()
    with pytest.raises(ParameterError, match=match):
        attrs.evolve(sim, forces=(Bad(),)).run(0.01)


def test_set_state_refuses_a_wrong_number_of_columns():
    sim, _, _ = _tube()
    x, v, u, w = sim.get_state()
    with pytest.raises(ParameterError, match=r"w has shape \(126, 3\); expected \(126, 2\)"):
        sim.set_state(x, v, u, np.zeros((x.shape[0], 3)))


def test_resume_accepts_the_same_fields_in_another_order(tmp_path):
    sim, _, _ = _tube()
    ck = tmp_path / "ck.npz"
    sim.run(0.01, checkpoint=ck)
    p = _tube()[0].particles
    reordered = Particles(x=p.x, v=p.v, m=p.m, u=p.u, h=p.h, rho=p.rho, fixed=p.fixed,
                          fields={Q_U: p.fields["q_u"],
                                  attrs.evolve(MATERIAL, doc="another text"):
                                      p.fields["material"]})
    other = attrs.evolve(_tube()[0], particles=reordered)
    assert list(other.particles.specs) != list(sim.particles.specs)
    other.run(0.01, resume=load(ck))                  # t_end as the checkpoint's


def test_particles_fields_must_match_their_declarations():
    base = dict(x=np.arange(4.0), v=np.zeros(4), m=np.ones(4), u=np.ones(4), h=np.ones(4))
    p = Particles(**base, fields={MATERIAL: 1})
    p.fields["zz"] = np.zeros(4)
    with pytest.raises(ParticleError, match=r"fields \['zz'\] have values without a declaration"):
        p.copy()
    q = Particles(**base, fields={MATERIAL: 1})
    q.fields["material"] = np.zeros(4)             # float64 in an int32 field
    with pytest.raises(ParticleError, match="holds dtype float64; its declaration says int32"):
        q.validate()


def test_swift_writer_refuses_undeclared_or_non_finite_fields(tmp_path):
    pytest.importorskip("h5py")
    from sphkit.io.swift import read_swift_fields, write_swift_ics

    n, units = 4, {"length": 1.0, "mass": 1.0, "time": 1.0}
    args = (np.random.default_rng(1).random((n, 3)), np.zeros((n, 3)), np.ones(n),
            np.full(n, 0.1), np.ones(n))
    with pytest.raises(ParameterError, match="expected sphkit.fields.Field"):
        write_swift_ics(tmp_path / "a.hdf5", *args, units=units, fields={"material": [0] * 4})
    with pytest.raises(ParameterError, match=r"particles \[2\] are not valid; expected finite"):
        write_swift_ics(tmp_path / "b.hdf5", *args, units=units,
                        fields={Q: [1.0, 1.0, np.nan, 1.0]})
    write_swift_ics(tmp_path / "c.hdf5", *args, units=units)
    with pytest.raises(ParameterError, match="expected sphkit.fields.Field"):
        read_swift_fields(tmp_path / "c.hdf5", ["material"])


def test_nan_in_the_initial_state_is_named_as_such():
    sim, _, _ = _tube()
    sim.particles.fields["q"][5] = np.nan
    with pytest.raises(NumericalError, match=r"q became non-finite at particle\(s\) \[5\] in "
                                             r"the initial state"):
        sim.run(0.01)
