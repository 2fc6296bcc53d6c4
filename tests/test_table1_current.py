"""experiments/table1.py current: table1_current.md from run directories, nothing by hand."""

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
import pytest
from test_aggregate import VACERL, _evaluated, _run

from vacerl_rl.stats import iqm_interval

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "experiments"))
import table1  # noqa: E402


def test_current_writes_rliable_cells_the_papers_row_sb3_and_the_runs_commits(tmp_path):
    mr = tmp_path / "mr"
    greedy = {"none": [0.0, 1.0, 1.0, 0.0], "vacerl": [1.0, 1.0, 1.0, 0.0]}
    for m, vals in greedy.items():
        extra = VACERL if m == "vacerl" else None
        for s, v in enumerate(vals):
            _run(mr, f"{m}_s{s}", m, s, v, extra=extra, both=(v, v / 2))
    sb3 = tmp_path / "sb3.csv"
    sb3.write_text("row,library,seed,greedy_success,stochastic_success\n"
                   "fl4x4,sb3,0,1.0,0.5\nfl4x4,sb3,1,0.0,0.1\nfl4x4,ours,0,1.0,0.4\n")
    out = tmp_path / "t1.md"
    table1.current(argparse.Namespace(dirs=[mr], out=out, sb3=sb3, reps=200, commit_of=[f"{mr}=abc1234"],
                                      score="final"))
    text = out.read_text()
    assert "abc1234 (8 runs)" in text and "capability (docs/design.md, \"The outer loop\"): unrecorded (8 runs)" in text
    assert "| FL-4x4, the paper | 66 ± 47 |" in text  # the paper's PPO; its Eq. 5-6 VACERL has no column here
    rows = {(r["eval"], r["method"]): r for r in csv.DictReader(out.with_suffix(".csv").open())}
    expected = iqm_interval(np.array(greedy["none"])[:, None], reps=200)
    assert float(rows[("greedy", "none")]["iqm"]) == pytest.approx(expected.point)
    assert float(rows[("greedy", "none")]["iqm_low"]) == pytest.approx(expected.low)
    assert float(rows[("stochastic", "vacerl")]["mean"]) == pytest.approx(0.375)
    assert rows[("greedy", "none")]["verdict"] in ("better", "worse", "not separated")
    sb3_row = next(line for line in text.splitlines() if line.startswith("| FL-4x4, SB3's PPO"))
    assert "50 ± 71 (2)" in sb3_row  # SB3's seeds only, not this project's


def test_current_lists_the_unfinished_runs_with_the_frames_they_reached(tmp_path):
    mr = tmp_path / "mr"
    _run(mr, "none_s0", "none", 0, 1.0, both=(1.0, 0.5))
    _run(mr, "count_s1", "count", 1, 0.3, status="unfinished")  # evaluated 0.1 at 512 frames, 0.3 at 1,024
    out = tmp_path / "t1.md"
    table1.current(argparse.Namespace(dirs=[mr], out=out, sb3=tmp_path / "none.csv", reps=200, commit_of=[],
                                      score="final"))
    text = out.read_text()
    assert "## Runs not finished (in no cell above)" in text
    assert "| FL-4x4, n_steps 256 | Count | 1 | 1,024 / – | 30 · 30 (1,024) | 1 |" in text
    rows = list(csv.DictReader(out.with_suffix(".csv").open()))
    assert {r["method"] for r in rows} == {"none"}  # the unfinished run is in no cell


def test_current_with_a_score_over_the_evaluations(tmp_path):
    for s, greedy in enumerate([[1.0, 0.0, 0.6], [0.2, 1.0, 1.0]]):
        _evaluated(tmp_path / "mr", f"none_s{s}", "none", s, greedy, [1.0, 1.0, 1.0])
    out = tmp_path / "t1_last2.md"
    table1.current(argparse.Namespace(dirs=[tmp_path / "mr"], out=out, sb3=tmp_path / "none.csv", reps=200,
                                      commit_of=[], score="last2"))
    text = out.read_text()
    assert text.startswith("# Table 1 at the current defaults: mean evaluation return over each run's last 2 evaluations")
    assert f"--score last2 --out {out}" in text
    rows = {r["eval"]: r for r in csv.DictReader(out.with_suffix(".csv").open())}
    assert float(rows["greedy"]["mean"]) == pytest.approx((0.3 + 1.0) / 2)
    with pytest.raises(SystemExit, match="--score: score 'top': expected final, mean or lastN"):
        table1.current(argparse.Namespace(dirs=[tmp_path / "mr"], out=tmp_path / "x.md", sb3=tmp_path / "none.csv",
                                          reps=200, commit_of=[], score="top"))
    assert not (tmp_path / "x.md").exists()
