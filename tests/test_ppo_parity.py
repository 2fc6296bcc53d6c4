"""PPOUpdater against stable-baselines3's PPO, the paper's backbone: the same rollout and the same
initial weights must give the same advantages and the same weights after the update."""

import pytest
import torch
from tensordict import TensorDict

from vacerl_rl.algos.ppo import PPOConfig, PPOUpdater, make_ppo_models
from vacerl_rl.envs import make_env, make_gym_env

sb3 = pytest.importorskip("stable_baselines3")
from stable_baselines3.common.logger import Logger  # noqa: E402


def _linears(seq):
    return [m for m in seq if isinstance(m, torch.nn.Linear)]


def _sb3_after_one_update(task: str, n_steps: int, n_epochs: int, seed: int):
    """Trains SB3 for one rollout (one minibatch of the whole rollout) and returns the model, the
    rollout as a torchrl tensordict, SB3's advantages and SB3's initial weights."""
    model = sb3.PPO("MlpPolicy", make_gym_env(task), n_steps=n_steps, batch_size=n_steps, n_epochs=n_epochs,
                    ent_coef=0.001, seed=seed, device="cpu", verbose=0)
    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default logger makes a folder in /tmp
    p = model.policy
    initial = [(lin.weight.detach().clone(), lin.bias.detach().clone())
               for lin in _linears(p.mlp_extractor.policy_net) + [p.action_net]
               + _linears(p.mlp_extractor.value_net) + [p.value_net]]
    captured = {}
    train = model.train

    def capture_then_train():
        rb = model.rollout_buffer
        captured.update(obs=torch.as_tensor(rb.observations[:, 0]), act=torch.as_tensor(rb.actions[:, 0, 0]).long(),
                        rew=torch.as_tensor(rb.rewards[:, 0]), start=torch.as_tensor(rb.episode_starts[:, 0]),
                        logp=torch.as_tensor(rb.log_probs[:, 0]), adv=torch.as_tensor(rb.advantages[:, 0]),
                        last_obs=torch.as_tensor(model._last_obs[0]), last_start=bool(model._last_episode_starts[0]))
        train()

    model.train = capture_then_train
    model.learn(total_timesteps=n_steps)
    obs = captured["obs"].float()
    done = torch.cat([captured["start"][1:], torch.tensor([float(captured["last_start"])])]).bool()[:, None]
    td = TensorDict({
        "observation": obs, "action": captured["act"], "action_log_prob": captured["logp"].float(),
        "next": {"observation": torch.cat([obs[1:], captured["last_obs"].float()[None]]),
                 "reward": captured["rew"].float()[:, None], "done": done, "terminated": done},
    }, [n_steps])
    return model, td, captured["adv"].float(), initial


@pytest.mark.parametrize("n_epochs", [1, 4])
def test_ppo_update_matches_stable_baselines3(n_epochs):
    task, n_steps = "FL-4x4", 512
    model, td, sb3_adv, initial = _sb3_after_one_update(task, n_steps, n_epochs, seed=3)
    assert td["next", "reward"].sum() >= 1  # the rollout reaches the goal: the rewards take part
    actor, critic = make_ppo_models(make_env(task, seed=0), "vector")
    ours = _linears(actor.module[0].module[1]) + _linears(critic.module[1])
    with torch.no_grad():
        for lin, (w, b) in zip(ours, initial):
            lin.weight.copy_(w)
            lin.bias.copy_(b)
    updater = PPOUpdater(actor, critic, PPOConfig(n_steps=n_steps, batch_size=n_steps, n_epochs=n_epochs))
    with torch.no_grad():
        adv = updater.advantage(td.clone())["advantage"].squeeze(-1)
    torch.testing.assert_close(adv, sb3_adv, atol=1e-5, rtol=1e-5)
    updater.update(td)
    p = model.policy
    theirs = _linears(p.mlp_extractor.policy_net) + [p.action_net] + _linears(p.mlp_extractor.value_net) + [p.value_net]
    moved = max(float((lin.weight - w).abs().max()) for lin, (w, _) in zip(theirs, initial))
    assert moved > 1e-4  # the update did something, so agreeing is not trivial
    for a, b in zip(ours, theirs):
        torch.testing.assert_close(a.weight, b.weight, atol=1e-6, rtol=0)
        torch.testing.assert_close(a.bias, b.bias, atol=1e-6, rtol=0)
