"""Engine-level checks: conservation, periodicity, energy audit, determinism, restarts."""
import copy
import math

import numpy as np
import pytest

from grainlaw.dem.engine import layout as L
from grainlaw.dem.engine.simulation import STABLE_FRACTION
from grainlaw.dem import (Particles, Simulation, box, ContactLaw, LinearNormal, CoulombTangential,
                 RollingResistance, ServoSettings)
from grainlaw.dem.lab.packing import random_packing

pytestmark = pytest.mark.slow  # DEM runs on compacted packings (the fast lane leaves them out)


def _gas(dim, n=60, seed=0):
    parts, cell = random_packing(n, (0.8e-3, 1.2e-3), dim=dim, seed=seed,
                                 packing_fraction=0.25 if dim == 3 else 0.4)
    rng = np.random.default_rng(seed)
    v = rng.normal(0, 1.0, (n, 3))
    w = rng.normal(0, 300.0, (n, 3))
    if dim == 2:
        v[:, 2] = 0
        w[:, :2] = 0
    parts = Particles.create(dim, parts.positions, parts.radius, 2650.0, velocities=v,
                             angular_velocities=w)
    law = ContactLaw(LinearNormal(kn=1e5 if dim == 3 else 1e8), CoulombTangential(mu=0.0))
    # the O((ω dt)²) energy error of contact onset/release inside a step is ~1e-4 of the
    # impact energy at safety 0.01, so the whole gas stays well within 1e-4
    return Simulation(parts, cell, law, safety=0.01)


@pytest.mark.parametrize("dim", [3, 2])
def test_frictionless_gas_conserves_energy_and_momentum(dim):
    sim = _gas(dim)
    m = sim.particles.mass
    p0 = (m[:, None] * sim.velocities).sum(0)
    scale = (m[:, None] * np.abs(sim.velocities)).sum()
    sim.run(1)
    e1 = sim.energy()["total"]
    collisions = 0
    for _ in range(100):
        sim.run(100)
        collisions += sim.state.acc[L.A_NC] > 0
    assert collisions > 20
    e = sim.energy()
    assert sim.state.acc[L.A_NREB] > 1  # particles moved through the list
    assert abs(e["total"] - e1) / e1 < 1e-4
    assert e["friction"] == 0 and e["local_damping"] == 0 and e["boundary_work"] == 0
    p = (m[:, None] * sim.velocities).sum(0)
    assert np.all(np.abs(p - p0) < 1e-13 * scale)


def _pair_sim(cell, xa, xb, vrel=(-0.02, 0.03, -0.01)):
    r = 1e-3
    v = np.array([np.zeros(3), np.asarray(vrel)])
    parts = Particles.create(3, np.array([xa, xb]), [r, r], 2650.0, velocities=v)
    law = ContactLaw(LinearNormal(kn=1e5), CoulombTangential(mu=0.3),
                     RollingResistance(mu_r=0.05))
    return Simulation(parts, cell, law, safety=0.1, sort=False)


@pytest.mark.parametrize("shear", [0.0, 0.35])
def test_pair_across_periodic_boundary_feels_the_same_force(shear):
    L = 10e-3
    h = np.diag([L, L, L])
    h[0, 1] = shear * L  # second cell vector leans over: a sheared cell
    l = np.array([1.2e-3, 1.35e-3, 0.75e-3])  # overlapping pair, |l| ≈ 1.96 mm
    inside = _pair_sim(h, [5e-3, 4e-3, 5e-3], np.array([5e-3, 4e-3, 5e-3]) + l)
    # same pair straddling the y face (and so, in the sheared cell, shifted in x too)
    xa = np.array([3e-3 + shear * L * 0.99, 0.99 * L, 5e-3])
    xb = xa + l - h[:, 1]
    across = _pair_sim(h, xa, xb)
    touching = 0
    for _ in range(60):
        inside.run(1)
        across.run(1)
        fa, fb = inside.state.frc, across.state.frc
        touching += np.abs(fa).max() > 0
        np.testing.assert_allclose(fb, fa, rtol=1e-9, atol=1e-9 * np.abs(fa).max())
        np.testing.assert_allclose(across.stress, inside.stress, rtol=1e-9, atol=1e-9)
    assert touching > 10


