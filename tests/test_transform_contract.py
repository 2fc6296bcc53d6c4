"""The torchrl transform contract, run over every bonus transform of the package.

For each: one env, ``SerialEnv`` and ``ParallelEnv`` (the transform on the parent) give the values
``forward`` gives on the same collected batch; ``check_env_specs`` passes; in a ``Compose`` with
:class:`AddIntrinsicReward` the reward is the env's plus the bonus; a replay buffer either gives the
collection-time values (a transform that counts nothing) or refuses with a clear error (one that
counts visits); a ``state_dict`` round trip gives the same bonuses; ``update_graph`` reaches the
transform of a ``ParallelEnv``.
"""

from __future__ import annotations

import pytest
import torch
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from vacerl_rl.causal import CausalGraph
from vacerl_rl.envs import make_env
from vacerl_rl.transforms import (
    AddIntrinsicReward,
    AttentionRewardTransform,
    CAIRewardTransform,
    CausalRewardTransform,
    SimHashCountTransform,
)

OBS, ACT = torch.eye(16), torch.eye(4)


def _step(cell, action):
    return torch.cat([OBS[cell], ACT[action]])


def _graph(cells=((14, 2), (10, 1), (6, 1), (2, 1), (13, 2), (9, 1))) -> CausalGraph:
    """A chain over FrozenLake steps that a random walk from cell 0 meets often."""
    steps = torch.stack([_step(c, a) for c, a in cells])
    K = steps.shape[0]
    adj = torch.zeros(K, K, dtype=torch.bool)
    adj[torch.arange(K - 1), torch.arange(1, K)] = True
    scores = torch.cat([torch.tensor([float("inf")]), torch.linspace(0.9, 0.1, K - 1)])
    return CausalGraph.from_nodes(steps, steps[:, :16], steps[:, 16:].argmax(-1), scores, adj, "exact", 4,
                                  attention_order=False, dictionary=(steps[1:], scores[1:]))


def _cai():
    with torch.random.fork_rng():  # the same fitted model every call
        torch.manual_seed(0)
        t = CAIRewardTransform(obs_dim=16, n_actions=4, alpha=1.0, hidden=16)
        g = torch.Generator().manual_seed(0)
        obs = OBS[torch.randint(0, 16, (256,), generator=g)]
        act = torch.randint(0, 4, (256,), generator=g)
        t.fit(obs, act, (obs[:, 14] == 1) & (act == 2), epochs=5, generator=g)
    return t


def _attention():
    t = AttentionRewardTransform(alpha=0.5, mode="exact", n_actions=4)
    t.update_graph(_graph())
    return t


FACTORIES = {
    "count": lambda: SimHashCountTransform(alpha=0.5, n_actions=4),
    "causal": lambda: CausalRewardTransform(_graph(), alpha=0.2),
    "causal-1/ep": lambda: CausalRewardTransform(_graph(), alpha=0.2, once_per_episode=True),
    "attention": _attention,
    "cai": _cai,
}


def _fl(seed):
    return lambda: make_env("FL-4x4", seed=seed)


def _same_in_forward(make, td):
    """The bonuses a fresh transform gives on the collected batch ``td`` (its bonus key removed)."""
    fresh = make()
    return fresh(td.clone().exclude(("next", "intrinsic_reward")))["next", "intrinsic_reward"]


@pytest.mark.parametrize("name", list(FACTORIES))
def test_single_env_and_compose_with_the_mixer(name):
    make = FACTORIES[name]
    check_env_specs(make_env("FL-4x4", seed=0).append_transform(make()))
    env = make_env("FL-4x4", seed=0).append_transform(Compose(make(), AddIntrinsicReward(scale=0.5)))
    torch.manual_seed(0)
    td = env.rollout(300, break_when_any_done=False)
    bonus = td["next", "intrinsic_reward"]
    assert (bonus > 0).any()
    env_reward = td["next", "success"].float().reshape(bonus.shape)  # FrozenLake: 1 at the goal
    torch.testing.assert_close(td["next", "reward"], env_reward + 0.5 * bonus)
    torch.testing.assert_close(_same_in_forward(make, td), bonus)
    check_env_specs(env)


