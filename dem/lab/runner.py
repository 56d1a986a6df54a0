"""Run a loading path (``constitutive.paths``) on a prepared DEM sample and record it.

``run(sample, path, until=..., record_every=...)`` is the element test; it is put together
from three parts:

* ``dem.lab.control`` turns each :class:`Segment` into engine control once, when the segment
  starts (rate scale from the target inertia number, servo settings, the kernel's stop
  condition, steps between records, the ``Simulation.control`` arguments); see there for how
  a segment maps onto ``Simulation.control`` and how the strain rate is chosen;
* ``dem.lab.record`` records a row every ``record_every`` steps and the contact snapshots;
* ``dem.lab.store`` writes the run directory atomically, resumes it and states the
  provenance.

Stops. Strain end conditions (e11, e22, e33, g12, g13, g23) are checked by the kernel at
every step (exact); the others (p, q, eta, s.., ev, eq, time) are checked in Python after
every recorded chunk, so they overshoot by at most ``record_every`` steps. A stress-driven
segment whose end is a stress quantity ends at equilibrium (stress within
``equilibrium_tol[0]`` · p* and unbalanced ratio below ``equilibrium_tol[1]``).

Servo. Shearing uses ``ServoSettings(gain=0.8, max_rate=10 × ε̇, smoothing=0.0)`` unless
``servo`` is given, plus an integral correction of the targets between records
(``integral=0.3``) (see docs/element_tests.md for the measured stress errors).

Output. With ``out`` the run writes, as it goes, a save every ``checkpoint_every`` records
and at every segment end — ``checkpoint.NNNNNN.npz`` (engine checkpoint) and
``progress.NNNNNN.npz`` (series so far), committed in one step by ``state.json`` (see
``dem.lab.store``) — and ``snapshots/NNNN.npz``; at the end ``result.npz``/``result.json``/
``result.csv`` and the final ``state.json`` with the manifest of them all. Calling ``run``
again with the same ``out`` (``resume=True``) continues a crashed run from its last save
bit-identically, or returns the finished result, after checking every file against the
manifest (``RunFolderDamaged`` names a bad one). The run holds ``out``'s writer lock
throughout: another process on the same ``out`` gets ``FolderLocked`` (with the holder's
pid).
"""
from __future__ import annotations

from dataclasses import asdict
import copy
import datetime as _dt
import hashlib
import signal
import threading
import time as _time
import warnings
from pathlib import Path as _P

import numpy as np

from grainlaw.constitutive.paths import Path, Segment, EndCondition
from ..engine import Simulation
from .samples import Sample, body_scale, compile_notice
from .control import (SegmentControl, segment_control, segment_rates, inertia_number,
                      strain_rate_for_inertia, DEFAULT_SERVO_GAIN, KERNEL_STRAINS)
from .recipes import Recording, Driving, RUN_RECIPES, merge
from .record import CONVENTIONS, Recorder, Result, SnapshotTaker, _value
from .store import RunStore, RunFolderDamaged, config_key, provenance

__all__ = ["run", "Recording", "Driving", "segment_control", "strain_rate_for_inertia", "inertia_number",
           "DEFAULT_SERVO_GAIN", "RunInterrupted", "sample_key"]

#: quantities whose values at a segment start are kept (relative end conditions, ``until``)
_START_QUANTITIES = ("e11", "e22", "e33", "g12", "g13", "g23", "p", "q", "eta",
                     "s11", "s22", "s33", "s12", "s13", "s23", "ev", "eq")


def _as_sample(sample):
    if isinstance(sample, Sample):
        return sample.copy()
    if isinstance(sample, Simulation):
        return Sample(copy.deepcopy(sample), {})
    if isinstance(sample, (str, _P)):
        return Sample.load(sample)
    raise ValueError("sample must be a dem.lab.Sample, a dem.Simulation or the path of a "
                     f"saved sample, got {type(sample).__name__}")


def sample_key(sample) -> str:
    """16 hex digits identifying a prepared sample: the SHA-256 of its particle radii and
    positions and of its preparation record (``meta``, less what measures this machine
    rather than the sample: ``threading`` and wall times, so that the same preparation
    re-run gives the same key). Part of a run's configuration key, so that a run
    directory is never resumed with another sample."""
    smp = sample if isinstance(sample, Sample) else _as_sample(sample)
    h = hashlib.sha256()
    for a in (smp.sim.radius, smp.sim.positions):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    meta = {k: v for k, v in (smp.meta or {}).items()
            if k != "threading" and "wall" not in k}
    h.update(config_key(meta).encode())
    return h.hexdigest()[:16]