def _shear_energy_run(sim, steps, dim, rolling=False):
    sim.set_friction(0.5)
    if rolling:
        from dataclasses import replace
        sim.law = replace(sim.law, rolling=RollingResistance(mu_r=0.1))
    lateral = {"22": 100e3, "33": 100e3} if dim == 3 else {"22": 100e3}
    sim.mark_reference()
    sim.control(strain_rate={"11": 3.0}, stress=lateral)
    e0 = sim.energy()
    sim.run(steps)
    e1 = sim.energy()
    work = e1["boundary_work"] - e0["boundary_work"]
    residual = e1["total"] - e0["total"]
    return work, residual, e1, e0


@pytest.mark.parametrize("rolling", [False, True])
def test_energy_balance_of_dense_frictional_packing_3d(packing3d, rolling):
    sim = Simulation.load_checkpoint(packing3d)
    work, residual, e1, e0 = _shear_energy_run(sim, 15_000, 3, rolling)
    assert sim.strain()[0, 0] > 0.05
    assert work > 0 and e1["friction"] - e0["friction"] > 0.1 * work
    assert abs(residual) < 1e-3 * work, (residual / work, e1)
    # rolling resistance added to a sample prepared without it: the run switched to the
    # kernel with the rolling loop (a compile-time switch), which stored rolling moments
    npairs = int(sim.state.acc[L.A_NPAIRS])
    assert (np.abs(sim.state.hs[3:6, :npairs]).max() > 0) == rolling


def test_energy_balance_of_dense_frictional_packing_2d(packing2d):
    sim = Simulation.load_checkpoint(packing2d)
    work, residual, e1, e0 = _shear_energy_run(sim, 15_000, 2)
    assert work > 0 and e1["friction"] - e0["friction"] > 0.1 * work
    assert abs(residual) < 1e-3 * work, (residual / work, e1)


def test_compaction_reaches_target_pressure(packing3d, packing2d):
    for path, dim in ((packing3d, 3), (packing2d, 2)):
        sim = Simulation.load_checkpoint(path)
        s = np.diag(sim.stress)[:dim]
        assert np.all(np.abs(s - 100e3) < 0.01 * 100e3)
        assert sim.unbalanced_force < 0.02
        c = sim.coordination()
        assert c["Z"] > (4.0 if dim == 3 else 3.0)


def _state(sim):
    a = sim.state
    return [a.pdat.copy(), a.hs.copy(), a.h.copy(), a.acc.copy()]


def test_spatial_sort_keeps_the_input_mapping(tmp_path):
    parts, cell = random_packing(100, dim=3, seed=4)
    sim = Simulation(parts, cell)
    assert not np.array_equal(sim.order, np.arange(100))
    np.testing.assert_array_equal(sim.positions, parts.positions[sim.order])
    np.testing.assert_array_equal(sim.radius, parts.radius[sim.order])
    sim.save_checkpoint(tmp_path / "c.npz")
    np.testing.assert_array_equal(Simulation.load_checkpoint(tmp_path / "c.npz").order, sim.order)


@pytest.mark.parametrize("fraction, stable", [(0.7, True), (0.9, False)])
def test_where_the_leapfrog_becomes_unstable(packing3d, fraction, stable):
    """A dense frictional packing is stable at the accepted limit (0.7 of min √(m/k)) and
    not at 0.9: there its fastest modes sit at the Nyquist limit, which shows as a negative
    kinetic energy ½ m v_{n−½}·v_{n+½} (velocities flipping sign every step)."""
    sim = Simulation.load_checkpoint(packing3d)
    sim.set_friction(0.5)
    sim.dt = fraction * sim.dt_critical  # bypasses the check on purpose
    sim.local_damping = 0.0
    sim.control(strain_rate={"11": 1.0}, stress={"22": 100e3, "33": 100e3})
    lowest = np.inf
    for _ in range(20):
        sim.run(500)
        e = sim.energy()
        lowest = min(lowest, e["kinetic_translational"] + e["kinetic_rotational"])
    assert (lowest > 0) == stable, lowest
    if fraction > STABLE_FRACTION:
        with pytest.raises(ValueError, match="stability limit"):
            Simulation(sim.particles, sim.cell, sim.law, dt=fraction * sim.dt_critical)


