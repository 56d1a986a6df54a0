"""Lazy compilation (issue 28 item 1): a model's first update in a fresh process with an
empty Numba cache compiles its own kernels only -- a Cam-clay update none of the sand
model's, an explicit sand update not the cutting-plane return and the reverse, a model
with G frozen not the secant-G return, and one point (``update``) none of the parallel
batch kernels (their serial twins run it). The child process is benchmarks/constitutive_cold_start.py's; it
lists the dispatchers of ``_kernels`` and ``_sand_kernels`` holding a compiled signature
(``nopython_signatures``). Cold compiles: slow."""
import importlib.util
import os

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
_spec = importlib.util.spec_from_file_location(
    "constitutive_cold_start", os.path.join(ROOT, "benchmarks", "constitutive_cold_start.py"))
cold = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cold)


def _compiled(which, integrator, tmp_path):
    r = cold.run_child(which, integrator, str(tmp_path), ROOT)
    assert r["status"] == 0, r
    return set(r["compiled"])


@pytest.mark.slow
@pytest.mark.heavy
def test_first_mcc_update_compiles_no_sand_kernel(tmp_path):
    c = _compiled("mcc", "implicit", tmp_path)
    assert "_kernels.implicit_serial_frozen" in c     # the test sees what was compiled
    assert not {k for k in c if k.startswith("_sand_kernels.")}, c
    assert not c & {"_kernels.implicit_batch_frozen", "_kernels.implicit_batch_secant",
                    "_kernels.implicit_serial_secant", "_kernels.explicit_batch",
                    "_kernels.explicit_serial"}, c


@pytest.mark.slow
@pytest.mark.heavy
def test_first_explicit_sand_update_compiles_neither_camclay_nor_cutting_plane(tmp_path):
    c = _compiled("dm", "explicit", tmp_path)
    assert "_sand_kernels.sand_serial_explicit" in c
    assert not c & {"_kernels.implicit_batch_frozen", "_kernels.implicit_batch_secant",
                    "_kernels.explicit_batch", "_sand_kernels.sand_batch_cutting_plane",
                    "_sand_kernels.sand_batch_explicit", "_sand_kernels._cp_integrate_call",
                    "_sand_kernels.sand_serial_cutting_plane"}, c


@pytest.mark.slow
@pytest.mark.heavy
def test_first_cutting_plane_update_compiles_neither_substepping_nor_the_batch(tmp_path):
    c = _compiled("dm", "cutting_plane", tmp_path)
    assert {"_sand_kernels.sand_serial_cutting_plane", "_sand_kernels._cp_return"} <= c
    assert not c & {"_sand_kernels.sand_batch_cutting_plane", "_sand_kernels._integrate",
                    "_sand_kernels.sand_batch_explicit",
                    "_sand_kernels.sand_serial_explicit"}, c
