"""experiments/keep_runs.py: a kept record aggregates to the run's own numbers, and nothing else is kept."""

import sys
from pathlib import Path

import pytest
from test_aggregate import _evaluated, _run

from vacerl_rl.aggregate import collect

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "experiments"))
import keep_runs  # noqa: E402


def test_a_kept_record_reads_as_its_run_without_checkpoints_or_logs(tmp_path):
    _evaluated(tmp_path / "runs", "mg1_none_s0", "none", 0, [1.0, 0.0, 0.5, 0.8], [1.0, 0.6, 1.0, 1.0])
    run = tmp_path / "runs" / "mg1_none_s0"
    (run / "checkpoint.pt").write_bytes(b"x" * 1000)
    (run / "logs").mkdir()
    assert keep_runs.main([str(run), "--to", str(tmp_path / "kept")]) == 0
    kept = tmp_path / "kept" / "mg1_none_s0"
    assert sorted(p.relative_to(kept).as_posix() for p in kept.rglob("*") if p.is_file()) == [
        ".hydra/config.yaml", "metrics.csv", "summary.json"]
    for score in ("final", "last3"):
        (a,), (b,) = collect([run], score=score), collect([kept], score=score)
        assert (b.row, b.method, b.seed, b.status, b.returns) == (a.row, a.method, a.seed, a.status, a.returns)
    assert keep_runs.main([str(run), "--to", str(tmp_path / "kept")]) == 0  # the same run again: replaced


def test_an_unfinished_run_is_refused_in_one_line_and_nothing_is_written(tmp_path, capsys):
    _run(tmp_path / "runs", "done", "none", 0, 1.0)
    _run(tmp_path / "runs", "in_flight", "count", 1, status="unfinished")
    argv = [str(tmp_path / "runs" / "done"), str(tmp_path / "runs" / "in_flight"), "--to", str(tmp_path / "kept")]
    assert keep_runs.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "in_flight: not finished" in err and "--unfinished" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "kept").exists()
    assert keep_runs.main([*argv, "--unfinished"]) == 0
    assert {r.status for r in collect([tmp_path / "kept"])} == {"finished", "unfinished"}


def test_a_name_kept_for_another_run_is_not_replaced_without_force(tmp_path):
    _run(tmp_path / "a", "r", "none", 0, 1.0)
    _run(tmp_path / "b", "r", "none", 1, 0.0)
    keep_runs.keep(tmp_path / "a" / "r", tmp_path / "kept")
    with pytest.raises(ValueError, match="kept for another run"):
        keep_runs.keep(tmp_path / "b" / "r", tmp_path / "kept")
    keep_runs.keep(tmp_path / "b" / "r", tmp_path / "kept", force=True)
    assert collect([tmp_path / "kept"])[0].seed == 1
