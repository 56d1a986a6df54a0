"""Issue 29 (items 2, 4, 5), the run store without the DEM: the one-step save and its
manifest, the sweep of an uncommitted save, damaged JSON named, the writer lock (held by
another process: refused with its pid; left by a dead one: taken over, said so), in the
store, a campaign and the command line."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from grainlaw.dem.lab import store
from grainlaw.dem.lab.store import (RunStore, RunFolderDamaged, FolderLocked, folder_lock,
                                    read_json)

ROOT = Path(__file__).resolve().parents[2]

HOLD = """
import sys, time
from grainlaw.dem.lab.store import folder_lock
with folder_lock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(120)
"""


def _env():
    """This process's environment with this tree first on the path (for a child)."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))


@pytest.fixture
def holder(tmp_path):
    """Start a process that holds the lock of a directory: ``holder(dir)`` -> Popen."""
    procs = []

    def start(d):
        p = subprocess.Popen([sys.executable, "-c", HOLD, str(d)], stdout=subprocess.PIPE,
                             text=True, env=_env())
        procs.append(p)
        assert p.stdout.readline().strip() == "held"
        return p
    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait()


class FakeSim:
    """What RunStore.save_state needs of a Simulation: save_checkpoint(path)."""

    def __init__(self):
        self.step = 0

    def save_checkpoint(self, path):
        # written the engine's way: its own temporary name, then renamed
        tmp = Path(path).with_name(Path(path).name + ".tmp.npz")
        np.savez(tmp, step=np.array(self.step))
        tmp.replace(path)
        return path


def _state():
    return dict(config_key="k", seg=0, segments=[], snapshot_files=[], finished=False)


def test_save_is_committed_by_the_state_and_old_saves_go(tmp_path):
    s, sim, state = RunStore(tmp_path), FakeSim(), _state()
    s.create()
    for i in range(3):
        sim.step = i
        s.save_state(sim, {"step": np.arange(i + 1)}, state)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["checkpoint.000003.npz", "progress.000003.npz", "state.json"]
    saved = s.load_state("k")
    assert saved["save"] == 3 and set(saved["files"]) == set(names) - {"state.json"}
    assert np.array_equal(s.load_progress(saved)["step"], np.arange(3))
    # an uncommitted newer save and a temporary file of a dead writer are swept away
    (tmp_path / "checkpoint.000004.npz").write_bytes(b"half")
    (tmp_path / ".progress.000004.tmp99999.npz").write_bytes(b"half")
    s.sweep(saved)
    assert sorted(p.name for p in tmp_path.iterdir()) == names
    s.clear()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("how", ["truncated", "flipped", "deleted"])
def test_verify_names_the_damaged_file(tmp_path, how):
    s, state = RunStore(tmp_path), _state()
    s.create()
    s.save_state(FakeSim(), {"step": np.arange(1000)}, state)
    f = tmp_path / state["progress"]
    data = f.read_bytes()
    if how == "truncated":
        f.write_bytes(data[:100])
    elif how == "flipped":
        f.write_bytes(data[:-10] + bytes([data[-10] ^ 1]) + data[-9:])
    else:
        f.unlink()
    with pytest.raises(RunFolderDamaged, match={"truncated": "truncated: 100 bytes",
                                                "flipped": "SHA-256", "deleted": "missing"}[how]
                       ) as exc:
        s.load_state("k")
    assert exc.value.file == f and "resume=False" in str(exc.value)


@pytest.mark.parametrize("text,match", [("[1, 2]", "holds a list, not a JSON object"),
                                        ('{"seg": 1 "x": 2}', "not JSON: Expecting ','"),
                                        (None, "is missing"), (b"\xff\xfe", "cannot be read")])
def test_read_json_names_the_file(tmp_path, text, match):
    f = tmp_path / "state.json"
    if isinstance(text, str):
        f.write_text(text)
    elif text is not None:
        f.write_bytes(text)
    with pytest.raises(RunFolderDamaged, match=match) as exc:
        read_json(f)
    assert str(exc.value).startswith(str(f))


def test_state_without_results_is_missing_only_with_results(tmp_path):
    s = RunStore(tmp_path)
    assert s.read_state() is None              # an empty folder: a fresh start
    (tmp_path / "result.npz").write_bytes(b"x")
    with pytest.raises(RunFolderDamaged, match="state.json is missing"):
        s.read_state()


def test_lock_held_by_another_process_names_it(tmp_path, holder):
    p = holder(tmp_path)
    with pytest.raises(FolderLocked, match=f"being written by process {p.pid}") as exc:
        with folder_lock(tmp_path):
            pass
    assert exc.value.pid == p.pid


