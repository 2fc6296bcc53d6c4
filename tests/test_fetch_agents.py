"""algo=hac and algo=ddpg_her through vacerl-train: the run-dir contract, exact resume, causal
subgoals from the rounds, and the combinations refused with a message."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest
import torch
from hydra import compose, initialize_config_dir
from torchrl.envs.utils import step_mdp

from vacerl_rl.config import to_objects
from vacerl_rl.loop import TrainLoop
from vacerl_rl.train import CONF_DIR, run

TINY_CAUSAL = ["causal.T=1", "causal.F_s=20", "causal.Q_s=20", "causal.tf_epochs=2", "causal.H=4", "causal.M=6"]
HAC = ["task=FetchReach", "algo=hac", "algo.updates=2", "algo.batch_size=64", "frames=600", "eval.episodes=2",
       "eval.every=300", "logger.progress=false"]
DDPG = ["task=FetchReach", "algo=ddpg_her", "exploration=none", "algo.learning_starts=100", "algo.batch_size=32",
        "algo.updates_per_frame=0.2", "frames=500", "eval.episodes=2", "eval.every=300", "logger.progress=false"]
ROUNDS = ["exploration=vacerl", "schedule.unit=episodes", "schedule.head_frames=3", "schedule.rebuild_every=4",
          *TINY_CAUSAL]


def _cfg(overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


def _rows(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "fps"} for r in csv.DictReader(f)]


@pytest.mark.parametrize("overrides", [HAC + ["exploration=none"], HAC + ROUNDS, DDPG],
                         ids=["hac", "vacerl-hac", "ddpg_her"])
def test_interrupted_goal_run_resumes_to_the_same_numbers(tmp_path, overrides):
    full = TrainLoop(_cfg(overrides), tmp_path / "full")
    full_summary = full.train()
    part = run(_cfg(overrides + ["stop_after_frames=250"]), tmp_path / "part")
    assert part["interrupted"] and (tmp_path / "part" / "checkpoint.pt").exists()
    resumed = TrainLoop(_cfg(overrides + [f"resume={tmp_path / 'part'}"]), tmp_path / "part")
    summary = resumed.train(resume=True)
    for key in ("eval_return", "eval_success", "frames", "episodes", "rounds"):
        assert summary[key] == full_summary[key], key
    assert _rows(tmp_path / "part" / "metrics.csv") == _rows(tmp_path / "full" / "metrics.csv")
    losses = [(lv.loss for lv in r.agent.learner.levels) if hasattr(r.agent.learner, "levels") else [r.agent.learner.loss]
              for r in (full, resumed)]
    for la, lb in zip(*losses):
        for (name, x), (_, y) in zip(la.state_dict().items(), lb.state_dict().items()):
            assert torch.equal(x, y), name  # the same networks (and target networks), bit for bit


def _reach_episode(env, scripted: bool, steps: int = 100):
    """One FetchReach episode: scripted (the gripper moved straight to the goal) or random."""
    td, out = env.reset(), []
    for _ in range(steps):
        if scripted:
            move = ((td["desired_goal"] - td["achieved_goal"]) * 20).clamp(-1, 1)
            td["action"] = torch.cat([move, torch.zeros(1)])
        else:
            td["action"] = env.action_spec.rand()
        td = env.step(td)
        out.append(td.select("observation", "action", ("next", "observation"), ("next", "done"),
                             ("next", "success")).clone())
        if scripted and bool(td["next", "success"]):
            break
        td = step_mdp(td)
    ep = torch.stack(out)
    ep["next", "done"][-1] = True
    ep["collector", "traj_ids"] = torch.zeros(ep.shape[0], dtype=torch.long)
    return ep


@pytest.mark.parametrize("step_input", ["observation", "delta"])
def test_vacerl_hac_round_feeds_the_subgoal_sampler(tmp_path, step_input):
    runner = TrainLoop(_cfg(HAC + ROUNDS + [f"causal.step_input={step_input}"]), tmp_path)
    for k in range(6):
        runner.exploration.observe(_reach_episode(runner.agent.env, scripted=True))
        runner.exploration.observe(_reach_episode(runner.agent.env, scripted=False, steps=20))
    info = runner.run_round()
    graph = runner.exploration.graph
    assert info["episodes"] == 6 and info["failures"] == 6 and graph.num_nodes >= 2
    assert (tmp_path / "graphs" / "round_0.json").exists() and (tmp_path / "rounds.csv").exists()
    sampler = runner.exploration.subgoal_sampler
    assert sampler is runner.agent.learner.subgoal_sampler and sampler.graph is graph and sampler.fraction == 0.5
    assert graph.step_input == step_input
    # a node's subgoal is its observation's gripper position (FetchReach's achieved goal: observation[:3]);
    # a "delta" graph's obs is the observation its step started from, a real position too
    torch.testing.assert_close(sampler.subgoals(), graph.obs[:, :3].float())
    assert bool((graph.obs[:, :3].abs() > 0.3).all())  # the gripper works near (1.3, 0.75, 0.5) m
    probs = sampler.node_probs()
    depth = graph.depth
    assert float(probs[depth < 1].sum()) == 0.0  # the root and the nodes outside the tree are never drawn
    if bool((depth >= 1).any()):
        torch.testing.assert_close(probs.sum(), torch.tensor(1.0))


def test_runs_with_the_same_seed_give_the_same_numbers(tmp_path):
    a = TrainLoop(_cfg(HAC + ["exploration=none", "frames=300"]), tmp_path / "a").train()
    b = TrainLoop(_cfg(HAC + ["exploration=none", "frames=300"]), tmp_path / "b").train()
    assert {k: v for k, v in a.items() if k not in ("wall_s", "fps")} == \
        {k: v for k, v in b.items() if k not in ("wall_s", "fps")}


@pytest.mark.parametrize("overrides,match", [
    (["task=FetchReach", "algo=ppo"], "algo=ppo does not run task 'FetchReach'; its tasks: FL-4x4"),
    (["task=FL-4x4", "algo=hac"], "algo=hac does not run task 'FL-4x4'; its tasks: FetchReach"),
    (["task=FetchReach", "algo=ddpg_her", "exploration=vacerl"], "algo=ddpg_her takes exploration=none, not 'vacerl'"),
    (["task=FetchReach", "algo=hac", "exploration=rnd"], "algo=hac takes exploration=none | vacerl, not 'rnd'"),
    (["task=FL-4x4", "schedule.unit=episodes"], "schedule.unit='episodes' counts HAC episodes"),
    (["task=FetchReach", "algo=hac", "exploration=none", "schedule.random_head=true"],
     "schedule.random_head=True is for algo=ppo; algo=hac collects its head phase with its own agent"),
])
def test_wrong_combinations_are_refused_before_the_run_dir(tmp_path, overrides, match):
    with pytest.raises(ValueError, match=match.replace("|", r"\|")):
        run(_cfg(overrides), tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("overrides", [HAC + ["exploration=none", "frames=200"], DDPG + ["frames=200"]],
                         ids=["hac", "ddpg_her"])
def test_cli_goal_runs_write_the_run_dir(tmp_path, overrides):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "vacerl_rl.train", *overrides, f"hydra.run.dir={out}"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["algo"] == overrides[1].split("=")[1] and s["frames"] >= 200 and s["episodes"] >= 2
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert list(rows[0])[:4] == ["frames", "episodes", "eval_return", "eval_success"]
    assert int(rows[-1]["frames"]) == s["frames"] and int(rows[-1]["episodes"]) == s["episodes"]


@pytest.mark.parametrize("preset,algo,method,rebuild", [
    ("reach_ddpg_her", "ddpg_her", "none", None), ("reach_hac", "hac", "none", None),
    ("reach_vacerl_hac", "hac", "vacerl", 2000), ("pick_and_place_ddpg_her", "ddpg_her", "none", None),
    ("pick_and_place_hac", "hac", "none", None), ("pick_and_place_vacerl_hac", "hac", "vacerl", 10000)])
def test_fetch_presets_hold_the_paper_settings(preset, algo, method, rebuild):
    conf = to_objects(_cfg([f"experiment=fetch/{preset}"]))
    assert (conf.algo.name, conf.exploration.name, conf.eval.episodes) == (algo, method, 50)
    assert conf.task.id == ("FetchReach" if preset.startswith("reach") else "FetchPickAndPlace")
    if rebuild is not None:  # H_s = T_s in episodes, M 20, phi_sim 0.9, phi_causal 0.6
        assert (conf.schedule.unit, conf.schedule.head_frames, conf.schedule.rebuild_every) == ("episodes", rebuild, rebuild)
        assert (conf.causal.M, conf.causal.phi_sim, conf.causal.phi_causal) == (20, 0.9, 0.6)
        assert conf.exploration.subgoal_fraction == 0.5
    if preset.startswith("pick"):
        assert (conf.algo.hidden, conf.algo.layers, conf.algo.batch_size) == (512, 3, 2048)


@pytest.mark.slow
def test_ddpg_her_solves_fetch_reach(tmp_path):
    s = run(_cfg(["experiment=fetch/reach_ddpg_her", "frames=8000", "eval.every=0", "seed=0",
                  "logger.progress=false"]), tmp_path)
    assert s["eval_success"] >= 0.9, s


@pytest.mark.slow
def test_hac_solves_fetch_reach(tmp_path):
    s = run(_cfg(["experiment=fetch/reach_hac", "frames=15000", "eval.every=0", "seed=0",
                  "logger.progress=false"]), tmp_path)
    assert s["eval_success"] >= 0.9, s
