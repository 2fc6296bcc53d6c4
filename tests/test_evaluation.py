"""evaluate_policy: whole episodes on a batched env, each env its fixed quota; training's draws untouched."""

import torch
from tensordict import TensorDictBase

from vacerl_rl.agents.ppo import EVAL_SEED_OFFSET
from vacerl_rl.algos.ppo import make_ppo_models
from vacerl_rl.envs import TASKS, make_env
from vacerl_rl.evaluation import evaluate_policy

LEFT, DOWN, RIGHT = 0, 1, 2


class Scripted:
    """Plays ``plan`` (one action per step of the episode; the last action repeated), counting its calls."""

    def __init__(self, plan):
        self.plan, self.calls = plan, 0

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        self.calls += 1
        obs = td["observation"].reshape(-1, 16)
        # FL-4x4's one-hot cell tells where the agent is: the plan's step is the number of moves made so far
        cells = obs.argmax(-1)
        step = torch.tensor([{0: 0, 4: 1, 8: 2, 9: 3, 10: 4, 14: 5}.get(int(c), 5) for c in cells])
        action = torch.tensor(self.plan)[step.clamp_max(len(self.plan) - 1)]
        td["action"] = action.reshape(td.batch_size)
        return td


def _eval_env(num_envs):
    return make_env("FL-4x4", seed=EVAL_SEED_OFFSET, num_envs=num_envs)


def test_a_solving_policy_scores_one_on_every_env_and_episode():
    policy = Scripted([DOWN, DOWN, RIGHT, RIGHT, DOWN, RIGHT])  # (0,0) → (3,3) round the holes
    for num_envs in (1, 3):
        r = evaluate_policy(_eval_env(num_envs), policy, episodes=7, max_steps=TASKS["FL-4x4"].max_steps)
        assert r == {"eval_return": 1.0, "eval_success": 1.0}


def test_each_env_plays_its_quota_of_whole_episodes_and_no_more():
    limit = TASKS["FL-4x4"].max_steps
    for episodes, batches in ((7, 3), (6, 2), (2, 1)):  # 3 envs: quotas (3, 2, 2), (2, 2, 2), (1, 1, 0)
        policy = Scripted([LEFT])  # against the wall: every episode runs to the time limit
        r = evaluate_policy(_eval_env(3), policy, episodes=episodes, max_steps=limit)
        assert r == {"eval_return": 0.0, "eval_success": 0.0}
        assert policy.calls == batches * limit


def test_the_evaluation_leaves_trainings_random_draws_as_they_were():
    env = make_env("FL-4x4", seed=5, num_envs=4)
    actor, _ = make_ppo_models(env, "vector")
    torch.manual_seed(0)
    expected = torch.rand(3)
    torch.manual_seed(0)
    evaluate_policy(env, actor, episodes=8, max_steps=TASKS["FL-4x4"].max_steps)  # sampled actions
    assert torch.equal(torch.rand(3), expected)
