"""The output store of an element test: atomic files, resume state and provenance.

Every file the virtual laboratory writes goes through :func:`atomic_path` (or its two
shorthands :func:`write_json` and :func:`write_npz`): the content is written to a temporary
file next to the target and moved over it with ``os.replace`` only once it is complete, so a
crash, a ``KeyboardInterrupt`` or a full disk leaves either the old file or the new one, never
a half-written one (and no temporary file either). The engine checkpoint
(``Simulation.save_checkpoint``) is atomic on its own.

A run directory (``run(..., out=DIR)``) holds

* ``state.json`` — where the run stands (segment, per-segment rates, integral bias, snapshot
  list, wall time so far), the ``config_key`` of the run's parameters, the provenance of
  the first start and the *manifest* ``files``: name, size and SHA-256 of every other file
  of the run;
* ``checkpoint.NNNNNN.npz`` (engine state) and ``progress.NNNNNN.npz`` (the series recorded
  so far) of save number NNNNNN;
* ``snapshots/NNNN.npz`` (contact networks);
* at the end ``result.npz``, ``result.json`` (meta), ``result.csv``;
* ``writer.lock`` — the lock of the one process that writes the directory
  (:func:`folder_lock`).

A save is one step: the checkpoint and the series are written under new names (the next
save number), then ``state.json``, which names them, replaces the old one with
``os.replace`` — that rename is the commit — and only then are the files of the previous
save removed. A kill at any instruction leaves a ``state.json`` whose files are all there
and belong to it, so a resume continues from one consistent save (files of an uncommitted
save are swept away on the next start). The manifest written last is what "complete" means:
:meth:`RunStore.verify` checks every file it names and raises :class:`RunFolderDamaged`
(one line: the file, what is wrong with it) for a missing, truncated or altered one.

Fault hook (for the tests of the above): with ``GRAINLAW_FAULT=POINT`` (or ``POINT@N``, the
N-th time) the process SIGKILLs itself when it reaches that point of a save; the points are
``NAME.tmp`` (the temporary file complete, not yet renamed) and ``NAME`` (renamed) for every
file written through :func:`atomic_path` (``NAME`` = the file name without its save number,
``snapshot`` for the contact snapshots), and ``cleanup`` (between removing the previous
save's checkpoint and its series). ``GRAINLAW_FAULT_LOG=FILE`` appends every point reached
to FILE, one per line.

:class:`RunStore` reads and writes them; ``run`` decides when.
"""
from __future__ import annotations

from contextlib import contextmanager
import datetime as _dt
import errno
import hashlib
import json
import os
import re
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np

__all__ = ["atomic_path", "write_json", "write_npz", "read_json", "json_default",
           "config_key", "config_differences", "provenance", "RunStore", "ConfigMismatch",
           "RunFolderError", "RunFolderDamaged", "FolderLocked", "folder_lock", "file_digest",
           "fault_point", "FAULT_ENV"]

#: environment variable naming the save point at which the process kills itself (tests)
FAULT_ENV = "GRAINLAW_FAULT"
_fault_hits: dict = {}


def fault_point(name: str):
    """The fault hook (see the module docstring): SIGKILL this process when ``name`` is the
    point named by ``$GRAINLAW_FAULT`` (at its N-th hit with ``POINT@N``); log the point to
    ``$GRAINLAW_FAULT_LOG`` if set. Costs one environment lookup per file written."""
    log = os.environ.get("GRAINLAW_FAULT_LOG")
    if log:
        with open(log, "a") as fh:
            fh.write(name + "\n")
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    point, _, nth = spec.partition("@")
    if point != name:
        return
    _fault_hits[name] = _fault_hits.get(name, 0) + 1
    if _fault_hits[name] >= int(nth or 1):
        os.kill(os.getpid(), signal.SIGKILL)


_SAVE_NO = re.compile(r"\.\d{6}(?=\.npz$)")


def _point_name(path: Path) -> str:
    if path.parent.name == "snapshots":
        return "snapshot"
    return _SAVE_NO.sub("", path.name)


@contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path`` (same suffix, so ``np.savez`` keeps it); on
    normal exit it replaces ``path``, on an exception it is removed and the exception goes on.

    The temporary file lies in the same directory because ``os.replace`` is atomic only
    within one file system."""
    path = Path(path)
    # the writer's pid in the name: two processes never share a temporary file
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    point = _point_name(path)
    try:
        yield tmp
        fault_point(point + ".tmp")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.errno in _FULL:  # say which file, and that nothing saved was lost
            raise OSError(exc.errno, f"{exc.strerror} while writing {path}; the files "
                          "saved before are whole: free some space and run the same "
                          "command again (it resumes)") from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fault_point(point)


#: the errors of a full disk or quota (and of a file size limit, ``ulimit -f``)
_FULL = {errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC)}


def json_default(o):
    """``json.dumps(default=...)`` for the numpy scalars and arrays, and paths, that meta
    dictionaries hold; anything else is written as its ``repr``."""
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return repr(o)


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically (numpy values allowed)."""
    text = json.dumps(obj, indent=1, default=json_default)  # fails before any file exists
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_npz(path, arrays: dict) -> Path:
    """Write the dict of arrays to ``path`` (.npz, uncompressed) atomically."""
    with atomic_path(path) as tmp:
        np.savez(tmp, **arrays)
    return Path(path)


class RunFolderError(ValueError):
    """A run directory that cannot be used as it is (damaged, or written by another process);
    the command line reports it as one line, exit status 2."""


class RunFolderDamaged(RunFolderError):
    """A file of a run directory is missing, truncated, altered or unreadable. ``file`` is
    its path, ``problem`` what is wrong (e.g. "is truncated (1,024 of 9,731 bytes)"),
    ``remedy`` what to do (the caller may give a better one: the command line names its
    option)."""

    def __init__(self, file, problem: str, remedy: str | None = None):
        self.file, self.problem = Path(file), problem
        self.remedy = remedy or ("run it again with resume=False (on the command line: "
                                 "the same command with --overwrite)")
        super().__init__(f"{self.file} {problem}; {self.remedy}")

    def with_remedy(self, remedy: str) -> "RunFolderDamaged":
        return RunFolderDamaged(self.file, self.problem, remedy)


class FolderLocked(RunFolderError):
    """Another live process holds the lock of the directory (``pid`` is that process, or
    None if its lock file does not say)."""

    def __init__(self, directory, pid, lock_file):
        self.directory, self.pid, self.lock_file = Path(directory), pid, Path(lock_file)
        who = f"process {pid}" if pid else "another process"
        super().__init__(f"{self.directory} is being written by {who} (lock {lock_file}); "
                         "wait for it to finish, or give another output directory")