def test_checkpoint_resume_is_bit_identical(packing3d, tmp_path):
    ref = Simulation.load_checkpoint(packing3d)
    ref.set_friction(0.5)
    ref.control(strain_rate={"11": 3.0}, stress={"22": 100e3, "33": 100e3})
    ref.run(700)
    ck = tmp_path / "mid.npz"
    ref.save_checkpoint(ck)
    ref.run(900)
    resumed = Simulation.load_checkpoint(ck)
    resumed.run(900)
    for a, b in zip(_state(ref), _state(resumed)):
        assert np.array_equal(a, b)


def test_same_seed_same_run_and_thread_count_independent():
    runs = []
    # the serial kernel, then the parallel one forced (200 particles would run serially)
    for threads, kernel in ((1, "serial"), (2, "parallel"), (2, "parallel")):
        parts, cell = random_packing(200, dim=3, seed=11)
        law = ContactLaw(LinearNormal(kn=1e5), CoulombTangential(mu=0.3, ks=0.75e5))
        sim = Simulation(parts, cell, law, local_damping=0.2, threads=threads,
                         servo=ServoSettings(gain=0.05, max_rate=2.0), kernel=kernel)
        sim.control(stress={"11": 50e3, "22": 50e3, "33": 50e3})
        sim.run(3000)
        assert sim.threading()["kernel"] == kernel
        runs.append(_state(sim))
    assert np.abs(runs[0][0]).max() > 0
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            assert np.array_equal(a, b)
    parts, cell = random_packing(200, dim=3, seed=12)
    assert not np.array_equal(parts.positions, random_packing(200, dim=3, seed=11)[0].positions)


# ---------------------------------------------------------------------------- bad input
def _ok_parts():
    return Particles.create(3, [[1e-3, 1e-3, 1e-3], [5e-3, 5e-3, 5e-3]], [1e-3, 1e-3], 2650.0)


@pytest.mark.parametrize("make, words", [
    (lambda: Particles.create(3, [[0, 0, 0]], [-1e-3]), "radius"),
    (lambda: Particles.create(3, [[0, 0, 0]], [0.0]), "radius"),
    (lambda: Particles.create(3, [[0, 0, 0]], [1e-3], density=0.0), "density"),
    (lambda: Particles.create(3, [[np.nan, 0, 0]], [1e-3]), "positions"),
    (lambda: Particles.create(3, [[0, 0]], [1e-3, 1e-3]), "positions"),
    (lambda: LinearNormal(kn=-1.0), "kn"),
    (lambda: LinearNormal(kn=0.0), "kn"),
    (lambda: LinearNormal(kn=None, modulus=-5.0), "modulus"),
    (lambda: LinearNormal(kn=1e5, damping=1.0), "damping"),
    (lambda: LinearNormal(kn=1e5, damping=-0.1), "damping"),
    (lambda: CoulombTangential(mu=-0.1), "friction"),
    (lambda: CoulombTangential(mu=0.5, ks=0.0), "ks"),
    (lambda: RollingResistance(mu_r=-1.0), "mu_r"),
    (lambda: Simulation(_ok_parts(), box([0.01] * 3), local_damping=1.0), "local_damping"),
    (lambda: Simulation(_ok_parts(), box([0.01] * 3), local_damping=-0.2), "local_damping"),
    (lambda: Simulation(_ok_parts(), box([0.01] * 3), dt=0.0), "dt"),
    (lambda: Simulation(_ok_parts(), box([0.01] * 3), dt=-1e-6), "dt"),
    (lambda: Simulation(_ok_parts(), box([0.01] * 3), dt=1.0), "stability limit"),
    (lambda: box([0.01, -0.01, 0.01]), "cell lengths"),
])
def test_bad_input_is_a_named_value_error(make, words):
    with pytest.raises(ValueError, match=words):
        make()


def test_hertz_is_refused_for_disks():
    from grainlaw.dem import HertzNormal, MindlinTangential
    disks = Particles.create(2, [[1e-3, 1e-3], [5e-3, 5e-3]], [1e-3, 1e-3])
    with pytest.raises(ValueError, match="LinearNormal"):
        Simulation(disks, box([0.01, 0.01], 2), ContactLaw(HertzNormal(), MindlinTangential()))


def test_time_step_limit_message_states_range():
    sim_ok = Simulation(_ok_parts(), box([0.01] * 3))
    with pytest.raises(ValueError, match=r"dt must be in \(0, "):
        Simulation(_ok_parts(), box([0.01] * 3), dt=1.01 * sim_ok.dt_stable)
    Simulation(_ok_parts(), box([0.01] * 3), dt=sim_ok.dt_stable)  # the limit itself is fine
    assert sim_ok.dt == pytest.approx(0.25 * sim_ok.dt_critical)


