"""Issue 29, items 4 and 5: run folders that know whether they are whole, one writer per
folder. Every file of a finished ``grainlaw dem triaxial`` folder truncated, overwritten
with garbage and deleted (and its JSON files holding a list or broken JSON): the same
command, ``dem micro`` and ``dem rebuild`` say in one line which file and what to do,
exit 2, no traceback. Two commands on one folder: one runs, the other names the holder's
pid and exits 2; a dead writer's lock is taken over with a message."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from grainlaw.cli import main

ROOT = Path(__file__).resolve().parents[2]
CMD = ["dem", "triaxial", "--n", "60", "--path", "AE", "--strain", "0.005", "--no-progress",
       "--snapshots", "0,0.005"]


def grainlaw(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """One finished run folder (60 spheres, 0.5 % axial extension, two snapshots)."""
    out = tmp_path_factory.mktemp("folders") / "done"
    assert main(CMD + ["--out", str(out)]) == 0
    return out


def _file(d: Path, name: str) -> Path:
    if name in ("checkpoint", "progress"):
        (f,) = d.glob(f"{name}.*.npz")   # one save is kept: the last
        return f
    return d / name


FILES = ["result.npz", "result.csv", "result.json", "state.json", "command.json",
         "checkpoint", "progress", "snapshots/0000.npz", "snapshots/0001.npz", "sample.npz",
         "sample.json"]
JSON = ["result.json", "state.json", "command.json", "sample.json"]


def _damage(f: Path, how: str):
    data = f.read_bytes()
    if how == "truncated":
        f.write_bytes(data[: len(data) // 2])
    elif how == "garbage":  # same length, other bytes
        f.write_bytes(np.random.default_rng(1).integers(0, 256, len(data), np.uint8).tobytes())
    elif how == "flipped":  # one byte in the middle changed: same size, other content
        b = bytearray(data)
        b[len(b) // 2] ^= 0x01
        f.write_bytes(bytes(b))
    elif how == "deleted":
        f.unlink()
    elif how == "list":
        f.write_text("[1, 2, 3]")
    elif how == "broken-json":
        f.write_text(data.decode()[:-40] + ', "x": }')


def _one_line(err: str, name: str):
    lines = [l for l in err.splitlines() if l.strip()]
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    assert lines[0].startswith("grainlaw: error: "), err
    assert Path(name).name in lines[0], (name, err)
    return lines[0]


CASES = [(f, h) for f in FILES for h in ("truncated", "garbage", "flipped", "deleted")] + \
    [(f, h) for f in JSON for h in ("list", "broken-json")]


@pytest.mark.slow
@pytest.mark.parametrize("name,how", CASES, ids=[f"{f}-{h}" for f, h in CASES])
def test_damaged_file_is_named_with_what_to_do(done, tmp_path, capsys, name, how):
    d = tmp_path / "run"
    shutil.copytree(done, d)
    f = _file(d, name)
    _damage(f, how)
    rc, _, err = grainlaw(capsys, *CMD, "--out", d)
    if name == "sample.npz" and how == "deleted":
        # the sample is prepared again from the same options: the same sample (its key is
        # checked against the run's), so the run is found complete
        assert rc == 0 and "already complete" in err, err
        return
    assert rc == 2, err
    line = _one_line(err, "command.json" if (name, how) == ("command.json", "deleted")
                     else f.name)
    if name == "result.csv":
        assert f"grainlaw dem rebuild {d}" in line and "result.npz" in line
    else:
        assert "--overwrite" in line
    # micro reads the folder too: the same file named (the run's files, not the command's)
    if name not in ("command.json", "sample.npz", "sample.json"):
        rc, _, err = grainlaw(capsys, "dem", "micro", d)
        assert rc == 2, err
        _one_line(err, f.name)
    if name == "result.csv":  # what the message says to do, done: the same file back
        rc, _, err = grainlaw(capsys, "dem", "rebuild", d)
        assert rc == 0, err
        assert (d / "result.csv").read_bytes() == (done / "result.csv").read_bytes()
        rc, _, err = grainlaw(capsys, *CMD, "--out", d)
        assert rc == 0 and "already complete" in err, err


@pytest.mark.slow
def test_overwrite_runs_a_damaged_folder_again(done, tmp_path, capsys):
    d = tmp_path / "run"
    shutil.copytree(done, d)
    _damage(_file(d, "checkpoint"), "truncated")
    rc, _, err = grainlaw(capsys, *CMD, "--out", d, "--overwrite")
    assert rc == 0, err
    assert "--overwrite runs the test again" in err
    with np.load(d / "result.npz") as a, np.load(done / "result.npz") as b:
        for k in a.files:
            assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind in "fc"), k


def _env():
    """This process's environment with this tree first on the path (for a child)."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))