def read_json(path, kind=dict, remedy: str | None = None):
    """The JSON value in ``path``, of type ``kind`` (dict, list or a tuple of them); a
    missing file, one that is not JSON or holds another type raises
    :class:`RunFolderDamaged` naming the file (and ``remedy``, what to do)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise RunFolderDamaged(path, "is missing", remedy) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RunFolderDamaged(path, f"cannot be read ({exc})", remedy) from None
    try:
        obj = json.loads(text)
    except ValueError as exc:
        raise RunFolderDamaged(path, f"is damaged (not JSON: {exc})", remedy) from None
    if not isinstance(obj, kind):
        names = {dict: "object", list: "list"}
        want = " or ".join(names.get(k, k.__name__) for k in
                           (kind if isinstance(kind, tuple) else (kind,)))
        raise RunFolderDamaged(path, f"is damaged (holds a {type(obj).__name__}, not a JSON "
                               f"{want})", remedy)
    return obj


def file_digest(path) -> dict:
    """``{"size": bytes, "sha256": hex}`` of a file (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    n = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            n += len(block)
    return dict(size=n, sha256=h.hexdigest())


def _check_file(path: Path, want: dict, remedy=None):
    """Raise RunFolderDamaged unless ``path`` has the size and digest ``want``."""
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise RunFolderDamaged(path, "is missing", remedy) from None
    if size != want["size"]:
        what = "truncated" if size < want["size"] else "longer than written"
        raise RunFolderDamaged(path, f"is damaged ({what}: {size:,} bytes, {want['size']:,} "
                               "written)", remedy)
    if file_digest(path)["sha256"] != want["sha256"]:
        raise RunFolderDamaged(path, "is damaged (its content differs from what was written: "
                               "SHA-256 mismatch)", remedy)


# ------------------------------------------------------------------------ one writer
_held_locks: dict = {}
_held_guard = threading.Lock()
LOCK_NAME = "writer.lock"


def _holder_pid(lock_file, wait_s: float = 2.0):
    """The pid written in a held lock file. The holder writes it just after it takes the
    lock, so a reader that comes in between finds the file empty or still naming the dead
    process it took over from: it looks again (every 20 ms, up to ``wait_s``) until the file
    names a live process, and gives None if it never does. A pid written on another host
    (a shared file system) cannot be checked here and is taken as it stands."""
    deadline = time.monotonic() + wait_s
    while True:
        pid = None
        try:
            info = json.loads(Path(lock_file).read_text() or "{}")
            pid = int(info.get("pid"))
        except (OSError, ValueError, TypeError, AttributeError):
            pass
        if pid is not None and pid > 0:
            if info.get("host", socket.gethostname()) != socket.gethostname():
                return pid
            try:
                os.kill(pid, 0)
                return pid
            except PermissionError:
                return pid
            except OSError:
                pass
        if time.monotonic() >= deadline:
            return None
        time.sleep(0.02)


@contextmanager
def folder_lock(directory, on_takeover=None):
    """Hold the writer lock of ``directory`` (created) while the block runs: an exclusive
    ``fcntl.flock`` on ``directory/writer.lock``, which the OS releases when the process
    dies, so a lock is never stuck. The file holds the holder's pid (and host, start time),
    for the message of :class:`FolderLocked`, raised at once (no waiting) when another
    process holds it. A lock file left by a process that died is taken over;
    ``on_takeover(message)`` is told (default: a RuntimeWarning). Re-entrant within one
    process (the command line locks ``--out``, then ``run`` locks it again). Without fcntl
    (Windows) there is no lock."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    f = d / LOCK_NAME
    key = str(d.resolve())
    with _held_guard:
        if key in _held_locks:
            _held_locks[key][1] += 1
            reentered = True
        else:
            reentered = False
    if reentered:
        try:
            yield f
        finally:
            with _held_guard:
                _held_locks[key][1] -= 1
        return
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield f
        return
    fh = open(f, "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise FolderLocked(d, _holder_pid(f), f) from None
        fh.seek(0)
        old = fh.read().strip()
        if old:
            try:
                opid = json.loads(old).get("pid")
            except (ValueError, AttributeError):
                opid = None
            msg = (f"took over the lock {f} left by process {opid}, which is no longer "
                   "running" if opid else f"took over the lock {f} (left by a process that "
                   "is no longer running)")
            if on_takeover is not None:
                on_takeover(msg)
            else:
                import warnings
                warnings.warn(msg, RuntimeWarning, stacklevel=3)
        fh.seek(0)
        fh.truncate()
        fh.write(json.dumps(dict(pid=os.getpid(), host=socket.gethostname(),
                                 since=_dt.datetime.now().isoformat(timespec="seconds"))))
        fh.flush()
        with _held_guard:
            _held_locks[key] = [fh, 1]
        try:
            yield f
        finally:
            with _held_guard:
                del _held_locks[key]
            fh.seek(0)
            fh.truncate()  # an empty lock file: released cleanly (nothing to take over)
            fh.flush()
            fcntl.flock(fh, fcntl.LOCK_UN)
    finally:
        fh.close()


def config_key(config: dict) -> str:
    """16 hex digits of the SHA-256 of ``config`` as sorted JSON: a resumed run must have the
    very parameters of the run it continues."""
    blob = json.dumps(config, sort_keys=True, default=json_default).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def config_differences(old: dict, new: dict, prefix: str = "") -> dict:
    """``{dotted key: (old value, new value)}`` for every entry in which two configurations
    differ (nested dictionaries are compared key by key, anything else as JSON)."""
    out = {}
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        name = f"{prefix}{k}"
        if isinstance(a, dict) and isinstance(b, dict):
            out.update(config_differences(a, b, name + "."))
        elif json.dumps(a, sort_keys=True, default=json_default) != \
                json.dumps(b, sort_keys=True, default=json_default):
            out[name] = (a, b)
    return out


class ConfigMismatch(ValueError):
    """A run directory holds a run with other parameters; ``differences`` is
    ``{parameter: (saved, requested)}`` (empty when the saved state predates the stored
    configuration and only its hash is known)."""

    def __init__(self, message: str, differences: dict):
        super().__init__(message)
        self.differences = differences


def _short(v, width: int = 60) -> str:
    t = json.dumps(v, default=json_default)
    return t if len(t) <= width else t[:width - 3] + "..."


def _package_version() -> str:
    try:
        from importlib.metadata import version
        return version("grainlaw")
    except Exception:  # pragma: no cover - not installed (source tree on sys.path)
        return "unknown"


def _git_revision():
    """(HEAD revision, whether tracked files differ from it) of the source tree, or
    (None, None) outside a git checkout or without git."""
    try:
        here = Path(__file__).resolve().parent
        r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                           text=True, timeout=5)
        rev = r.stdout.strip() or None
        d = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                           capture_output=True, text=True, timeout=5)
        return rev, bool(d.stdout.strip())
    except Exception:  # pragma: no cover
        return None, None


def provenance(sim=None, git: bool = True) -> dict:
    """What produced a result: ``package_version``, ``numba_version``, with ``git``
    ``git_revision`` and ``git_dirty`` (None outside a checkout) and, given the simulation,
    ``threading`` = ``sim.threading()`` (kernel, threads, Numba threading layer, launch
    cost in s, whether the layer is fast, Numba version) of its last ``run`` call. Numba's
    version is read from its metadata so that a call without ``sim`` does not import
    Numba."""
    try:
        from importlib.metadata import version
        nb = version("numba")
    except Exception:  # pragma: no cover
        nb = "unknown"
    out = dict(package_version=_package_version(), numba_version=nb)
    if git:
        out["git_revision"], out["git_dirty"] = _git_revision()
    if sim is not None:
        out["threading"] = sim.threading()
    return out


def _series_value(z, quantity: str):
    """Last recorded value of a strain quantity (e11..g23, ev, eq) from saved series."""
    if quantity in z.files:
        return float(z[quantity][-1])
    if quantity[0] in "eg" and quantity[1:].isdigit() and "strain" in z.files:
        a, b = int(quantity[1]) - 1, int(quantity[2]) - 1
        v = float(z["strain"][-1][a, b])
        return 2 * v if quantity[0] == "g" else v
    return None


def _state_digest(state: dict) -> str:
    """SHA-256 of ``state`` as sorted JSON: ``state.json`` carries it, so that a change
    that still parses (a digit of the segment, of a bias) is found as well."""
    text = json.dumps(state, sort_keys=True, default=json_default)
    return hashlib.sha256(text.encode()).hexdigest()


class RunStore:
    """The files of one run directory (see the module docstring)."""

    #: the files a run writes besides its saves (``clear`` removes these and the saves)
    RUN_FILES = ("state.json", "checkpoint.npz", "progress.npz", "result.npz", "result.json",
                 "result.csv")
    #: the files of save number N
    _SAVE = re.compile(r"^(checkpoint|progress)\.(\d{6})\.npz$")
    #: temporary files of an interrupted writer (``atomic_path``'s and the engine's)
    _TMP = re.compile(r"^\..*\.tmp\d+\..*$")

    def __init__(self, directory):
        self.dir = Path(directory)

    @property
    def state_file(self) -> Path:
        return self.dir / "state.json"

    def create(self):
        self.dir.mkdir(parents=True, exist_ok=True)

    def lock(self, on_takeover=None):
        """:func:`folder_lock` on this directory (a context manager)."""
        return folder_lock(self.dir, on_takeover)

    def read_state(self) -> dict | None:
        """``state.json`` as a dict, None if there is none; a damaged one raises
        :class:`RunFolderDamaged`. A directory with result files but no state (the record
        of what they are) is damaged too; without results it holds a start that never
        saved (None: it starts afresh)."""
        if not self.state_file.exists():
            if (self.dir / "result.npz").exists():
                raise RunFolderDamaged(self.state_file, "is missing (the result files next "
                                       "to it cannot be checked without it)")
            return None
        state = read_json(self.state_file)
        want = state.pop("state_sha256", None)
        if want is not None and want != _state_digest(state):  # an edit that parses
            raise RunFolderDamaged(self.state_file, "is damaged (its content differs from "
                                   "what was written: SHA-256 mismatch)")
        return state

    def load_state(self, key, config: dict | None = None) -> dict | None:
        """The saved state of a run with configuration ``key`` (a key, or a tuple of keys
        any of which is accepted), or None if there is none. Raises :class:`ConfigMismatch`
        (a ValueError) when the directory holds a run with other parameters; given the
        requested ``config``, its message lists the parameters that differ. Every file the
        state's manifest names is checked (:meth:`verify`)."""
        state = self.read_state()
        if state is None:
            return None
        keys = (key,) if isinstance(key, str) else tuple(key)
        if state.get("config_key") not in keys:
            saved = state.get("config")
            diff = config_differences(saved, config) if (isinstance(saved, dict) and config) \
                else {}
            if diff:
                what = "; ".join(f"{k}: {_short(a)} -> {_short(b)}" for k, a, b in
                                 ((k, *v) for k, v in diff.items()))
            else:
                what = f"config {state.get('config_key')} != {keys[0]}"
            raise ConfigMismatch(f"{self.dir} holds a run with other parameters ({what}); "
                                 "use another out directory or resume=False", diff)
        self.verify(state)
        return state

    def verify(self, state: dict | None = None, skip=()) -> dict | None:
        """Check every file the manifest of ``state`` (default: the saved one) names —
        present, same size, same SHA-256 — and that the state itself is whole; raise
        :class:`RunFolderDamaged` naming the first bad file. ``skip``: names not checked.
        A state of an older grainlaw (no manifest) is not checked (its files are refused
        when they cannot be read). Returns the state."""
        if state is None:
            state = self.read_state()
            if state is None:
                return None
        files = state.get("files")
        if files is None:  # an older layout (checkpoint.npz, progress.npz): read as it is
            return state
        if not isinstance(files, dict) or not all(
                isinstance(v, dict) and isinstance(v.get("size"), int)
                and isinstance(v.get("sha256"), str) for v in files.values()):
            raise RunFolderDamaged(self.state_file, "is damaged (its manifest \"files\" is "
                                   "not a table of sizes and checksums)")
        for name in ("save", "seg", "segments", "snapshot_files", "config_key"):
            if name not in state:
                raise RunFolderDamaged(self.state_file, f"is damaged (no {name!r} entry)")
        for name, want in files.items():
            if name not in skip:
                _check_file(self.dir / name, want)
        return state

    def clear(self):
        """Remove the files of a previous run (state first, then saves, series, result,
        snapshots, temporary files): a fresh start must not leave an older run's snapshots
        next to its own. Other files in the directory (and the lock) are left alone."""
        if not self.dir.is_dir():
            return
        for name in self.RUN_FILES:
            (self.dir / name).unlink(missing_ok=True)
        for f in self.dir.iterdir():
            if self._SAVE.match(f.name) or (self._TMP.match(f.name) and f.is_file()):
                f.unlink(missing_ok=True)
        snaps = self.dir / "snapshots"
        if snaps.is_dir():
            for f in snaps.iterdir():
                if f.suffix == ".npz" or self._TMP.match(f.name) or f.name == "S.json":
                    f.unlink(missing_ok=True)
            try:
                snaps.rmdir()
            except OSError:  # something else lives there: leave it
                pass

    def sweep(self, state: dict):
        """Remove what an interrupted writer left: saves that ``state`` does not name (an
        uncommitted newer one, or an older one whose removal was cut short) and temporary
        files. Call it holding the lock."""
        keep = set((state.get("files") or {}))
        for d in (self.dir, self.dir / "snapshots"):
            if not d.is_dir():
                continue
            for f in d.iterdir():
                if f.is_file() and ((d == self.dir and self._SAVE.match(f.name)
                                     and f.name not in keep) or self._TMP.match(f.name)):
                    f.unlink(missing_ok=True)

    def describe(self) -> dict | None:
        """Where the run in this directory stands, without loading the engine: None
        (no run), or ``dict(finished, quantity, value, records)`` with the test quantity
        (e.g. "e33") and its value at the last saved state."""
        try:
            state = self.read_state()
        except RunFolderDamaged:
            return None
        if state is None:
            return None
        config = state.get("config")
        quantity = config.get("snapshot_quantity") if isinstance(config, dict) else None
        value, records = None, 0
        src = self.dir / ("result.npz" if state.get("finished") else
                          state.get("progress", "progress.npz"))
        try:
            with np.load(src, allow_pickle=False) as z:
                records = len(z["step"]) if "step" in z.files else 0
                if quantity and records:
                    value = _series_value(z, quantity)
        except Exception:  # a damaged file: describe() only informs, verify() refuses
            pass
        return dict(finished=bool(state.get("finished")), quantity=quantity, value=value,
                    records=records)

    def _saved(self, state: dict, what: str) -> Path:
        return self.dir / state.get(what, f"{what}.npz")

    def load_progress(self, state: dict | None = None) -> dict:
        """The series recorded up to the saved ``state`` (column arrays)."""
        f = self._saved(state or {}, "progress")
        try:
            with np.load(f, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except Exception as exc:
            raise RunFolderDamaged(f, f"cannot be read ({type(exc).__name__}: {exc})") \
                from None

    def load_checkpoint(self, state: dict | None = None):
        """The ``Sample`` saved with ``state`` (its engine checkpoint)."""
        from .samples import Sample
        f = self._saved(state or {}, "checkpoint")
        try:
            return Sample.load(f)
        except Exception as exc:
            raise RunFolderDamaged(f, f"cannot be read ({type(exc).__name__}: {exc})") \
                from None

    @property
    def checkpoint_file(self) -> Path:
        """The engine checkpoint of the saved state (``checkpoint.NNNNNN.npz``)."""
        try:
            return self._saved(self.read_state() or {}, "checkpoint")
        except RunFolderDamaged:
            return self.dir / "checkpoint.npz"

    def _digests(self, names) -> dict:
        return {name: file_digest(self.dir / name) for name in names}

    @staticmethod
    def _new_snapshots(state: dict, listed) -> list:
        """The snapshots of ``state`` not yet in the manifest ``listed`` (a snapshot is
        written once, so one already listed is not read again)."""
        names = (f"snapshots/{Path(s).name}" for s in state.get("snapshot_files", ()))
        return [n for n in names if n not in listed]

    def save_state(self, sim, series: dict, state: dict):
        """One save, committed in one step: the checkpoint and the series under the next
        save number, then ``state.json`` naming them (with its manifest) replaces the old
        one — the commit — then the previous save's two files are removed. A kill anywhere
        leaves the previous save or this one, whole (see the module docstring)."""
        old = {k: state.get(k) for k in ("checkpoint", "progress")}
        n = int(state.get("save", 0)) + 1
        ck, pr = f"checkpoint.{n:06d}.npz", f"progress.{n:06d}.npz"
        with atomic_path(self.dir / ck) as tmp:
            try:
                sim.save_checkpoint(tmp)
            finally:  # the engine's own temporary file, if it was cut short
                tmp.with_name(tmp.name + ".tmp.npz").unlink(missing_ok=True)
        write_npz(self.dir / pr, series)
        listed = state.get("files") or {}
        files = {k: v for k, v in listed.items() if k.startswith("snapshots/")}
        files.update(self._digests([ck, pr] + self._new_snapshots(state, listed)))
        self.write_state(dict(state, save=n, checkpoint=ck, progress=pr, files=files))
        state.update(save=n, checkpoint=ck, progress=pr, files=files)
        for i, name in enumerate(v for v in old.values() if v and v not in (ck, pr)):
            if i:
                fault_point("cleanup")
            (self.dir / name).unlink(missing_ok=True)

    def write_state(self, state: dict):
        """``state.json`` (atomically), with its own digest."""
        state = {k: v for k, v in state.items() if k != "state_sha256"}
        write_json(self.state_file, dict(state, state_sha256=_state_digest(state)))

    def finish(self, state: dict, result_files=("result.npz", "result.json", "result.csv")):
        """The last commit of a run: ``state`` (finished) with the manifest of the result
        files, the snapshots and the last save, written last."""
        files = dict(state.get("files") or {})
        files.update(self._digests(list(result_files) + self._new_snapshots(state, files)))
        state["files"] = files
        self.write_state(state)

    def snapshot_file(self, index: int) -> Path:
        (self.dir / "snapshots").mkdir(exist_ok=True)
        return self.dir / "snapshots" / f"{index:04d}.npz"

    def save_snapshot(self, net, index: int) -> Path:
        """``net`` (a ContactNetwork) to ``snapshots/NNNN.npz``, atomically."""
        f = self.snapshot_file(index)
        with atomic_path(f) as tmp:
            net.save(tmp)
        return f
