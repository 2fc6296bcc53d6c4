"""experiments/queue_runs.py: runs in order, a run stopped midway continues from its checkpoint to the
numbers of an uninterrupted run, finished runs are kept and never started again, bad specs are refused."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "experiments"))
import queue_runs  # noqa: E402

TINY = "exploration=none frames=768 eval.episodes=2 checkpoint.every=256"


def test_a_stopped_run_resumes_to_the_uninterrupted_numbers_and_finished_runs_are_kept(tmp_path):
    spec = tmp_path / "runs.spec"
    spec.write_text(f"whole | {TINY} seed=3\nhalf | {TINY} seed=3 stop_after_frames=256  # stops at 256 frames\n")
    root, kept = tmp_path / "long", tmp_path / "kept"
    argv = [str(spec), "--root", str(root), "--jobs", "2", "--keep", str(kept), "--poll", "0.2"]
    assert queue_runs.main(argv) == 0
    assert queue_runs.state(root / "whole") == "finished" and queue_runs.state(root / "half") == "resumable"
    assert (kept / "whole" / "summary.json").exists() and not (kept / "half").exists()
    spec.write_text(f"whole | {TINY} seed=3\nhalf | {TINY} seed=3\n")  # the stop lifted: the queue resumes it
    assert queue_runs.main(argv) == 0
    whole, half = (json.loads((root / n / "summary.json").read_text()) for n in ("whole", "half"))
    assert half["frames"] == whole["frames"] == 768
    assert (half["episodes"], half["eval_return"]) == (whole["episodes"], whole["eval_return"])
    assert (root / "whole.log").read_text().count("run dir:") == 1  # finished: never started again
    assert (kept / "half" / "metrics.csv").read_text() == (root / "half" / "metrics.csv").read_text()


@pytest.mark.parametrize("text, message", [
    ("a | seed=0\na | seed=1\n", "name 'a' appears twice"),
    ("a |\n", "expected 'name | overrides [| checkout]'"),
    ("a/b | seed=0\n", "not a plain directory name"),
    ("a | seed=0 | /nonexistent\n", "holds no vacerl_rl/ package"),
])
def test_a_bad_spec_is_one_line_and_starts_nothing(tmp_path, capsys, text, message):
    spec = tmp_path / "runs.spec"
    spec.write_text(text)
    assert queue_runs.main([str(spec), "--root", str(tmp_path / "long")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "long").exists()


def test_a_run_another_process_trains_is_running_until_that_process_ends(tmp_path):
    import subprocess

    run = tmp_path / "r"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"")
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (run / "queue.pid").write_text(str(p.pid))
        assert queue_runs.state(run) == "running"
    finally:
        p.kill()
        p.wait()
    assert queue_runs.state(run) == "resumable"  # its process gone: the next queue resumes it
