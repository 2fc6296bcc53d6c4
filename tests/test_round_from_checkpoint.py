"""experiments/round_from_checkpoint.py: a round on a run's checkpointed buffer, the run untouched."""

import hashlib
import sys
from pathlib import Path

import pytest
from test_outer_loop import _base, _cfg

from vacerl_rl.train import run

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "experiments"))
import round_from_checkpoint  # noqa: E402


def _digest(d: Path) -> dict:
    return {p.relative_to(d): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.rglob("*")) if p.is_file()}


def test_a_round_on_the_checkpoint_takes_the_changed_settings_and_leaves_the_run_as_it_was(tmp_path):
    part = run(_cfg(_base("vacerl") + ["stop_after_frames=1024"]), tmp_path / "run")
    assert part["interrupted"]
    ckpt = tmp_path / "run" / "checkpoint.pt"
    before = _digest(tmp_path / "run")
    graph, info, frames, index, successes, _, cfg = round_from_checkpoint.rerun_round(ckpt, {"M": 3})
    assert frames == 1024 and index >= 1 and successes >= 1  # the run's own buffer and its next round
    assert cfg.M == 3 and graph.num_nodes <= 4 and info["nodes"] == graph.num_nodes  # the root and M nodes at most
    assert _digest(tmp_path / "run") == before  # no file of the run changed, none was added
    with pytest.raises(SystemExit, match="no such checkpoint file"):
        round_from_checkpoint.rerun_round(tmp_path / "nowhere.pt", {})
    with pytest.raises(SystemExit, match="expected FIELD=VALUE with FIELD a causal setting"):
        round_from_checkpoint.main([str(ckpt), "--set", "frames=3"])
    base = run(_cfg(["exploration=none", *_base("vacerl")[1:], "stop_after_frames=512"]), tmp_path / "ppo")
    assert base["interrupted"]
    with pytest.raises(SystemExit, match="exploration=none, which runs no discovery rounds"):
        round_from_checkpoint.rerun_round(tmp_path / "ppo" / "checkpoint.pt", {})
