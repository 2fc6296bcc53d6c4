import pytest
import torch
from hydra import compose, initialize_config_dir

from vacerl_rl.algos.ppo import ObsEncoder, PPOConfig, PPOUpdater, make_ppo_models
from vacerl_rl.envs import make_env
from vacerl_rl.train import CONF_DIR, run


def _cfg(overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


@pytest.mark.parametrize("kind,shape", [("vector", (16,)), ("grid", (7, 7, 3)), ("pixels", (36, 36, 3))])
def test_encoder_shapes(kind, shape):
    enc = ObsEncoder(kind, shape)
    assert enc(torch.zeros(4, 3, *shape)).shape == (4, 3, enc.out_dim)


def test_ppo_update_changes_policy_and_uses_torchrl_loss():
    env = make_env("FL-4x4", seed=0)
    actor, critic = make_ppo_models(env, "vector")
    up = PPOUpdater(actor, critic, PPOConfig(n_epochs=2, batch_size=32))
    before = [p.clone() for p in actor.parameters()]
    with torch.no_grad():
        td = env.rollout(128, actor, break_when_any_done=False)
    stats = up.update(td)
    assert set(stats) == {"loss_objective", "loss_critic", "loss_entropy"}
    assert any(not torch.equal(a, b) for a, b in zip(before, actor.parameters()))


def _updated_weights(compile: bool, td) -> torch.Tensor:
    torch.manual_seed(0)
    actor, critic = make_ppo_models(make_env("FL-4x4", seed=0), "vector")
    up = PPOUpdater(actor, critic, PPOConfig(n_epochs=2, batch_size=32), generator=torch.Generator().manual_seed(0),
                    compile=compile)
    up.update(td)
    return torch.cat([p.detach().reshape(-1) for p in up.loss.parameters()])


def test_compiled_update_is_the_same_update_and_repeats_exactly():
    """algo.compile: the compiled loss and Adam step give the eager update up to rounding, and the
    same numbers twice."""
    env = make_env("FL-4x4", seed=0)
    torch.manual_seed(1)
    actor, _ = make_ppo_models(env, "vector")
    with torch.no_grad():
        td = env.rollout(120, actor, break_when_any_done=False)  # minibatches of 32 and a last one of 24
    eager, compiled, again = _updated_weights(False, td), _updated_weights(True, td), _updated_weights(True, td)
    assert torch.equal(compiled, again)
    torch.testing.assert_close(compiled, eager, rtol=0, atol=1e-4)


def _update_with(target_kl, td):
    torch.manual_seed(0)
    actor, critic = make_ppo_models(make_env("FL-4x4", seed=0), "vector")
    up = PPOUpdater(actor, critic, PPOConfig(n_epochs=3, batch_size=32, target_kl=target_kl),
                    generator=torch.Generator().manual_seed(0))
    stats = up.update(td)
    return stats, up.last_stopped_early, torch.cat([p.detach().reshape(-1) for p in up.loss.parameters()])


def test_target_kl_stops_the_epochs_at_the_first_minibatch_past_it():
    """SB3's rule: a minibatch whose approximate KL exceeds 1.5 * target_kl takes no step and ends the
    update; the first minibatch (KL 0: the rollout's own policy) always steps; a bound never reached
    changes nothing."""
    env = make_env("FL-4x4", seed=0)
    torch.manual_seed(0)
    actor, _ = make_ppo_models(env, "vector")  # the updater's initial policy: its rollout's log-probs
    with torch.no_grad():
        td = env.rollout(128, actor, break_when_any_done=False)  # 4 minibatches an epoch
    free, _, free_w = _update_with(None, td)
    tiny, stopped, _ = _update_with(1e-6, td)
    assert "minibatches" not in free and stopped and tiny["minibatches"] == 1.0
    loose, stopped, loose_w = _update_with(1e9, td)
    assert not stopped and loose["minibatches"] == 3 * 4.0
    assert torch.equal(loose_w, free_w)  # the same update as without the bound
    with pytest.raises(ValueError, match=r"algo.target_kl=0 is out of range; valid: a number > 0, or null"):
        PPOConfig(target_kl=0)


def test_compile_resolves_by_observation_and_run_length():
    from vacerl_rl.algos.ppo import COMPILE_MIN_FRAMES, resolve_compile

    assert resolve_compile(PPOConfig(), "vector", COMPILE_MIN_FRAMES) is True
    assert resolve_compile(PPOConfig(), "vector", COMPILE_MIN_FRAMES - 1) is False
    assert resolve_compile(PPOConfig(), "pixels", 10 ** 9) is False
    assert resolve_compile(PPOConfig(compile=False), "grid", 10 ** 9) is False


def test_compile_without_a_cpp_compiler_says_so(monkeypatch):
    import vacerl_rl.algos.ppo as ppo

    monkeypatch.setattr(ppo, "have_cpp_compiler", lambda: False)
    assert ppo.resolve_compile(PPOConfig(), "grid", 10 ** 9) is False
    with pytest.raises(ValueError, match="algo.compile=true needs the C\\+\\+ compiler.*algo.compile=false"):
        ppo.resolve_compile(PPOConfig(compile=True), "grid", 10)


def test_ppo_solves_frozenlake_4x4(tmp_path):
    cfg = _cfg(["task=FL-4x4", "algo=ppo_small", "exploration=none", "frames=12288", "eval.episodes=50",
                "seed=0", "logger.progress=false"])
    summary = run(cfg, tmp_path)
    assert summary["eval_success"] >= 0.9
    assert summary["frames"] == 12288


def test_ppo_on_16_vectorised_envs_solves_frozenlake_4x4(tmp_path):
    """The fast setting (16 envs per batch, rollouts of 16 x 128 = 2,048 frames)."""
    cfg = _cfg(["task=FL-4x4", "exploration=none", "algo.num_envs=16", "algo.n_steps=128", "frames=20000",
                "eval.episodes=50", "seed=0", "logger.progress=false"])
    summary = run(cfg, tmp_path)
    assert summary["eval_success"] >= 0.9
    assert summary["frames"] == 20480 and summary["num_envs"] == 16


def test_same_seed_same_numbers(tmp_path):
    over = ["task=FL-4x4", "algo=ppo_small", "exploration=none", "frames=512", "eval.episodes=5", "seed=3",
            "logger.progress=false"]
    a = run(_cfg(over), tmp_path / "a")
    b = run(_cfg(over), tmp_path / "b")
    assert a["eval_return"] == b["eval_return"] and a["eval_success"] == b["eval_success"]
    ma = (tmp_path / "a" / "metrics.csv").read_text().splitlines()[1].split(",")[:3]
    mb = (tmp_path / "b" / "metrics.csv").read_text().splitlines()[1].split(",")[:3]
    assert ma == mb


@pytest.mark.slow
def test_vacerl_solves_frozenlake_4x4_at_the_paper_budget(tmp_path):
    """The main job's settings with the small-budget PPO: seed 4 reached 0.96 in the Table 1 sweep."""
    cfg = _cfg(["experiment=table1/fl4x4", "exploration=vacerl", "algo=ppo_small", "seed=4",
                "logger.progress=false"])
    summary = run(cfg, tmp_path)
    assert summary["rounds"] == 2 and summary["eval_success"] >= 0.9