# holds the lock with the dead pid 999999999 still in the file for 0.3 s, then writes its own
# (what a holder that took over a dead lock looks like to a reader that comes in between)
HOLD_LATE = """
import fcntl, json, os, sys, time
fh = open(sys.argv[1] + "/writer.lock", "a+")
fh.write(json.dumps(dict(pid=999999999))); fh.flush()
fcntl.flock(fh, fcntl.LOCK_EX)
print("held", flush=True)
time.sleep(0.3)
fh.seek(0); fh.truncate(); fh.write(json.dumps(dict(pid=os.getpid()))); fh.flush()
time.sleep(60)
"""


def test_lock_taken_but_pid_not_yet_written_still_names_the_holder(tmp_path):
    # seen in CI: a second command read the lock file in this window and said "another
    # process"; it must wait for the holder's pid rather than name a dead one or none
    p = subprocess.Popen([sys.executable, "-c", HOLD_LATE, str(tmp_path)],
                         stdout=subprocess.PIPE, text=True, env=_env())
    try:
        assert p.stdout.readline().strip() == "held"
        with pytest.raises(FolderLocked, match=f"being written by process {p.pid}") as exc:
            with folder_lock(tmp_path):
                pass
        assert exc.value.pid == p.pid
    finally:
        p.kill()
        p.wait()


def test_holder_pid_of_another_host_is_taken_as_written_and_a_dead_one_is_not(tmp_path):
    from grainlaw.dem.lab.store import _holder_pid
    f = tmp_path / "writer.lock"
    f.write_text(json.dumps(dict(pid=999999999, host="not-" + socket.gethostname())))
    assert _holder_pid(f, wait_s=0.05) == 999999999   # cannot be checked from here
    f.write_text(json.dumps(dict(pid=999999999, host=socket.gethostname())))
    assert _holder_pid(f, wait_s=0.05) is None        # no such process on this host
    f.write_text(json.dumps(dict(pid=os.getpid(), host=socket.gethostname())))
    assert _holder_pid(f, wait_s=0.05) == os.getpid()


