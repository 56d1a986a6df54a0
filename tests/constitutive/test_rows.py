"""update_batch and GaussPoints refuse arrays whose row counts differ, for every model and
integrator, with a ValueError before any kernel runs (issue 29 item 2: the kernels index
every array by the stress rows, so a shorter statev or dstrain was read and written past
its end)."""
import numpy as np
import pytest

from grainlaw.constitutive import _kernels as K
from grainlaw.constitutive import _sand_kernels as SK
from grainlaw.constitutive import model as M
from grainlaw.constitutive.gauss import GaussPoints
from grainlaw.constitutive.sand import TOYOURA

from conftest import MODELS

CASES = [(name, integ) for name in MODELS for integ in ("implicit", "explicit")] + \
    [("DM", "explicit"), ("DM", "cutting_plane")]


def _model(name):
    return TOYOURA if name == "DM" else MODELS[name]()


def _state(m, n):
    if m is TOYOURA:
        sig, sv = m.initial_state(p0=100e3, e0=0.8)
    else:
        sig, sv = m.initial_state(p0=100e3, e0=0.8, q0=20e3)
    return np.tile(-sig, (n, 1)), np.tile(sv, (n, 1))


@pytest.fixture
def no_kernels(monkeypatch):
    """Every batch kernel replaced by one that fails the test if it is ever called."""
    def boom(*a):
        raise AssertionError("a kernel ran on mismatched arrays")
    for mod, names in ((K, ("implicit_batch_frozen", "implicit_batch_secant",
                            "explicit_batch", "implicit_serial_frozen",
                            "implicit_serial_secant", "explicit_serial")),
                       (SK, ("sand_batch_explicit", "sand_batch_cutting_plane",
                             "sand_serial_explicit", "sand_serial_cutting_plane"))):
        for nm in names:
            monkeypatch.setattr(mod, nm, boom)


@pytest.mark.parametrize("name,integ", CASES)
@pytest.mark.parametrize("rows", [(1000, 1, 1000), (1000, 1000, 1), (3, 2, 3), (1, 2, 2)])
def test_update_batch_refuses_mismatched_rows(no_kernels, name, integ, rows):
    m = _model(name)
    ns, nv, nd = rows
    sig, _ = _state(m, ns)
    _, sv = _state(m, nv)
    de = np.zeros((nd, 6))
    with pytest.raises(ValueError, match="same number of rows"):
        M.update_batch(sig, sv, de, m, integ)


@pytest.mark.parametrize("name,integ", CASES)
def test_update_batch_refuses_wrong_dimensions(no_kernels, name, integ):
    m = _model(name)
    sig, sv = _state(m, 4)
    with pytest.raises(ValueError, match="shapes"):
        M.update_batch(sig, sv, np.zeros((4, 6, 1)), m, integ)
    with pytest.raises(ValueError, match="shapes"):
        M.update_batch(sig, sv[:, :-1], np.zeros((4, 6)), m, integ)


@pytest.mark.parametrize("name", list(MODELS) + ["DM"])
def test_gauss_points_refuse_mismatched_rows(no_kernels, name):
    m = _model(name)
    sig, sv = _state(m, 5)
    with pytest.raises(ValueError, match="statev must have shape"):
        GaussPoints(m, sig, sv[:3], kinematics="3d")
    gp = GaussPoints(m, sig, sv, kinematics="plane_strain")
    for bad in (np.zeros((4, 3)), np.zeros((6, 3)), np.zeros((5, 6))):
        with pytest.raises(ValueError, match="dstrain must have shape"):
            gp.trial(bad)