def _spawn(*argv):
    return subprocess.Popen([sys.executable, "-m", "grainlaw.cli", *map(str, argv)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env())


@pytest.mark.slow
@pytest.mark.parametrize("seeds", [(0, 0), (0, 1)], ids=["same-seed", "other-seed"])
def test_two_commands_on_one_folder_one_runs(tmp_path, seeds):
    """Started together: exactly one runs to the end, the other names the holder's pid and
    exits 2 before it writes anything; the folder is the winner's alone."""
    out = tmp_path / "shared"
    # 300 spheres: the winner holds the folder for ~3 s after its imports, so that the
    # other still finds it held when a busy machine starts it a second or two later (with
    # 60 spheres, ~1.5 s: seen once to let the second start after the first had finished)
    cmd = ["dem", "triaxial", "--n", "300", "--path", "AE", "--strain", "0.03",
           "--no-progress", "--snapshots", "0,0.01,0.03", "--out", out]
    a = _spawn(*cmd, "--seed", seeds[0])
    b = _spawn(*cmd, "--seed", seeds[1])
    (oa, ea), (ob, eb) = a.communicate(timeout=600), b.communicate(timeout=600)
    rcs = sorted([a.returncode, b.returncode])
    assert rcs == [0, 2], (ea, eb)
    win, lose = (a, b) if a.returncode == 0 else (b, a)
    err = eb if lose is b else ea
    assert "Traceback" not in err, err
    line = [l for l in err.splitlines() if l.strip()]
    assert len(line) == 1 and f"is being written by process {win.pid}" in line[0], err
    seed = seeds[0] if win is a else seeds[1]
    assert json.loads((out / "command.json").read_text())["seed"] == seed
    assert json.loads((out / "sample.json").read_text())["seed"] == seed
    assert json.loads((out / "result.json").read_text())["seed"] == seed
    from grainlaw.dem.lab.store import RunStore
    assert RunStore(out).verify()["finished"]   # every file is the winner's
    assert not [p.name for p in out.rglob(".*")]   # no temporary file left


@pytest.mark.slow
def test_running_command_holds_the_folder_for_micro_too(tmp_path):
    """While a test runs, `dem micro` on its folder is refused with the runner's pid."""
    out = tmp_path / "busy"
    # a run long enough to be caught running (it is killed once micro has been refused)
    a = _spawn("dem", "triaxial", "--n", "400", "--path", "AE", "--strain", "0.45",
               "--no-progress", "--snapshots", "0,0.005", "--out", out)
    t0 = time.monotonic()
    while not list(out.glob("progress.*.npz")) and time.monotonic() - t0 < 300:
        time.sleep(0.05)
    b = _spawn("dem", "micro", out)
    _, eb = b.communicate(timeout=300)
    running = a.poll() is None
    a.kill()
    a.communicate(timeout=60)
    assert running, "the test ended before micro was tried: give it a longer strain"
    assert b.returncode == 2 and f"being written by process {a.pid}" in eb, eb
    assert len([l for l in eb.splitlines() if l.strip()]) == 1, eb


@pytest.mark.slow
def test_full_disk_is_one_line_and_the_same_command_resumes(tmp_path):
    """The disk fills (a 200 kB file-size limit: result.csv does not fit) at the end of a
    run: one line naming the file, exit 1; the same command with room resumes from the
    last save to the result of a run that never met the limit."""
    import resource
    cmd = ["dem", "triaxial", "--n", "60", "--path", "AE", "--strain", "0.01",
           "--no-progress", "--snapshots", "0,0.01"]
    env = _env()
    full = tmp_path / "full"
    r = subprocess.run([sys.executable, "-m", "grainlaw.cli", *cmd, "--out", str(full)],
                       capture_output=True, text=True, env=env, preexec_fn=lambda:
                       resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000)))
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert r.returncode == 1 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"File too large while writing {full}/result.csv" in lines[0]
    assert "run the same command again (it resumes)" in lines[0]
    assert not list(full.glob(".*"))   # no temporary file left
    said = []
    for out in (full, tmp_path / "ref"):
        r = subprocess.run([sys.executable, "-m", "grainlaw.cli", *cmd, "--out", str(out)],
                           capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr
        said.append(r.stderr)
    assert said[0].startswith(f"resuming {full} from"), said[0]
    with np.load(full / "result.npz") as a, np.load(tmp_path / "ref" / "result.npz") as b:
        for k in a.files:
            assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind in "fc"), k