def test_bad_control_raises():
    sim = Simulation(_ok_parts(), box([0.01] * 3))
    with pytest.raises(ValueError, match="unknown"):
        sim.control(strain_rate={"44": 1.0})
    with pytest.raises(ValueError, match="twice"):
        sim.control(strain_rate={"11": 1.0}, stress={"11": 1e5})
    with pytest.raises(ValueError, match="> 0 Pa"):
        sim.control(stress={"11": -1e5})
    with pytest.raises(ValueError, match="mean_stress"):
        sim.control(stress={"22": 1e5}, mean_stress=-3.0)
    with pytest.raises(ValueError, match="finite"):
        sim.control(strain_rate={"11": float("nan")})


def test_full_velocity_gradient_drives_the_cell():
    """A rigid rotation L = W (skew) turns the cell without straining it."""
    sim = Simulation(_ok_parts(), box([0.01] * 3))
    w = 50.0
    sim.control(velocity_gradient=[[0, -w, 0], [w, 0, 0], [0, 0, 0]])
    steps = 2000
    sim.run(steps)
    angle = w * sim.dt * steps
    h = sim.cell
    # forward Euler on H: the rotation angle is exact to O(w dt), the stretch to O((w dt)^2)
    assert math.atan2(h[1, 0], h[0, 0]) == pytest.approx(angle, rel=1e-3)
    assert np.linalg.norm(h[:, 0]) / 0.01 - 1 < steps * (w * sim.dt) ** 2
    with pytest.raises(ValueError, match="velocity_gradient"):
        sim.control(velocity_gradient=np.ones((2, 2)))
    with pytest.raises(ValueError, match="not both"):
        sim.control(strain_rate={"11": 1.0}, velocity_gradient=np.zeros((3, 3)))


def test_rolling_resistance_is_elastic_then_capped():
    """Rolling moment kr·θ_roll until it reaches mu_r fn R*, then held at that cap."""
    r, rho, kn, mu_r = 1e-3, 2650.0, 1e5, 0.1
    x = np.array([[5e-3, 5e-3, 5e-3], [5e-3 + 2 * r - 1e-5, 5e-3, 5e-3]])
    w = np.array([[0.0, 0.0, 0.0], [0.0, 20.0, 0.0]])  # rolls about y, normal along x
    parts = Particles.create(3, x, [r, r], rho, angular_velocities=w)
    law = ContactLaw(LinearNormal(kn=kn), CoulombTangential(mu=0.5, ks=0.75 * kn),
                     RollingResistance(mu_r=mu_r))
    sim = Simulation(parts, box([0.01] * 3), law, safety=0.005, sort=False)
    kr, rstar = 0.75 * kn * (r / 2) ** 2, r / 2
    theta = 0.0
    capped = elastic = 0
    for _ in range(5000):
        w_before = sim.angular_velocities
        sim.run(1)
        theta += (w_before[1, 1] - w_before[0, 1]) * sim.dt
        m = np.linalg.norm(sim.state.hs[3:6, 0])
        l = np.diff(sim.positions, axis=0)[0]
        fn = sim.state.o[0:3, 0] @ (l / np.linalg.norm(l))  # normal force of this step
        if fn <= 0:
            break  # the pair has separated
        cap = mu_r * fn * rstar
        assert m <= cap * (1 + 1e-6)
        if kr * theta < 0.5 * cap:
            assert m == pytest.approx(kr * theta, rel=2e-2)
            elastic += 1
        elif kr * theta > 2 * cap:
            assert m == pytest.approx(cap, rel=2e-2)
            capped += 1
    assert elastic > 5 and capped > 5


def test_kernel_reads_the_state_fields_by_name():
    # the kernel takes (nsteps, StepConfig, scratch, EngineState.as_kernel_tuple()) and
    # unpacks both tuples by name: the tuple carries every EngineState field in order, the
    # kernel reads each field it is given, and each StepConfig field
    import inspect
    import re
    from grainlaw.dem.engine import step
    from grainlaw.dem.engine.state import EngineState, KernelState
    assert list(inspect.signature(step._advance).parameters) == ["nsteps", "cfg", "gs", "st"]
    assert KernelState._fields == EngineState.names()
    src = inspect.getsource(step._advance)
    assert set(re.findall(r"\bst\.(\w+)", src)) == set(EngineState.names())
    assert set(re.findall(r"\bcfg\.(\w+)", src)) == set(step.StepConfig._fields)
    for name in EngineState.names():   # unpacked into a local of the same name
        assert re.search(rf"^    {name} = st\.{name}$", src, re.M), name
    parts, cell = random_packing(20, dim=3, seed=1)
    st = Simulation(parts, cell).state
    kt = st.as_kernel_tuple()
    assert all(a is b for a, b in zip(kt, st.arrays())) and len(kt) == len(st.arrays())