def test_dead_writers_lock_is_taken_over_with_a_message(tmp_path, holder):
    p = holder(tmp_path)
    p.send_signal(signal.SIGKILL)
    p.wait()
    said = []
    with folder_lock(tmp_path, on_takeover=said.append):
        assert json.loads((tmp_path / "writer.lock").read_text())["pid"] == os.getpid()
        with folder_lock(tmp_path):   # re-entrant in one process
            pass
    assert len(said) == 1 and f"left by process {p.pid}, which is no longer running" in said[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # released cleanly: nothing to take over next time
        with folder_lock(tmp_path):
            pass


def test_campaign_folder_and_run_folders_are_locked(tmp_path, holder):
    from grainlaw.dem.lab.campaign import run_campaign, execute_run
    spec = {"name": "t", "task": "campaign_doubles:synthetic_task",
            "args": {"mu": 0.5, "mu_r": 0.1}}
    p = holder(tmp_path / "camp")
    with pytest.raises(FolderLocked, match=f"process {p.pid}"):
        run_campaign([spec], tmp_path / "camp", executor=None, workers=1, progress=False)
    q = holder(tmp_path / "other" / "runs" / "t")
    rec = execute_run(spec, tmp_path / "other")
    assert rec["status"] == "failed" and f"being written by process {q.pid}" in rec["reason"]
    assert not (tmp_path / "other" / "runs" / "t" / "spec.json").exists()  # nothing written


def test_cli_refuses_a_locked_out_and_takes_over_a_dead_lock(tmp_path, holder, capsys):
    from grainlaw.cli import main
    out = tmp_path / "run"
    p = holder(out)
    rc = main(["dem", "triaxial", "--n", "60", "--strain", "0.01", "--no-progress", "--out",
               str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    lines = [l for l in err.splitlines() if l.strip()]
    assert len(lines) == 1 and f"{out} is being written by process {p.pid}" in lines[0], err
    assert sorted(x.name for x in out.iterdir()) == ["writer.lock"]  # nothing prepared
    p.kill()
    p.wait()
    rc = main(["dem", "micro", str(out)])
    err = capsys.readouterr().err
    assert f"took over the lock {out / 'writer.lock'} left by process {p.pid}" in err
    assert rc == 2 and "no contact snapshots" in err and "Traceback" not in err


def test_damaged_campaign_files_are_one_line(tmp_path, capsys):
    from grainlaw.cli import main
    plan = tmp_path / "plan.json"
    plan.write_text('[{"name": "a", ')
    rc = main(["campaign", str(plan), "--out", str(tmp_path / "c"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and "plan.json is damaged (not JSON" in err and "Traceback" not in err
    (tmp_path / "c").mkdir(exist_ok=True)
    (tmp_path / "c" / "plan.json").write_text('{"runs": [1, 2]}')
    rc = main(["campaign", "status", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert rc == 2 and "plan.json is damaged" in err and "Traceback" not in err


def test_full_disk_names_the_file_and_keeps_the_old_one(tmp_path):
    """A write that fails for want of space (here a file-size limit: EFBIG, which Python
    gets instead of SIGXFSZ) names the file, says the saved files are whole, and leaves the
    old file and no temporary one."""
    import resource
    f = tmp_path / "progress.npz"
    store.write_npz(f, {"a": np.arange(3.0)})
    code = ("import sys, numpy as np\n"
            "from grainlaw.dem.lab.store import write_npz\n"
            "try:\n"
            "    write_npz(sys.argv[1], {'a': np.zeros(1_000_000)})\n"
            "except OSError as e:\n"
            "    print(e); sys.exit(1)\n")
    r = subprocess.run([sys.executable, "-c", code, str(f)], capture_output=True, text=True,
                       env=_env(), preexec_fn=lambda: resource.setrlimit(
                           resource.RLIMIT_FSIZE, (200_000, 200_000)))
    assert r.returncode == 1, r.stderr
    assert f"File too large while writing {f}; the files saved before are whole" in r.stdout
    assert [p.name for p in tmp_path.iterdir()] == ["progress.npz"]
    with np.load(f) as z:
        assert np.array_equal(z["a"], np.arange(3.0))


def test_an_edit_of_the_state_that_still_parses_is_found(tmp_path):
    s, state = RunStore(tmp_path), _state()
    s.create()
    s.save_state(FakeSim(), {"step": np.arange(3)}, state)
    text = s.state_file.read_text()
    assert '"seg": 0' in text
    s.state_file.write_text(text.replace('"seg": 0', '"seg": 1'))
    with pytest.raises(RunFolderDamaged, match="state.json is damaged .*SHA-256"):
        s.load_state("k")


@pytest.mark.parametrize("text", ["[1]", '{"key": ', "\x00\x01garbage"])
def test_damaged_metrics_json_runs_the_run_again(tmp_path, text):
    import concurrent.futures as cf
    from grainlaw.dem.lab.campaign import run_campaign, campaign_status
    spec = {"name": "t", "task": "campaign_doubles:synthetic_task",
            "args": {"mu": 0.5, "mu_r": 0.1}}
    with cf.ThreadPoolExecutor(1) as ex:
        first = run_campaign([spec], tmp_path, executor=ex, progress=False)
        f = tmp_path / "runs" / "t" / "metrics.json"
        f.write_text(text)
        assert campaign_status(tmp_path)["runs"][0]["status"] == "pending"
        again = run_campaign([spec], tmp_path, executor=ex, progress=False)
    assert again.done == 1 and again.skipped == 0 and again.ran == 1
    def same(m):
        return {k: v for k, v in m.items() if k != "run_wall_s"}
    assert same(again.metrics("t")) == same(first.metrics("t"))
    assert same(read_json(f)["metrics"]) == same(first.metrics("t"))  # rewritten whole


@pytest.mark.slow
def test_damaged_campaign_run_folder_fails_with_the_file_and_what_to_do(tmp_path):
    """A campaign whose finished run folder is damaged (metrics.json gone, the result
    truncated): the run fails with the file named and how to run it again, the campaign goes
    on; doing what it says gives the run back."""
    import concurrent.futures as cf
    import shutil
    from grainlaw.dem.lab.campaign import run_campaign
    spec = dict(name="d", sample=dict(n=60, p0=100e3, mu_prep=0.0, mu=0.5), seed=3,
                path=dict(name="AC", p0=100e3, strain=0.004), run=dict(record_every=0.002),
                measure=dict(cs_window=0.002))
    with cf.ThreadPoolExecutor(1) as ex:
        first = run_campaign([spec], tmp_path, executor=ex, progress=False, retries=0)
        assert first.done == 1
        rdir = tmp_path / "runs" / "d"
        (rdir / "metrics.json").unlink()
        f = rdir / "result.npz"
        f.write_bytes(f.read_bytes()[:1000])
        bad = run_campaign([spec], tmp_path, executor=ex, progress=False, retries=0)
        assert bad.failed == 1
        reason = bad.records["d"]["reason"]
        assert f"{f} is damaged (truncated: 1,000 bytes" in reason
        assert f"remove {rdir} and run the campaign again" in reason
        shutil.rmtree(rdir)
        again = run_campaign([spec], tmp_path, executor=ex, progress=False, retries=0)
    assert again.done == 1
    assert again.metrics("d")["eta_peak"] == first.metrics("d")["eta_peak"]
