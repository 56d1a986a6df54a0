"""benchmarks/relative_speed.py refuses what it cannot compare (the timing itself is run by hand)."""
import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "relative_speed.py"


def _module():
    spec = importlib.util.spec_from_file_location("relative_speed", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_unknown_base_names_the_option(tmp_path):
    mod = _module()
    with pytest.raises(ValueError, match="--base"):
        mod.worktree("no-such-revision-anywhere", tmp_path)


def test_rounds_must_be_positive():
    mod = _module()
    with pytest.raises(ValueError, match="--rounds"):
        mod.main(["--base", "HEAD", "--rounds", "0"])


def test_scene_size_must_be_sensible():
    mod = _module()
    with pytest.raises(ValueError, match="--n"):
        mod.main(["--base", "HEAD", "--n", "10"])