def _as_path(path, dim=None):
    if isinstance(path, Segment):
        path = Path((path,))
    if not isinstance(path, Path):
        raise ValueError(f"path must be a constitutive.paths.Path or Segment, got "
                         f"{type(path).__name__}")
    if dim is not None and path.dim != dim:
        raise ValueError(f"path is {path.dim}D but the sample is {dim}D")
    return path


def _as_until(until):
    if until is None or isinstance(until, EndCondition):
        return until
    if isinstance(until, (tuple, list)) and len(until) == 2:
        return EndCondition(str(until[0]), float(until[1]))
    raise ValueError(f"until must be None, an EndCondition or (quantity, value), got {until!r}")


def _check_record_every(record_every):
    if isinstance(record_every, (int, np.integer)) and not isinstance(record_every, bool):
        if record_every < 1:
            raise ValueError(f"record_every must be >= 1 step, got {record_every!r}")
    elif record_every is not None and not (float(record_every) > 0):
        raise ValueError(f"record_every as a strain must be > 0, got {record_every!r}")


def _path_axis(path):
    """Axial axis (1-based) of the test: the normal component with the largest prescribed
    rate in the first straining segment; default 3 (3D) / 2 (2D)."""
    for seg in path:
        r = [(abs(v), c) for c, v in seg.strain_rate if c[0] == c[1] and v != 0]
        if r:
            return int(max(r)[1][0])
    return 3 if path.dim == 3 else 2


def _test_quantity(path):
    for seg in path:
        if seg.end.quantity in KERNEL_STRAINS or seg.end.quantity in ("ev", "eq"):
            return seg.end.quantity
    return "eq"


def _shown(quantity: str, value: float) -> str:
    """A strain in % (e33=2.45 %), anything else as it is (eta=0.91)."""
    if quantity in KERNEL_STRAINS or quantity in ("ev", "eq"):
        return f"{100 * value:.2f} %"
    return f"{value:.4g}"