def test_step_config_has_one_type_per_field():
    # a numpy bool or an int where the kernels were compiled for a bool or a float would
    # type a new specialisation of the kernel (a cold compile of ~30 s)
    from grainlaw.dem.engine.step import StepConfig
    c = StepConfig.of(np.int64(3), 1, 2e-5, 0, np.bool_(True), np.array([1.0, 2]))
    assert [type(v) for v in c] == [int, float, float, float, bool, tuple]
    assert all(type(x) is float for x in c.lp)


def test_step_status_codes_are_named():
    from grainlaw.dem.engine import layout, StepStatus
    assert [int(s) for s in StepStatus] == [layout.ST_DONE, layout.ST_PAIR_CAPACITY,
                                            layout.ST_STOPPED, layout.ST_NON_FINITE,
                                            layout.ST_REORDER]


def test_pair_arrays_grow_keeping_the_listed_pairs():
    from grainlaw.dem.engine.state import EngineState
    parts, cell = random_packing(50, dim=3, seed=2)
    sim = Simulation(parts, cell, ContactLaw(LinearNormal(kn=1e5), CoulombTangential(mu=0.3)))
    sim.control(stress={"11": 1e5, "22": 1e5, "33": 1e5})
    sim.run(300)
    st = sim.state
    k = st.npairs
    before = {f: getattr(st, f).copy() for f in ("pij", "hs", "o", "adj")}
    st.grow(st.capacity * 3)
    assert st.capacity > 3 * k
    assert np.array_equal(st.pij[:k], before["pij"][:k])
    assert np.array_equal(st.hs[:, :k], before["hs"][:, :k])
    assert np.array_equal(st.o[:, :k], before["o"][:, :k])
    assert np.array_equal(st.adj[:k], before["adj"][:k])
    assert set(EngineState.names()) <= set(st.as_dict())


@pytest.mark.parametrize("law_name", ["linear", "per_radius", "hertz", "linear_damped",
                                      "hertz_damped"])
def test_each_kind_of_law_gets_its_own_force_loop(law_name):
    """The force loop is compiled once per kind of law with its switches as constants
    (``contact.pair_loops``): each kind's normal force on an approaching pair must be its
    own formula, so a law dispatched to the wrong loop fails here."""
    from grainlaw.dem import HertzNormal, MindlinTangential
    from grainlaw.dem.engine import step
    from grainlaw.dem.engine.contact import law_kind, pair_loops, LAW_KINDS
    r, rho, delta, vn0, zeta = 1e-3, 2650.0, 1e-5, 0.05, 0.3
    x = np.array([[5e-3, 5e-3, 5e-3], [5e-3 + 2 * r - delta, 5e-3, 5e-3]])
    v = np.array([[0.0, 0.0, 0.0], [-vn0, 0.0, 0.0]])   # j approaches i
    m_star = 0.5 * rho * 4.0 / 3.0 * math.pi * r ** 3
    damping = zeta if law_name.endswith("_damped") else 0.0
    if law_name.startswith("hertz"):
        normal = HertzNormal(youngs_modulus=70e9, poisson=0.25, damping=damping)
        law = ContactLaw(normal, MindlinTangential(mu=0.5))
        kn = 2 * normal.e_star * math.sqrt(r / 2 * delta)
        fn = 4 / 3 * normal.e_star * math.sqrt(r / 2) * delta ** 1.5
    elif law_name == "per_radius":
        law = ContactLaw(LinearNormal(kn=None, modulus=2e8), CoulombTangential(mu=0.5))
        kn = 2e8 * r        # r_eff = 2 r r / (r + r) = r
        fn = kn * delta
    else:
        law = ContactLaw(LinearNormal(kn=2e5, damping=damping), CoulombTangential(mu=0.5))
        kn = 2e5
        fn = kn * delta
    fn += 2 * damping * math.sqrt(m_star * kn) * vn0  # the dashpot resists the approach
    lp = law.to_array()
    kind, damped, frictional = law_kind(lp)
    assert frictional
    assert LAW_KINDS[kind] == {"linear": "linear", "per_radius": "linear_per_radius",
                               "hertz": "hertz_mindlin"}[law_name.replace("_damped", "")]
    assert damped == (damping > 0)
    # the step kernel of this law is named after its kind (made lazily, compiled on first call)
    assert step.kernel(False, tuple(lp)).py_func.__name__ == (
        "advance_serial_" + LAW_KINDS[kind] + ("_damped" if damped else ""))
    # one approaching pair through this kind's force loop (cheaper to compile than a kernel)
    forces, _ = pair_loops(kind, damped)
    g = np.zeros((L.G_ROWS, L.PAIR_CHUNK))
    g[0:3, 0] = x[1] - x[0]
    g[3:6, 0] = v[1] - v[0]
    g[L.G_RI, 0] = g[L.G_RJ, 0] = r
    g[L.G_MSTAR, 0] = m_star
    hs, o, out = np.zeros((L.HIST_ROWS, 1)), np.zeros((L.O_ROWS, 1)), np.zeros(L.NACC)
    forces(tuple(lp), 1e-7, 0, 1, g, hs, o, out)
    f = o[0:3, 0]       # force on j, along +x (from i to j)
    assert f[0] == pytest.approx(fn, rel=1e-9)
    assert abs(f[1]) + abs(f[2]) < 1e-12 * fn
    assert out[12] == 1.0           # one contact


