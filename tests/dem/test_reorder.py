"""Reordering the engine's rows along a Morton curve (``Simulation(reorder=...)``) and the
parallel neighbour rebuild.

* A run that reorders equals one that does not to round-off — not bit for bit: the
  per-particle and global sums run over the pairs in another order — in the simulation's
  particle order, which every accessor keeps; across a checkpoint the reordered run
  continues bit for bit.
* The parallel rebuild (binning, gather, search, history merge) gives the very pair list,
  history and adjacency of the serial one, in the same order, on compressed, sheared and
  2D cells.
"""
import numpy as np
import numba
import pytest

from grainlaw.dem import Simulation
from grainlaw.dem.engine import layout as K, pairs
from grainlaw.dem.engine import simulation as S
from grainlaw.dem.engine.pairs import morton_order

from conftest import compacted


@pytest.fixture
def eager_reorder(monkeypatch):
    """Reorder at a build where more pairs than at the baseline, or more than half of them,
    lie more than 4 rows apart: small packings then reorder often (the defaults reorder
    only large ones)."""
    monkeypatch.setattr(S, "REORDER_WINDOW", 4)
    monkeypatch.setattr(S, "REORDER_FACTOR", 1.0)
    monkeypatch.setattr(S, "REORDER_MARGIN", 0.0)
    monkeypatch.setattr(S, "REORDER_FAR_MAX", 0.5)


def _frac_close(a, b, cell, tol):
    """Centres equal up to periodic images, to ``tol`` of the cell."""
    d = np.linalg.solve(cell, (a - b).T).T
    d -= np.round(d)
    return np.abs(d).max() <= tol


def _sheared(sim, steps):
    sim.set_friction(0.5)
    sim.mark_reference()
    lateral = {"22": 100e3, "33": 100e3} if sim.dim == 3 else {"22": 100e3}
    sim.control(strain_rate={"11": 30.0}, stress=lateral)
    sim.run(steps)


