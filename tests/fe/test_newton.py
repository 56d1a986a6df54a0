"""Newton as users need it: quadratic convergence with the implicit integrator's
consistent tangent, linear with the explicit integrator's continuum tangent; a failing
step (a Gauss point or Newton) is halved from the committed state, never accepted."""
import numpy as np
import pytest

from grainlaw.constitutive import CriticalStateModel, HypoElastic, MCC, SSurface, Hardening
from grainlaw.constitutive import _kernels as K
from grainlaw.constitutive.model import NSTATV
from grainlaw.constitutive.fe.block import block_problem, run_block
from grainlaw.constitutive.fe.footing import richardson, run_footing
from grainlaw.constitutive.fe.solver import solve

MCC_M = CriticalStateModel(HypoElastic(kappa=0.05, nu=0.25), MCC(1.2), Hardening(0.2))
S_M = CriticalStateModel(HypoElastic(kappa=0.05, nu=0.25), SSurface(k=1.31, n=0.7, M_c=1.2),
                         Hardening(0.2))


@pytest.fixture(scope="module")
def footings():
    kw = dict(p0=100e3, e0=0.8, OCR=1.5, h=1.0, s_over_B=0.05, n_steps=5, maxit=40)
    return {i: run_footing(MCC_M, integrator=i, **kw) for i in ("implicit", "explicit")}


def test_consistent_tangent_converges_quadratically(footings):
    r = footings["implicit"]
    assert r.solve.status == "ok" and not r.solve.rejected
    assert r.iterations.max() <= 6, r.iterations
    for s in r.solve.steps:
        res = np.array(s.residuals)
        assert res[-1] <= 1e-10
        # quadratic: once below 1e-3 the next residual is below C r^2 (C = 10), down to
        # the round-off floor of the residual (~1e-14 relative)
        k = np.flatnonzero((res[:-1] < 1e-3) & (res[1:] > 1e-14))
        assert np.all(res[k + 1] <= 10 * res[k] ** 2), res


def test_continuum_tangent_converges_linearly(footings):
    imp, exp = footings["implicit"], footings["explicit"]
    assert exp.solve.status == "ok"
    assert exp.iterations.mean() >= 2 * imp.iterations.mean()
    for s in exp.solve.steps:
        res = np.array(s.residuals)
        ratio = res[-4:] / res[-5:-1]           # the tail: a constant contraction factor
        assert np.all((ratio > 0.05) & (ratio < 0.9)), ratio
    # both integrate the same model: load-settlement within the implicit step error
    np.testing.assert_allclose(exp.q, imp.q, rtol=0.02)
    assert np.all(np.diff(imp.q) > 0)


class _FailsOnLargeIncrements:
    """MCC that reports NO_CONVERGENCE for every point whose strain increment exceeds
    ``limit`` (a forced failure, to exercise step cutting)."""
    nstatv = NSTATV

    def __init__(self, model, limit):
        self.model, self.limit = model, limit

    def batch_kernel(self, integrator=None, n=None):
        def kernel(sig, sv, de, props, so, svo, D, st):
            K.implicit_batch(sig, sv, de, props, so, svo, D, st)
            bad = np.abs(de).max(axis=1) > self.limit
            st[bad] = K.NO_CONVERGENCE
            so[bad] = sig[bad]
            svo[bad] = sv[bad]
        return kernel, self.model.props

    def check_statev(self, statev):
        pass

    def initial_state(self, **kw):
        return self.model.initial_state(**kw)


def test_failed_gauss_points_halve_the_step():
    sig, sv = MCC_M.initial_state(p0=100e3, e0=0.8, OCR=1.3)
    limit = 0.006
    fail = _FailsOnLargeIncrements(MCC_M, limit)
    prob = block_problem(fail, sig, sv, strain=0.04)
    strains = [prob.gauss.strain.copy()]
    res = solve(prob, [0.5, 1.0], on_step=lambda p, log: strains.append(p.gauss.strain.copy()))
    assert res.status == "ok" and prob.lam == 1.0
    assert res.rejected and all("no convergence" in why for _, _, why in res.rejected)
    assert max(s.cuts for s in res.steps) >= 2
    # no accepted step carries a failed point's increment
    assert np.abs(np.diff(np.array(strains), axis=0)).max() <= limit
    # the accepted state is exactly the run through the accepted load factors
    ref = block_problem(MCC_M, sig, sv, strain=0.04)
    solve(ref, [s.lam for s in res.steps])
    np.testing.assert_allclose(prob.gauss.stress, ref.gauss.stress, rtol=1e-12)
    np.testing.assert_allclose(prob.u, ref.u, rtol=1e-12)


def test_newton_failure_is_never_accepted():
    sig, sv = MCC_M.initial_state(p0=100e3, e0=0.8, OCR=1.0)
    prob = block_problem(MCC_M, sig, sv, strain=0.05)
    s0 = prob.gauss.stress.copy()
    res = solve(prob, [1.0], maxit=1, max_cuts=3)
    assert res.status == "failed" and "halvings" in res.message
    assert not res.steps and len(res.rejected) == 4
    assert prob.lam == 0.0 and np.all(prob.u == 0)
    np.testing.assert_array_equal(prob.gauss.stress, s0)
    assert prob.gauss.trial_state is None


def test_s_surface_footing_and_richardson():
    r = run_footing(S_M, 100e3, 0.8, OCR=1.5, h=1.0, s_over_B=0.05, n_steps=5)
    assert r.solve.status == "ok" and r.iterations.max() <= 6
    assert np.all(np.diff(r.q) > 0)
    # Richardson on an exact h^2 sequence
    f = lambda h: 3.0 + 0.7 * h ** 2
    lim, p = richardson([f(1.0), f(0.5), f(0.25)])
    assert lim == pytest.approx(3.0, rel=1e-12) and p == pytest.approx(2.0, rel=1e-12)
    assert np.isnan(richardson([1.0, 2.0, 1.5])[1])


def test_bad_solver_input():
    sig, sv = MCC_M.initial_state(p0=100e3, e0=0.8)
    prob = block_problem(MCC_M, sig, sv)
    with pytest.raises(ValueError, match="tol"):
        solve(prob, [1.0], tol=0.0)
    with pytest.raises(ValueError, match="h"):
        run_footing(MCC_M, 100e3, 0.8, h=0.7)