@pytest.mark.parametrize("law_name", ["linear_damped", "hertz"])
def test_frictionless_loop_is_the_frictional_loop_at_zero_friction(law_name):
    """A law with μ = 0 and no rolling resistance gets a force loop without spins,
    tangential springs and torques. A Coulomb cap of zero gives the same thing, so the two
    loops must agree on every output, pair by pair, for pairs with random overlaps, relative
    velocities, spins and stale shear histories (to round-off: the loops' arithmetic is
    grouped differently), and both must leave the shear history at zero. Fails if the
    frictionless loop drops a normal or viscous term, or keeps a tangential one."""
    from grainlaw.dem import HertzNormal, MindlinTangential
    from grainlaw.dem.engine import step
    from grainlaw.dem.engine.contact import law_kind, pair_loops
    if law_name == "hertz":
        law = ContactLaw(HertzNormal(youngs_modulus=70e9, poisson=0.25),
                         MindlinTangential(mu=0.0))
    else:
        law = ContactLaw(LinearNormal(kn=2e5, damping=0.3), CoulombTangential(mu=0.0, ks=1.5e5))
    lp = law.to_array()
    kind, damped, frictional = law_kind(lp)
    assert not frictional and damped == (law_name == "linear_damped")
    # one compilation of the step serves the law with and without friction (the force loop
    # is picked at run time)
    with_friction = law.with_friction(0.5).to_array()
    assert step.kernel(False, tuple(lp)) is step.kernel(False, tuple(with_friction))
    rng = np.random.default_rng(11)
    npair, r = 200, 1e-3
    g = np.zeros((L.G_ROWS, L.PAIR_CHUNK))
    nrm = rng.normal(size=(3, npair))
    nrm /= np.linalg.norm(nrm, axis=0)
    g[0:3, :npair] = nrm * (2 * r * rng.uniform(0.97, 1.03, npair))   # about half touch
    g[3:6, :npair] = rng.normal(size=(3, npair)) * 0.05
    g[6:12, :npair] = rng.normal(size=(6, npair)) * 50.0
    g[L.G_RI, :npair] = g[L.G_RJ, :npair] = r
    g[L.G_MSTAR, :npair] = 5e-6
    res = []
    for fr in (True, False):
        forces, _ = pair_loops(kind, damped, fr)
        hs = np.zeros((L.HIST_ROWS, npair))
        hs[0:3] = rng.normal(size=(3, npair)) * 1e-3 if fr else 0.0   # stale history: capped
        o, out = np.zeros((L.O_ROWS, npair)), np.zeros(L.NACC)
        forces(tuple(lp), 1e-7, 0, npair, g, hs, o, out)
        res.append((o, hs, out))
    (o1, h1, a1), (o0, h0, a0) = res
    assert 50 < a0[12] < 150 and a0[12] == a1[12]          # the same contacts
    scale = np.abs(o1[0:3]).max()
    np.testing.assert_allclose(o0[0:3], o1[0:3], rtol=0, atol=1e-12 * scale)
    assert np.all(o0[3:9] == 0) and np.abs(o1[3:9]).max() < 1e-12 * scale * r
    assert np.all(h0[0:3] == 0) and np.all(h1[0:3] == 0)
    np.testing.assert_allclose(h0[6:9], h1[6:9], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(a0[:10], a1[:10], rtol=1e-12, atol=1e-15 * abs(a1[:9]).max())
    assert h0[6:9].any() == (law_name == "linear_damped")
    np.testing.assert_allclose(a0[11:17], a1[11:17], rtol=1e-12)
    # the frictional loop books the stale shear forces it removes as slip work; without a
    # history there is none (Simulation.run releases a stale one through that loop first)
    assert a0[10] == 0 and a1[10] > 0 and a0[17] == a1[17] == 0


def test_pair_loops_refuse_an_unknown_kind():
    from grainlaw.dem.engine.contact import law_kind, pair_loops
    with pytest.raises(ValueError, match="kind must be 0, 1 or 2"):
        pair_loops(3, False)
    with pytest.raises(ValueError, match="lp must be a packed ContactLaw"):
        law_kind(np.zeros(3))


def test_no_contact_is_missed_between_list_builds():
    """The list is rebuilt when the two largest non-affine displacements since the build
    plus the affine part could have closed a listed-out gap by the skin; every pair that
    overlaps at the start of a step must then be in that step's list (brute force, minimum
    image, 1500 steps of a fast, compressed gas)."""
    sim = _gas(3, n=80, seed=4)
    sim.control(strain_rate={"11": 50.0, "22": 50.0, "33": 50.0})
    st = sim.state
    checked = 0
    for _ in range(1500):
        x = st.pdat[:, :3].copy()
        r = st.pdat[:, L.PR].copy()
        h = st.h.copy()
        sim.run(1)
        s = x @ np.linalg.inv(h).T
        ds = s[None, :, :] - s[:, None, :]
        ds -= np.round(ds)
        d = np.linalg.norm(ds @ h.T, axis=2)
        i, j = np.nonzero(np.triu(d < r[:, None] + r[None, :], 1))
        listed = {(int(a), int(b)) for a, b in st.pij[:st.npairs, :2]}
        assert {(int(a), int(b)) for a, b in zip(i, j)} <= listed
        checked += len(i)
    assert checked > 500 and st.acc[L.A_NREB] > 10


def test_removing_friction_releases_the_stored_shear_forces_once(packing3d, monkeypatch):
    """After friction is removed the run takes its frictionless loop, which stores no shear
    force; the shear forces a frictional run left are first released by one step of the
    frictional loop. Against the frictional loop for every step (what the engine ran before
    it had a frictionless one): the same dissipation, energies and positions to round-off."""
    from grainlaw.dem.engine import step
    base = Simulation.load_checkpoint(packing3d)
    base.set_friction(0.5)
    base.control(strain_rate={"33": 5.0}, stress={"11": 100e3, "22": 100e3})
    base.run(400)
    assert np.abs(base.state.hs[0:3]).max() > 0
    runs = {}
    for forced in (False, True):
        sim = copy.deepcopy(base)
        sim.set_friction(0.0)
        if forced:
            plain = step.kernel

            def frictional_always(par, lp, bodies=False):
                k = plain(par, lp, bodies)
                # the StepConfig's ``frictional`` picks the force loop: always the frictional one
                return lambda n, cfg, gs, st: k(n, cfg._replace(frictional=True), gs, st)
            monkeypatch.setattr(step, "kernel", frictional_always)
        sim.run(300)
        monkeypatch.undo()
        assert not sim.state.hs[0:3].any()
        runs[forced] = sim
    new, old = runs[False], runs[True]
    e_new, e_old = new.energy(), old.energy()
    assert e_new["friction"] > base.energy()["friction"]        # the release, booked
    for k in ("friction", "elastic", "kinetic_translational", "boundary_work", "total"):
        assert e_new[k] == pytest.approx(e_old[k], rel=1e-9, abs=1e-12 * abs(e_old["elastic"]))
    np.testing.assert_allclose(new.state.pdat[:, :3], old.state.pdat[:, :3], rtol=0,
                               atol=1e-12 * new.cell[0, 0])
