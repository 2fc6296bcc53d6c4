"""The outer loop of train.py: discovery rounds, graphs on disk, no-success runs, interrupt and resume."""

from __future__ import annotations

import csv
import json
import signal
import threading

import pytest
import torch
from hydra import compose, initialize_config_dir

from vacerl_rl.loop import TrainLoop
from vacerl_rl.train import CONF_DIR, run

TINY_CAUSAL = ["causal.T=1", "causal.F_s=20", "causal.Q_s=20", "causal.tf_epochs=2", "causal.H=4"]


def _cfg(overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def _base(method):
    return [f"exploration={method}", "algo=ppo_small", "algo.n_epochs=2", "frames=2048", "schedule.head_frames=512",
            "schedule.rebuild_every=512", "eval.episodes=5", "eval.every=768", "logger.progress=false", *TINY_CAUSAL]


VEC = ["algo.num_envs=4", "algo.n_steps=64"]  # 4 envs in one vectorised env, 256 frames a batch


@pytest.mark.parametrize("method,extra", [("vacerl", []), ("attention", []), ("rnd", []), ("count", []),
                                          ("cai", []), ("vacerl", [*VEC, "exploration.once_per_episode=true"]),
                                          ("vacerl", ["causal=delta"])],
                         ids=["vacerl", "attention", "rnd", "count", "cai", "vacerl-1/ep-4envs", "vacerl-delta"])
def test_interrupted_run_resumes_to_the_same_numbers(tmp_path, method, extra):
    full = TrainLoop(_cfg(_base(method) + extra), tmp_path / "full")
    full_summary = full.train()
    part = run(_cfg(_base(method) + extra + ["stop_after_frames=1024"]), tmp_path / "part")
    assert part["interrupted"] and part["frames"] == 1024
    assert (tmp_path / "part" / "checkpoint.pt").exists()
    resumed = TrainLoop(_cfg(_base(method) + extra + [f"resume={tmp_path / 'part'}"]), tmp_path / "part")
    summary = resumed.train(resume=True)
    for key in ("eval_return", "eval_success", "frames", "rounds", "cpu_capability"):
        assert summary[key] == full_summary[key], key  # one capability: both stretches ran here
    strip = [{k: v for k, v in r.items() if k != "fps"} for r in _rows(tmp_path / "full" / "metrics.csv")]
    again = [{k: v for k, v in r.items() if k != "fps"} for r in _rows(tmp_path / "part" / "metrics.csv")]
    assert again == strip and len(strip) == 3  # evaluations at 768, 1536 and the end
    for (name, a), (_, b) in zip(full.agent.actor.state_dict().items(), resumed.agent.actor.state_dict().items()):
        assert torch.equal(a, b), name  # the same policy, bit for bit
    if method != "rnd":
        assert str(full.exploration.transform.state_dict()) == str(resumed.exploration.transform.state_dict())
    if VEC[0] in extra:  # the once-per-episode flags of the 4 envs went through the checkpoint
        assert full.exploration.bonus.paid.shape == (4, full.exploration.bonus.graph.num_nodes)
    if "causal=delta" in extra:  # the buffer's next observations went through it too
        a, b = full.exploration.rounds.buffer.episodes(), resumed.exploration.rounds.buffer.episodes()
        assert torch.equal(a["next", "observation"], b["next", "observation"])
        assert full.exploration.graph.step_input == "delta"


def test_resume_through_the_cli_entry_point(tmp_path):
    part = run(_cfg(_base("vacerl") + ["stop_after_frames=1024"]), tmp_path / "part")
    assert part["interrupted"]
    summary = run(_cfg([f"resume={tmp_path / 'part'}"]), "ignored")  # the saved config is used
    assert summary["frames"] == 2048 and summary["exploration"] == "vacerl"
    with pytest.raises(FileNotFoundError, match="no checkpoint.pt"):
        run(_cfg([f"resume={tmp_path / 'nowhere'}"]), "ignored")


def test_vacerl_rounds_write_graphs_and_rewards(tmp_path):
    out = tmp_path / "run"
    s = run(_cfg(_base("vacerl")), out)
    assert s["rounds"] == 3  # at 512 (head), 1024, 1536 frames
    rounds = _rows(out / "rounds.csv")
    assert [int(r["frames"]) for r in rounds] == [512, 1024, 1536]
    assert all(int(r["nodes"]) >= 2 for r in rounds)
    for r in range(3):
        for ext in ("json", "dot", "png"):
            assert (out / "graphs" / f"round_{r}.{ext}").exists()
    g = json.loads((out / "graphs" / "round_2.json").read_text())
    assert g["depth"][0] == 0 and g["mode"] == "exact"


@pytest.mark.parametrize("method,random_head,first_update,round_frames", [
    ("none", None, 256, []), ("none", "true", 768, []),
    ("vacerl", None, 768, [512, 1024, 1536]), ("vacerl", "false", 256, [512, 1024, 1536])])
def test_random_head_sets_the_frames_before_the_first_update(tmp_path, method, random_head, first_update, round_frames):
    # ppo_small collects 256 frames a batch; the head phase is schedule.head_frames = 512
    out = tmp_path / "run"
    extra = [] if random_head is None else [f"schedule.random_head={random_head}"]
    run(_cfg(_base(method) + extra), out)
    updates = (out / "logs" / "scalars" / "loss_objective.csv").read_text().split()
    assert int(float(updates[0].split(",")[0])) == first_update
    assert len(updates) == (2048 - first_update) // 256 + 1
    rounds = _rows(out / "rounds.csv") if round_frames else []
    assert [int(r["frames"]) for r in rounds] == round_frames


def test_an_empty_tree_is_reported_and_pays_nothing(tmp_path, caplog):
    # phi_causal 1: no sigma(eta) can pass it, so no node becomes a parent of the goal step
    out = tmp_path / "run"
    with caplog.at_level("WARNING", logger="vacerl_rl"):
        run(_cfg(_base("vacerl") + ["causal.phi_causal=1.0"]), out)
    rounds = _rows(out / "rounds.csv")
    assert len(rounds) == 3 and all(int(r["nodes"]) >= 2 and int(r["height"]) == 0 for r in rounds)
    warned = [m for m in caplog.messages if "no node is a parent of the goal step" in m]
    assert len(warned) == 3 and "causal.phi_causal = 1" in warned[0]
    lines = (out / "logs" / "scalars" / "intrinsic_reward.csv").read_text().split()  # "frames,value" rows
    assert lines and all(float(line.split(",")[1]) == 0.0 for line in lines)


def test_no_success_yet_keeps_collecting(tmp_path):
    # MG-2 is never solved by 768 random frames: the rounds say so and the run ends normally
    out = tmp_path / "run"
    s = run(_cfg(["task=MG-2", "exploration=vacerl", "algo.n_steps=128", "algo.n_epochs=1", "frames=768",
                  "schedule.head_frames=256", "schedule.rebuild_every=256", "eval.episodes=1",
                  "logger.progress=false", *TINY_CAUSAL]), out)
    rounds = _rows(out / "rounds.csv")
    assert len(rounds) == 2 and all(int(r["episodes"]) == 0 and int(r["nodes"]) == 0 for r in rounds)
    assert s["frames"] == 768 and (out / "summary.json").exists()


def test_sigterm_saves_a_checkpoint(tmp_path):
    cfg = _cfg(_base("count") + ["frames=100000"])
    runner = TrainLoop(cfg, tmp_path / "run")
    timer = threading.Timer(3.0, lambda: signal.raise_signal(signal.SIGTERM))
    timer.start()
    try:
        s = runner.train()
    finally:
        timer.cancel()
    assert s["interrupted"] and 0 < s["frames"] < 100000
    state = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    assert state["loop"]["frames"] == s["frames"]
    assert state["components"]["exploration"]["transform"] is not None  # the SimHash counts travel with it


def test_unknown_exploration_names_the_options(tmp_path):
    cfg = _cfg(["exploration=none"])
    cfg.exploration.name = "curiosity"
    with pytest.raises(ValueError, match="curiosity.*none, count, rnd, attention, cai, vacerl"):
        TrainLoop(cfg, tmp_path)


def test_resuming_a_finished_run_leaves_it_untouched(tmp_path, caplog):
    out = tmp_path / "run"
    first = run(_cfg(_base("count") + ["checkpoint.every=512"]), out)
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    with caplog.at_level("WARNING", logger="vacerl_rl.train"):
        again = run(_cfg([f"resume={out}"]), "ignored")
    assert again["already_finished"] and again["eval_return"] == first["eval_return"]
    assert any("this run finished" in m for m in caplog.messages)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before


def test_an_old_checkpoint_format_is_refused(tmp_path):
    part = tmp_path / "part"
    run(_cfg(_base("none") + ["stop_after_frames=512"]), part)
    state = torch.load(part / "checkpoint.pt", weights_only=False)
    state["format"] = 1
    torch.save(state, part / "checkpoint.pt")
    with pytest.raises(ValueError, match="checkpoint format 1.*start a new run"):
        run(_cfg([f"resume={part}"]), "ignored")


@pytest.mark.parametrize("override,name", [("frames=-5", "frames=-5"), ("frames=0", "frames=0"),
                                           ("causal.M=1", "causal.M=1"), ("causal.phi_sim=1.5", "causal.phi_sim=1.5"),
                                           ("schedule.rebuild_every=0", "schedule.rebuild_every=0"),
                                           ("schedule.failures_per_success=0", "schedule.failures_per_success=0"),
                                           ("causal.step_input=pixels", "causal.step_input='pixels'"),
                                           ("algo.n_steps=0", "algo.n_steps=0"), ("eval.episodes=0", "eval.episodes=0"),
                                           ("exploration.alpha=-1", "exploration.alpha=-1.0")])
def test_out_of_range_values_fail_before_the_run_dir_exists(tmp_path, override, name):
    method = "count" if override.startswith("exploration") else "none"
    with pytest.raises(ValueError, match=f"{name}.*valid"):
        TrainLoop(_cfg([f"exploration={method}", override]), tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_a_missing_extra_logger_names_its_install(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_tensorboard(name, *args, **kwargs):
        if name.startswith("torch.utils.tensorboard") or name == "tensorboard":
            raise ModuleNotFoundError("No module named 'tensorboard'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_tensorboard)
    with pytest.raises(ImportError, match=r"pip install 'vacerl_rl\[tensorboard\]'"):
        TrainLoop(_cfg(["exploration=none", "logger=tensorboard"]), tmp_path / "run")


def test_ppo_evaluates_greedily_and_sampled_on_the_same_episodes(tmp_path):
    """Both evaluations every time; the sampled one is what it is without the greedy twin beside it."""
    from vacerl_rl.agents import EVAL_SEED_OFFSET
    from vacerl_rl.envs import make_env
    from vacerl_rl.evaluation import evaluate_policy

    cfg = _cfg(["task=MG-1", "frames=512", "algo.n_steps=256", "exploration=none"])
    agent = TrainLoop(cfg, tmp_path).agent
    torch.manual_seed(3)
    ev = agent.evaluate(4)
    alone = make_env("MG-1", seed=cfg.seed + EVAL_SEED_OFFSET, episode_stats=False)
    torch.manual_seed(3)
    want = evaluate_policy(alone, agent.actor, 4, agent.max_steps)
    assert (ev["eval_return_stochastic"], ev["eval_success_stochastic"]) == (want["eval_return"], want["eval_success"])
    assert (ev["eval_return"], ev["eval_success"]) == (want["eval_return"], want["eval_success"])  # the default
    greedy = evaluate_policy(make_env("MG-1", seed=cfg.seed + EVAL_SEED_OFFSET, episode_stats=False), agent.actor, 4,
                             agent.max_steps, deterministic=True)
    assert (ev["eval_return_greedy"], ev["eval_success_greedy"]) == (greedy["eval_return"], greedy["eval_success"])
    agent.conf.eval.deterministic = True
    ev = agent.evaluate(4)
    assert ev["eval_success"] == ev["eval_success_greedy"]
    agent.shutdown()