@pytest.mark.parametrize("name", list(FACTORIES))
def test_serial_and_parallel_env_equal_forward_on_the_batch(name):
    make = FACTORIES[name]
    senv = TransformedEnv(SerialEnv(2, [_fl(1), _fl(2)]), make())
    torch.manual_seed(1)
    std = senv.rollout(200, break_when_any_done=False)
    senv.close()
    assert std.batch_size == torch.Size([2, 200]) and (std["next", "intrinsic_reward"] > 0).any()
    torch.testing.assert_close(_same_in_forward(make, std), std["next", "intrinsic_reward"])
    check_env_specs(TransformedEnv(SerialEnv(2, [_fl(1), _fl(2)]), make()))
    penv = TransformedEnv(ParallelEnv(2, [_fl(1), _fl(2)], mp_start_method="fork"), make())
    try:
        torch.manual_seed(1)
        ptd = penv.rollout(200, break_when_any_done=False)
    finally:
        penv.close()
    torch.testing.assert_close(_same_in_forward(make, ptd), ptd["next", "intrinsic_reward"])


@pytest.mark.parametrize("name", list(FACTORIES))
def test_replay_buffer_identical_or_refused(name):
    make = FACTORIES[name]
    env = make_env("FL-4x4", seed=0).append_transform(make())
    torch.manual_seed(0)
    td = env.rollout(200, break_when_any_done=False)
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(500), batch_size=64)
    rb.extend(td.clone().exclude(("next", "intrinsic_reward")))
    t = make()
    rb.append_transform(t)
    if t.counts_visits:
        with pytest.raises(RuntimeError, match="counts visits"):
            rb.sample()
    else:
        sample = rb.sample(return_info=True)
        sample, info = sample
        torch.testing.assert_close(sample["next", "intrinsic_reward"], td["next", "intrinsic_reward"][info["index"]])
    # the supported way for every transform: the bonus stored at collection, mixed in on sampling
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(500), batch_size=64)
    rb.extend(td.clone())
    rb.append_transform(AddIntrinsicReward())
    s = rb.sample()
    bonus = s["next", "intrinsic_reward"]
    torch.testing.assert_close(s["next", "reward"], s["next", "success"].float().reshape(bonus.shape) + bonus)


@pytest.mark.parametrize("name", list(FACTORIES))
def test_state_dict_round_trip(name):
    make = FACTORIES[name]
    t = make()
    env = make_env("FL-4x4", seed=0).append_transform(t)
    torch.manual_seed(0)
    env.rollout(150, break_when_any_done=False)
    clone = make()
    clone.load_state_dict(t.state_dict())
    steps = torch.stack([OBS[c] for c in (10, 6, 2, 0, 9, 13)]), torch.tensor([1, 1, 1, 0, 1, 2])
    assert t.bonus(*steps).tolist() == clone.bonus(*steps).tolist()
    assert t.bonus(*steps).tolist() == t.bonus(*steps).tolist()  # bonus() changes nothing


@pytest.mark.parametrize("name", ["causal", "attention"])
def test_update_graph_reaches_the_transform_of_a_parallel_env(name):
    t = FACTORIES[name]()
    t.update_graph(_graph(((14, 2), (5, 3))))  # a node no walk meets: no bonus
    penv = TransformedEnv(ParallelEnv(2, [_fl(1), _fl(2)], mp_start_method="fork"), t)
    try:
        torch.manual_seed(0)
        assert (penv.rollout(100, break_when_any_done=False)["next", "intrinsic_reward"] == 0).all()
        t.update_graph(_graph())  # the transform lives on the parent: the next steps use the new graph
        torch.manual_seed(0)
        assert (penv.rollout(100, break_when_any_done=False)["next", "intrinsic_reward"] > 0).any()
    finally:
        penv.close()


def _fl_env():
    return make_env("FL-4x4", seed=0)


@pytest.mark.timeout(180)
def test_update_graph_reaches_a_multi_process_collector_through_postproc():
    """Each worker of a MultiSyncCollector holds its own env copy; the transform passed as postproc
    runs in the main process on every batch, so a graph update takes effect on the next batch."""
    from torchrl.collectors import MultiSyncCollector

    t = CausalRewardTransform(_graph(((14, 2), (5, 3))), alpha=0.2)  # a node no walk meets
    col = MultiSyncCollector([_fl_env, _fl_env], None, frames_per_batch=400, total_frames=1200,
                             postproc=Compose(t, AddIntrinsicReward()), cat_results="stack")
    try:
        batches = iter(col)
        first = next(batches)
        assert (first["next", "intrinsic_reward"] == 0).all()
        t.update_graph(_graph())
        second = next(batches)
        bonus = second["next", "intrinsic_reward"]
        assert (bonus > 0).any()
        torch.testing.assert_close(second["next", "reward"], second["next", "success"].float().reshape(bonus.shape) + bonus)
    finally:
        col.shutdown()
