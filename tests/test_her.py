"""Hindsight relabelling: the pinned "future" offsets, rewards equal to the env's compute_reward,
and terminated set only where a level asks for it."""

import torch
from tensordict import TensorDict
from torchrl.data import HERReplayBuffer, LazyTensorStorage

from vacerl_rl._torchrl_private import gym_env
from vacerl_rl.data import SuccessTerminates, compute_reward_fn, make_her_buffer
from vacerl_rl.envs import make_env

T = 10


def _episode() -> TensorDict:
    """One episode of T steps on a line: the achieved goal is t before step t and t + 1 after it."""
    t = torch.arange(T, dtype=torch.float32)[:, None]
    done = torch.zeros(T, 1, dtype=torch.bool)
    done[-1] = True
    return TensorDict({"achieved_goal": t, "desired_goal": torch.full((T, 1), -1.0), "observation": t,
                       "next": {"achieved_goal": t + 1, "desired_goal": torch.full((T, 1), -1.0), "reward": -torch.ones(T, 1),
                                "done": done, "terminated": torch.zeros(T, 1, dtype=torch.bool)}}, [T])


def _offsets(rb) -> torch.Tensor:
    rb.extend(_episode())
    torch.manual_seed(0)
    out = []
    for _ in range(200):
        s = rb.sample()
        out.append((s["desired_goal"] - s["achieved_goal"]).squeeze(-1))
    return torch.cat(out).round().long()


def test_future_offsets_are_one_to_the_episode_end():
    rb = make_her_buffer(lambda td: -torch.ones(*td.batch_size, 1), capacity=100, batch_size=64, her_ratio=1.0)
    off = _offsets(rb)
    assert int(off.min()) == 1 and int(off.max()) == T  # never the step's own start; the final goal drawn
    assert set(off.tolist()) == set(range(1, T + 1))
    # torchrl's default keys: offset 0 in a large share, and the final achieved goal never
    default = HERReplayBuffer(reward_fn=lambda td: -torch.ones(*td.batch_size, 1), her_ratio=1.0,
                              storage=LazyTensorStorage(100), batch_size=64)
    off0 = _offsets(default)
    assert float((off0 == 0).float().mean()) > 0.2 and int(off0.max()) == T - 1


def test_relabelled_rewards_equal_the_env_compute_reward():
    env = make_env("FetchReach", seed=0)
    compute = gym_env(env).unwrapped.compute_reward
    torch.manual_seed(0)
    td = env.rollout(100, break_when_any_done=False)  # one time-limited episode
    assert bool(td["next", "done"][-1])
    rb = make_her_buffer(compute_reward_fn(compute), capacity=1000, batch_size=256, her_ratio=0.8)
    rb.extend(td.reshape(-1))
    s = rb.sample()
    expected = torch.as_tensor(compute(s["next", "achieved_goal"].numpy(), s["desired_goal"].numpy(), None),
                               dtype=torch.float32)
    torch.testing.assert_close(s["next", "reward"].reshape(-1), expected.reshape(-1))
    relabelled = s[: int(0.8 * 256)]
    assert (relabelled["next", "reward"] == 0).any()  # hindsight goals are reached
    assert not s["next", "terminated"].any()  # the buffer leaves terminated as stored (Fetch: time limit)
    s = SuccessTerminates()(rb.sample())  # on the sample: a buffer transform would run before the relabelling
    torch.testing.assert_close(s["next", "terminated"].reshape(-1), (s["next", "reward"] == 0).reshape(-1))
