"""One point runs on the serial twins of the batch kernels (``_kernels.serial_for``): the
same point gives the same bits whether it is updated alone (serial twin) or among others
(parallel batch), for every integrator; the rule refuses a count that is not one."""
import numpy as np
import pytest

from grainlaw.constitutive import _kernels as K
from grainlaw.constitutive import _sand_kernels as SK
from grainlaw.constitutive import model as M
from grainlaw.constitutive.sand import TOYOURA

from conftest import MODELS

CASES = [("MCC", "implicit"), ("MCC", "explicit"), ("DM", "explicit"),
         ("DM", "cutting_plane")]


@pytest.mark.parametrize("name,integ", CASES)
def test_one_point_alone_equals_the_same_point_in_a_batch(name, integ):
    m = TOYOURA if name == "DM" else MODELS[name]()
    if m is TOYOURA:
        sig, sv = m.initial_state(p0=100e3, e0=0.8)
        scale = 1e-4
    else:
        sig, sv = m.initial_state(p0=100e3, e0=0.8, q0=20e3)
        scale = 1e-3
    # four different plastic increments; the batch is run in parallel, each row alone serially
    de = scale * np.array([[-0.5, -0.5, 1.0, 0, 0, 0], [0.2, 0.2, 1.0, 0.1, 0, 0],
                           [-0.3, 0.1, 0.8, 0, 0.2, 0], [1.0, -0.5, -0.2, 0, 0, 0.3]])
    n = len(de)
    assert K.serial_for(1) and not K.serial_for(n)
    kern = M.batch_kernel_of(m, integ, n)[0]
    one = M.batch_kernel_of(m, integ, 1)[0]
    assert kern is not one
    r = M.update_batch(np.tile(sig, (n, 1)), np.tile(sv, (n, 1)), de, m, integrator=integ,
                       convention="soil")
    for i in range(n):
        a = M.update(sig, sv, de[i], m, integrator=integ, convention="soil")
        assert a.status == 0 and r.status[i] == 0
        np.testing.assert_array_equal(a.stress, r.stress[i])
        np.testing.assert_array_equal(a.statev, r.statev[i])
        np.testing.assert_array_equal(a.ddsdde, r.ddsdde[i])
    assert np.ptp(r.stress[:, 2]) > 0          # the rows differ: the test can tell them apart


def test_driver_runs_on_the_serial_twins():
    # DRIVES is keyed by the kernel batch_kernel_of names for many points; its wrappers
    # drive the twins (the driver runs one point)
    assert set(K.DRIVES) == {K.implicit_batch_frozen, K.implicit_batch_secant,
                             K.explicit_batch}
    assert set(SK.DRIVES) == {SK.sand_batch_explicit, SK.sand_batch_cutting_plane}


@pytest.mark.parametrize("n", [-1, 1.0, 2.5, True, float("nan"), "3"])
def test_serial_for_refuses_a_count_that_is_not_one(n):
    with pytest.raises(ValueError, match=r"n \(number of points\) must be None or an "
                                         r"integer >= 0"):
        K.serial_for(n)


def test_serial_for_rule():
    assert K.serial_for(0) and K.serial_for(1) and K.serial_for(np.int64(1))
    assert not K.serial_for(K.PARALLEL_MIN_POINTS) and not K.serial_for(None)
