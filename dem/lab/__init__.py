"""grainlaw.dem.lab — the virtual laboratory on the engine: sample generation and
preparation (``samples``, ``packing``; their parameters grouped in ``recipes``), element tests along ``constitutive.paths``
(``runner.run``, put together from ``control``: the path as engine control once per segment,
``record``: the recorder and the result, ``store``: atomic files, resume, provenance), plots
and the ``grainlaw dem`` commands."""
import importlib

_LAZY = {
    "prepare": "samples", "Sample": "samples", "generate": "samples", "compact": "samples",
    "search_mu_prep": "samples", "Result": "record", "Recorder": "record",
    "SnapshotTaker": "record", "run": "runner", "SegmentControl": "control",
    "inertia_number": "control", "strain_rate_for_inertia": "control",
    "RunStore": "store", "provenance": "store", "random_packing": "packing",
    "Material": "recipes", "Generation": "recipes", "Compaction": "recipes",
    "Stepping": "recipes", "Recording": "recipes", "Driving": "recipes",
}
__all__ = sorted(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'grainlaw.dem.lab' has no attribute {name!r}")