class _Progress:
    """tqdm bar (if installed): fraction of the path done, steps/s and time left."""

    def __init__(self, enabled: bool, label: str = ""):
        self.bar = None
        self.last = 0.0
        if enabled:
            from tqdm.auto import tqdm
            self.bar = tqdm(total=100.0, unit="%", dynamic_ncols=True,
                            desc=f"shearing ({label})" if label else "running the path",
                            bar_format="{desc}: {n:.0f}%|{bar}| [{elapsed}{postfix}]")

    def update(self, sim, ctl, n_segments, quantity, value, wall_s, steps, end_value=None):
        """``value`` of the shown ``quantity``; ``end_value`` of the segment's end quantity
        (the fraction done is measured on it; default: ``value`` if they are the same)."""
        if self.bar is None or _time.perf_counter() - self.last <= 0.5:
            return
        self.last = _time.perf_counter()
        q, s0, goal = ctl.end_quantity, ctl.start_value, ctl.goal
        if end_value is None and q == quantity:
            end_value = value
        within = (min(1.0, abs(end_value - s0) / abs(goal - s0))
                  if end_value is not None and goal != s0 else 0.0)
        frac = min(1.0, (ctl.index + within) / n_segments)
        left = wall_s * (1 - frac) / frac if frac > 0 else float("nan")
        shown = _shown(quantity, value)
        self.bar.set_postfix_str(f"{quantity}={shown} {steps / max(wall_s, 1e-9):.0f} "
                                 f"steps/s left≈{left:.0f}s")
        self.bar.n = round(100.0 * frac, 2)
        self.bar.refresh()

    def finish(self, quantity, value, steps):
        """The path is done: the bar ends at 100 % with the final value (updates are
        throttled to 2 per s, so the last one seen is usually short of the end)."""
        if self.bar is not None:
            shown = _shown(quantity, value)
            self.bar.set_postfix_str(f"{quantity}={shown} {steps} steps", refresh=False)
            self.bar.n = 100.0
            self.bar.refresh()

    def close(self):
        if self.bar is not None:
            self.bar.close()


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during ``run(..., out=DIR)``: the state was saved at the record where the
    interrupt was seen, so calling ``run`` again continues from there bit-identically.
    ``quantity`` (e.g. "e33") and ``value`` say where; ``out`` is the run directory."""

    def __init__(self, quantity: str, value: float, out):
        super().__init__(f"interrupted at {quantity} = {value:.6g}; the state in {out} "
                         "resumes")
        self.quantity, self.value, self.out = quantity, float(value), out


class _DeferredInterrupt:
    """While a run with an output directory steps, the first SIGINT (Ctrl-C) only sets
    ``requested``: the run saves its state at the next record and then raises
    :class:`RunInterrupted`. A second Ctrl-C interrupts at once (the last periodic
    checkpoint then resumes). Only in the main thread, where Python delivers signals."""

    def __init__(self, enabled: bool):
        self.requested = False
        self._old = None
        if enabled and threading.current_thread() is threading.main_thread():
            try:
                self._old = signal.signal(signal.SIGINT, self._handler)
            except (ValueError, OSError):  # pragma: no cover - embedded interpreters
                self._old = None

    def _handler(self, signum, frame):
        if self.requested:
            self.restore()
            raise KeyboardInterrupt
        self.requested = True

    def restore(self):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None


def run(sample, path, *, until=None, recording: Recording | None = None,
        driving: Driving | None = None, out=None, checkpoint_every: int = 50,
        resume: bool = True, progress: bool = False, callback=None, label: str = "",
        on_resume=None, **flat) -> Result:
    """Run ``path`` on ``sample`` (not modified: a copy is sheared) and return a Result.

    sample : ``dem.lab.Sample``, ``dem.Simulation`` or the path of a saved Sample.
    path : ``constitutive.paths.Path`` (or one Segment), same dim as the sample.
    until : extra stop for the whole test, an EndCondition or (quantity, value) (absolute;
        strains from the start of the test), checked after every record.
    recording : ``dem.lab.recipes.Recording`` — record_every, snapshots, snapshot_quantity.
    driving : ``dem.lab.recipes.Driving`` — inertia, rate, max_rate, servo, integral,
        equilibrium_tol, max_steps.

    Each field of the two recipes is also a flat keyword (``run(s, path, inertia=2e-3)``),
    which overrides the field of a recipe given beside it; a keyword that names no field is
    a TypeError. The fields:

    record_every : steps between records (int ≥ 1), or a float > 0: strain of the test
        quantity between records (converted with each straining segment's rate). Default:
        400 records over each straining segment's end strain.
    snapshots : values of ``snapshot_quantity`` (default the path's first strain end
        quantity, e.g. "e33" or "g13") at which contact networks are saved (at the first
        record at or past each value; 0 = before shearing).
    inertia : target inertia number I (> 0) with ``rate="inertia"``; max_rate caps the rate
        (1/s, > 0). ``rate="path"`` takes the path's rates as given.
    servo : ServoSettings while a segment runs; default gain 0.8, max_rate 10·ε̇,
        smoothing 0.
    integral : integral action added in Python between records (0 switches it off): after
        every record the target handed to the kernel servo is lowered by ``integral`` × the
        measured stress error (mean stress with constant p), which removes the servo's
        steady lag r·K·dt/gain (the proportional kernel servo alone lags by ≈ 0.6 % in 2D at
        I = 1e-3). Only while a segment strains; stress-driven segments are left alone.
    equilibrium_tol : (stress error / p*, unbalanced-force ratio) that end a stress-driven
        segment.
    max_steps : steps per segment before it is abandoned with a RuntimeWarning.
    out : directory for results, checkpoints and snapshots (see module docstring); held
        with its writer lock (``dem.lab.store.folder_lock``) while the run writes it.
    checkpoint_every : records between saved states (int ≥ 1) with ``out``.
    resume : continue (or return) the run found in ``out`` if its parameters match.
    callback : called as callback(sim, result_so_far_rows) after every record (may raise to
        abort; the run then resumes from ``out``).
    on_resume : called once, before anything runs, when ``out`` holds this very run:
        ``on_resume(RunStore(out).describe())`` (``finished``, the test ``quantity`` and its
        ``value`` at the saved state, ``records``); the command line prints it.

    ``result.meta`` holds every parameter, the per-segment rates, the provenance
    (``package_version``, ``git_revision``, ``numba_version``) and ``threading`` =
    ``Simulation.threading()`` of the last stepping (kernel, threads, Numba layer).
    """
    r = merge("run", RUN_RECIPES, dict(recording=recording, driving=driving), flat)
    rec_, drv = r["recording"], r["driving"]
    record_every, snapshots = rec_.record_every, rec_.snapshots
    snapshot_quantity = rec_.snapshot_quantity
    inertia, rate, max_rate, servo = drv.inertia, drv.rate, drv.max_rate, drv.servo
    integral, equilibrium_tol, max_steps = drv.integral, drv.equilibrium_tol, drv.max_steps
    if int(checkpoint_every) != checkpoint_every or checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be an integer >= 1 (records), got {checkpoint_every!r}")
    _check_record_every(record_every)
    if inertia > 1e-2:
        warnings.warn(f"inertia number {inertia:g} > 1e-2: the test is not quasi-static",
                      RuntimeWarning, stacklevel=2)
    path = _as_path(path)
    for seg in path:  # refuse what the engine cannot run before doing anything
        segment_control(seg)
    until = _as_until(until)
    snapshots = sorted(float(s) for s in snapshots)
    squant = snapshot_quantity or _test_quantity(path)

    config = dict(path=[asdict(s) for s in path], until=None if until is None else asdict(until),
                  record_every=record_every, snapshots=snapshots, snapshot_quantity=squant,
                  inertia=inertia, rate=rate, max_rate=max_rate,
                  servo=None if servo is None else asdict(servo), integral=integral,
                  equilibrium_tol=list(equilibrium_tol),
                  max_steps=max_steps, label=label)
    smp = _as_sample(sample)
    config["sample"] = sample_key(smp)
    key = config_key(config)
    kw = dict(until=until, record_every=record_every, snapshots=snapshots, squant=squant,
              inertia=inertia, rate=rate, max_rate=max_rate, servo=servo, integral=integral,
              equilibrium_tol=equilibrium_tol, max_steps=max_steps,
              checkpoint_every=checkpoint_every, resume=resume, progress=progress,
              callback=callback, label=label, on_resume=on_resume)
    store = RunStore(out) if out is not None else None
    if store is None:
        return _run(store, smp, path, config, key, **kw)
    with store.lock():  # one writer per directory: a second process gets FolderLocked
        return _run(store, smp, path, config, key, **kw)


def _run(store, smp, path, config, key, *, until, record_every, snapshots,
         squant, inertia, rate, max_rate, servo, integral, equilibrium_tol, max_steps,
         checkpoint_every, resume, progress, callback, label, on_resume):
    """``run`` past its checks, holding the directory's lock."""
    state = store.load_state(key, config) if (store is not None and resume) else None
    if state is not None and on_resume is not None:
        on_resume(store.describe())
    if state is not None and state.get("finished"):
        try:
            return Result.load(store.dir)
        except Exception as exc:  # the manifest was checked: an older run's files
            raise RunFolderDamaged(store.dir / "result.npz",
                                   f"cannot be read ({type(exc).__name__}: {exc})") from None
    if state is not None:
        store.sweep(state)  # an interrupted writer's uncommitted save and temporary files
        smp = store.load_checkpoint(state)
        smp.meta = state["sample_meta"]
        sim = smp.sim
        rec = Recorder(store.load_progress(state))
    else:
        sim = smp.sim
        _as_path(path, sim.dim)
        sim.mark_reference()
        rec = Recorder()
        prov = provenance()
        state = dict(config_key=key, seg=0, seg_started=False, seg_start={}, seg_time0=0.0,
                     test_time0=sim.time, next_snap=0, snapshot_files=[], snapshot_meta=[],
                     segments=[], finished=False, wall_s=0.0, sample_meta=smp.meta,
                     started=_dt.datetime.now().isoformat(timespec="seconds"),
                     git_revision=prov["git_revision"], git_dirty=prov["git_dirty"],
                     config=config)
        if store is not None:
            store.create()
            store.clear()  # resume=False over an older run: none of its files survive
    path = _as_path(path, sim.dim)
    dim = sim.dim
    axis = _path_axis(path)
    dmean, density = body_scale(sim)
    snaps = SnapshotTaker(snapshots, squant, axis, store)
    t_wall = _time.perf_counter()
    wall0 = state["wall_s"]

    def wall():
        return wall0 + _time.perf_counter() - t_wall

    def save_state():
        if store is not None:
            state["wall_s"] = wall()
            store.save_state(sim, rec.arrays(), state)

    if progress:
        compile_notice(sim)
    bar = _Progress(progress, label)
    stopped_global = False
    sigint = _DeferredInterrupt(store is not None)

    def stop_if_interrupted():
        # called where the saved state is complete: the resume stays bit-identical
        if sigint.requested:
            raise RunInterrupted(squant, _value(squant, sim, state["test_time0"]), store.dir)

    try:
        while state["seg"] < len(path) and not stopped_global:
            k = state["seg"]
            seg = path[k]
            if not state["seg_started"]:  # on resume the saved start is used instead
                state["segments"].append(segment_rates(
                    seg, k, sim, rate=rate, inertia=inertia, max_rate=max_rate, servo=servo,
                    density=density, mean_diameter=dmean))
                state["seg_start"] = {q: _value(q, sim, state["test_time0"])
                                      for q in _START_QUANTITIES
                                      if not (dim == 2 and q[1:] in ("33", "13", "23"))}
                state["seg_time0"] = sim.time
                state["seg_started"] = True
                if k == 0:
                    state["test_start"] = dict(state["seg_start"])
                    snaps.take(sim, state)
                    rec.record(sim, time0=state["test_time0"], segment=k, axis=axis,
                               targets=seg.targets(sim.stress))
            info = state["segments"][-1]
            ctl = SegmentControl.plan(seg, info, state["seg_start"], dt=sim.dt,
                                      record_every=record_every, integral=integral,
                                      equilibrium_tol=equilibrium_tol)
            state["bias"] = state.get("bias", {})
            ctl.apply(sim, state["bias"])
            end = seg.end
            seg_done = False
            while not seg_done:
                if sim.step - ctl.start_step >= max_steps:
                    warnings.warn(f"segment {k} ({seg.name}) hit max_steps={max_steps} before "
                                  f"its end condition {end.quantity} = {ctl.goal:g}",
                                  RuntimeWarning, stacklevel=2)
                    info["max_steps_hit"] = True
                    break
                status = sim.run(ctl.steps_per_record, until=ctl.kernel_until)
                rec.record(sim, time0=state["test_time0"], segment=k, axis=axis,
                           targets=seg.targets(sim.stress))
                if ctl.integral > 0:
                    state["bias"] = ctl.corrected_bias(state["bias"], sim.stress)
                    ctl.apply(sim, state["bias"])
                if status == "stopped":
                    seg_done = True
                elif not ctl.kernel_stops:
                    if end.quantity == "time":
                        seg_done = end.reached(0.0, _value("time", sim, state["seg_time0"]))
                    else:
                        seg_done = end.reached(ctl.start_value,
                                               _value(end.quantity, sim, state["test_time0"]))
                snaps.take(sim, state)
                if until is not None:
                    v = _value(until.quantity, sim, state["test_time0"])
                    if until.reached(state["test_start"].get(until.quantity, 0.0), v):
                        stopped_global = True
                        seg_done = True
                if callback is not None:
                    callback(sim, rec.rows)
                if bar.bar is not None:
                    bar.update(sim, ctl, len(path), squant,
                               _value(squant, sim, state["test_time0"]), wall(),
                               sim.step - state["segments"][0]["start_step"],
                               None if end.quantity == "time" else
                               _value(end.quantity, sim, state["test_time0"]))
                if (len(rec) % checkpoint_every == 0 or sigint.requested) and not seg_done:
                    save_state()
                    stop_if_interrupted()
            info["end_step"] = sim.step
            info["final_bias"] = dict(state["bias"])
            state["bias"] = {}
            state["seg"] = k + 1
            state["seg_started"] = False
            save_state()
            stop_if_interrupted()
        bar.finish(squant, _value(squant, sim, state["test_time0"]),
                   sim.step - state["segments"][0]["start_step"] if state["segments"] else 0)
    finally:
        sigint.restore()
        bar.close()
    state["finished"] = True
    state["wall_s"] = wall()
    result = Result(rec.arrays(), _meta(sim, smp, state, config, label=label, axis=axis,
                                        squant=squant, dmean=dmean, density=density),
                    snaps.snapshots(state))
    if store is not None:
        result.save(store.dir)
        result.to_csv(store.dir / "result.csv")
        store.finish(state)  # the manifest, written last: the run is complete
    return result


def _meta(sim, smp, state, config, *, label, axis, squant, dmean, density) -> dict:
    """The result's meta: parameters, per-segment record, provenance (git revision of the
    first start, versions and threading of this process) and conventions."""
    smeta = state["sample_meta"] or {}
    prov = provenance(sim, git=False)  # the revision is the first start's, kept in the state
    return dict(label=label, dim=sim.dim, axis=axis, n=sim.n, seed=smeta.get("seed"),
                sample=smeta, run=config, segments=state["segments"],
                snapshots=state["snapshot_meta"], test_quantity=squant,
                dt=sim.dt, steps=sim.step - state["segments"][0]["start_step"],
                final_step=sim.step, wall_s=state["wall_s"], mean_diameter=dmean,
                density=density, contact_law=sim.law.to_dict(),
                local_damping=sim.local_damping, package_version=prov["package_version"],
                git_revision=state["git_revision"], git_dirty=state["git_dirty"],
                numba_version=prov["numba_version"], threading=prov["threading"],
                started=state["started"],
                finished=_dt.datetime.now().isoformat(timespec="seconds"),
                conventions=dict(CONVENTIONS))