def test_morton_order_is_a_permutation_and_local():
    rng = np.random.default_rng(1)
    cell = np.array([[1.0, 0.3, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    x = (cell @ rng.random((3, 4000))).T
    o = morton_order(x, cell)
    assert np.array_equal(np.sort(o), np.arange(4000))
    # consecutive particles along the curve are close: far closer than a random order
    s = np.linalg.solve(cell, x[o].T).T % 1.0
    step = np.abs(np.diff(s, axis=0)).sum(axis=1)
    s_rand = np.linalg.solve(cell, x.T).T % 1.0
    step_rand = np.abs(np.diff(s_rand, axis=0)).sum(axis=1)     # ~1: input order is random
    assert np.median(step) < 0.2 * np.median(step_rand)
    assert np.array_equal(morton_order(x + cell[:, 0], cell), o)   # periodic in the cell
    with pytest.raises(ValueError, match="dim"):
        morton_order(x, cell, dim=1)


def test_reorder_argument_is_checked(packing3d):
    sim = Simulation.load_checkpoint(packing3d)
    with pytest.raises(ValueError, match="reorder"):
        sim.set_reorder("yes")
    assert Simulation.__init__.__kwdefaults__["reorder"] == "auto"
    from grainlaw.dem import ContactLaw
    from grainlaw.dem.engine.clumps import ClumpShape, Clumps
    shape = ClumpShape.from_members([[0, 0, 0], [1.2e-3, 0, 0]], [1e-3, 0.8e-3])
    cl = Clumps.create([shape], [0], [[5e-3, 5e-3, 5e-3]], [[1.0, 0, 0, 0]])
    with pytest.raises(ValueError, match="reorder=True needs a packing without clumps"):
        Simulation(None, np.eye(3) * 20e-3, ContactLaw(), clumps=cl, dt=3e-6, reorder=True)
    with pytest.raises(ValueError, match="reorder must be"):
        Simulation(None, np.eye(3) * 20e-3, ContactLaw(), clumps=cl, dt=3e-6, reorder="on")
    sim = Simulation(None, np.eye(3) * 20e-3, ContactLaw(), clumps=cl, dt=3e-6)
    assert sim.state.spar[K.S_REORDER_FACTOR] == 0.0          # auto: clumps stay in order


@pytest.mark.slow
@pytest.mark.parametrize("dim", [3, 2])
def test_a_reordered_run_equals_one_without_to_round_off(dim, eager_reorder, tmp_path):
    base = compacted(250 if dim == 3 else 300, dim)
    path = tmp_path / "p.npz"
    base.save_checkpoint(path)
    plain = Simulation.load_checkpoint(path)
    moved = Simulation.load_checkpoint(path)
    moved.set_reorder(True)
    _sheared(plain, 600)
    _sheared(moved, 600)
    assert moved.reorders >= 2 and plain.reorders == 0
    assert moved.rows_to_particles is not None
    assert not np.array_equal(moved.rows_to_particles, np.arange(moved.n))
    cell = plain.cell
    np.testing.assert_allclose(moved.cell, cell, rtol=1e-12, atol=0)
    assert _frac_close(moved.positions, plain.positions, cell, 1e-12)
    np.testing.assert_allclose(moved.velocities, plain.velocities, rtol=0,
                               atol=1e-9 * np.abs(plain.velocities).max())
    np.testing.assert_array_equal(moved.radius, plain.radius)
    np.testing.assert_allclose(moved.stress, plain.stress, rtol=0,
                               atol=1e-9 * np.abs(plain.stress).max())
    e0, e1 = plain.energy(), moved.energy()
    for k in e0:
        assert abs(e1[k] - e0[k]) <= 1e-9 * max(abs(e0["boundary_work"]), 1e-300), k
    # the contacts in the particles' numbering: the same pairs, forces to round-off
    c0, c1 = plain.contacts(), moved.contacts()
    k0 = np.lexsort((c0.j, c0.i))
    assert np.array_equal(c1.i, c0.i[k0]) and np.array_equal(c1.j, c0.j[k0])
    scale = np.abs(c0.fn).max()
    np.testing.assert_allclose(c1.fn, c0.fn[k0], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(c1.ft, c0.ft[k0], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(c1.branch, c0.branch[k0], rtol=0, atol=1e-12)
    assert plain.coordination() == moved.coordination()


@pytest.mark.slow
def test_a_reordered_run_continues_bit_for_bit_across_a_checkpoint(eager_reorder, tmp_path):
    base = compacted(250, 3)
    base.set_reorder(True)
    _sheared(base, 500)
    assert base.reorders >= 1
    path = tmp_path / "c.npz"
    base.save_checkpoint(path)
    resumed = Simulation.load_checkpoint(path)
    assert np.array_equal(resumed.rows_to_particles, base.rows_to_particles)
    before = base.reorders
    base.run(600)
    resumed.run(600)
    assert base.reorders > before
    assert resumed.reorders == base.reorders
    np.testing.assert_array_equal(resumed.rows_to_particles, base.rows_to_particles)
    for name, arr in base.state.as_dict().items():
        np.testing.assert_array_equal(getattr(resumed.state, name), arr, err_msg=name)
    np.testing.assert_array_equal(resumed.positions, base.positions)


def _rebuild(fn, adj_fn, st, dim, skin):
    n = st.pdat.shape[0]
    cap = st.capacity
    new_ij = np.zeros((cap, 3), np.int32)
    new_hist = np.full((K.HIST_ROWS, cap), np.nan)
    new_off = np.zeros(n + 1, np.int64)
    cnt = fn(st.pdat, st.grp, st.h, dim, skin, st.pij, st.hs, st.pair_off, new_ij, new_hist,
             new_off)
    assert cnt <= cap
    adj_off = np.zeros(n + 1, np.int64)
    adj = np.zeros(cap, np.int32)
    adj_fn(new_ij, cnt, n, adj_off, adj)
    return new_ij[:cnt].copy(), new_hist[:, :cnt].copy(), new_off, adj_off, adj[:cnt].copy()


@pytest.mark.slow
@pytest.mark.parametrize("cell", ["compressed", "sheared", "2d"])
def test_the_parallel_rebuild_gives_the_serial_list_and_history(cell, packing3d, packing2d):
    sim = Simulation.load_checkpoint(packing2d if cell == "2d" else packing3d)
    if cell == "sheared":
        sim.set_friction(0.5)
        sim.control(strain_rate={"13": 20.0}, stress={"11": 100e3, "22": 100e3, "33": 100e3})
        sim.run(1500)
        assert abs(sim.shear_strain("13")) > 1e-3
    else:
        _sheared(sim, 1500)
    st = sim.state
    assert np.any(st.hs[0:3, :st.npairs] != 0)          # a history to carry
    # move the particles a little so that the list changes, then rebuild both ways
    rng = np.random.default_rng(2)
    st.pdat[:, 0:sim.dim] += rng.normal(0, 0.02 * sim.skin, (sim.n, sim.dim))
    skin = sim.skin
    nt = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        par = _rebuild(pairs.build_pairs_parallel, pairs.build_adjacency, st, sim.dim, skin)
    finally:
        numba.set_num_threads(nt)
    ser = _rebuild(pairs.build_pairs, pairs.build_adjacency, st, sim.dim, skin)
    for a, b, what in zip(par, ser, ("pairs", "history", "offsets", "adj_off", "adj")):
        np.testing.assert_array_equal(a, b, err_msg=what)
    ij, hist = ser[0], ser[1]
    assert np.any(hist[0:3] != 0) and len(ij) > sim.n
    assert np.all(np.diff(ij[:, 0]) >= 0) and np.all(ij[:, 0] < ij[:, 1])
