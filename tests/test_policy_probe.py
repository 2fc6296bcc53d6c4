"""experiments/policy_probe.py: a checkpoint's policy played greedy and sampled, its loops found."""

import sys
from pathlib import Path

import pytest
from test_outer_loop import _base, _cfg
from test_round_from_checkpoint import _digest

from vacerl_rl.agents import EVAL_SEED_OFFSET
from vacerl_rl.evaluation import evaluate_policy
from vacerl_rl.train import run

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "experiments"))
import policy_probe  # noqa: E402
from update_probe import _restored  # noqa: E402


def test_the_probe_plays_the_evaluation_episodes_and_finds_the_greedy_loops(tmp_path):
    part = run(_cfg(_base("count") + ["stop_after_frames=1024", "eval.num_envs=4"]), tmp_path / "run")
    assert part["interrupted"]
    ckpt = tmp_path / "run" / "checkpoint.pt"
    before = _digest(tmp_path / "run")
    result = policy_probe.probe(ckpt, episodes=6, num_envs=4, window=20)
    assert result["task"] == "FL-4x4" and result["frames"] == 1024 and result["actions"] == ["left", "down", "right", "up"]
    with _restored(ckpt, None) as (_, agent):  # the same episodes as the evaluation of the run's policy
        for mode, det in (("greedy", True), ("sampled", False)):
            env = agent._make_env(agent.conf.seed + EVAL_SEED_OFFSET, 4)
            expected = evaluate_policy(env, agent.actor, 6, agent.max_steps, deterministic=det)["eval_success"]
            traces = result[mode]
            assert len(traces) == 6 and [t.env for t in traces].count(0) == 2  # quotas 2, 2, 1, 1
            assert sum(t.success for t in traces) / 6 == pytest.approx(expected)
    greedy = result["greedy"]
    assert all(t.cut == (not t.success and t.length == 100) for t in greedy)
    # the greedy policy's mode is one fixed action per cell: an episode it does not end loops with a short period
    for t in greedy:
        if t.cut:
            assert t.period is not None and len(t.cycle) == t.period <= policy_probe.MAX_PERIOD
    assert any(t.cut for t in greedy)
    assert all(0 < t.chosen_prob <= 1 for t in greedy + result["sampled"])
    policy_probe.write([result], tmp_path / "probe", [str(ckpt)], 6, 20)
    md = (tmp_path / "probe.md").read_text()
    assert "Command: `python experiments/policy_probe.py" in md and "| `run` | FL-4x4 | count | 0 | 1,024 | greedy |" in md
    assert "- greedy: " in md and " of 6 episodes fail, " in md
    assert len((tmp_path / "probe.csv").read_text().splitlines()) == 1 + 12
    assert _digest(tmp_path / "run") == before  # no file of the run changed, none was added
    with pytest.raises(SystemExit):
        policy_probe.main([str(tmp_path / "nowhere.pt")])
