"""Exploration transforms: exact reward values, the torchrl transform contract, state round trips."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.transforms import RNDTransform
from torchrl.envs.utils import check_env_specs

from vacerl_rl.causal import CausalGraph
from vacerl_rl.envs import make_env
from vacerl_rl.transforms import (
    AddIntrinsicReward,
    AttentionRewardTransform,
    CAIRewardTransform,
    CausalRewardTransform,
    SimHashCountTransform,
    goal_reached_later,
    occurrence_rank,
)

OBS = torch.eye(16)
ACT = torch.eye(4)


def fl_step(cell: int, action: int) -> torch.Tensor:
    return torch.cat([OBS[cell], ACT[action]])


def visit(t, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    """The steps through ``t`` in order, as a flat collected batch (counted); their bonuses."""
    n = obs.shape[0]
    td = TensorDict({"observation": obs, "action": act,
                     "next": {"reward": torch.zeros(n, 1), "done": torch.zeros(n, 1, dtype=torch.bool)}}, [n])
    return t(td)["next", "intrinsic_reward"].squeeze(-1)


def chain_graph() -> CausalGraph:
    """root (cell 14, right) <- (cell 10, down) <- (cell 6, down) <- (cell 2, down); (cell 0, left)
    is a node outside the tree. Nodes are in descending score, causes above their effects (the
    attention-order rule of Phase 3)."""
    steps = torch.stack([fl_step(14, 2), fl_step(2, 1), fl_step(6, 1), fl_step(10, 1), fl_step(0, 0)])
    adj = torch.zeros(5, 5, dtype=torch.bool)
    adj[0, 3] = adj[3, 2] = adj[2, 1] = True  # adjacency[i, j]: j causes i
    scores = torch.tensor([float("inf"), 0.4, 0.3, 0.2, 0.1])
    return CausalGraph.from_nodes(steps, steps[:, :16], steps[:, 16:].argmax(-1), scores, adj, "exact", 4)


def test_occurrence_rank():
    assert occurrence_rank(torch.tensor([3, 1, 3, 3, 1, 0])).tolist() == [1, 1, 2, 3, 2, 1]


def test_causal_reward_exact_values_depths_and_repeats():
    g = chain_graph()
    assert g.depth.tolist() == [0, 3, 2, 1, -1] and g.height == 3
    alpha = 0.3  # large, so the depth term is visible
    t = CausalRewardTransform(g, alpha=alpha, r_goal=1.0)
    cells = [(2, 1), (6, 1), (10, 1), (10, 1), (14, 2), (0, 0), (5, 3), (10, 1), (2, 1)]
    obs = torch.stack([OBS[c] for c, _ in cells])
    act = torch.tensor([a for _, a in cells])
    assert t.bonus(obs, act).tolist() == visit(t, obs, act).tolist()  # bonus() counts nothing
    t = CausalRewardTransform(g, alpha=alpha, r_goal=1.0)
    r = visit(t, obs, act)
    r0 = alpha / 3
    expected = [(1 - 2 * r0) / 1, (1 - r0) / 1, 1.0, 1 / math.sqrt(2), 0.0, 0.0, 0.0, 1 / math.sqrt(3),
                (1 - 2 * r0) / math.sqrt(2)]
    assert r.tolist() == pytest.approx(expected, abs=1e-6)
    assert t.counts.tolist() == [1, 2, 1, 3, 1]  # the root and the off-tree node are counted too
    assert CausalRewardTransform.expected(3, 3, 2, alpha=alpha) == pytest.approx(expected[-1])


def test_causal_reward_env_step_equals_batch_and_replay_buffer_is_refused():
    g = chain_graph()
    env = make_env("FL-4x4", seed=3).append_transform(Compose(CausalRewardTransform(g, alpha=0.2), AddIntrinsicReward()))
    torch.manual_seed(0)
    td = env.rollout(300, break_when_any_done=False)
    got = td["next", "intrinsic_reward"].clone()
    assert (got > 0).any()
    torch.testing.assert_close(td["next", "reward"], td["next", "success"].float().reshape(got.shape) + got)  # mixed
    # the same steps through a fresh transform, as a collected batch: the bonus key only
    plain = td.clone().exclude(("next", "intrinsic_reward"))
    plain["next", "reward"] = td["next", "success"].float().reshape(got.shape)
    fresh = CausalRewardTransform(g, alpha=0.2)
    out = fresh(plain.clone())
    torch.testing.assert_close(out["next", "intrinsic_reward"], got)
    torch.testing.assert_close(out["next", "reward"], plain["next", "reward"])  # the reward untouched
    # a [B, T] batch is read time-major, as SerialEnv steps it
    senv = TransformedEnv(SerialEnv(2, [lambda: make_env("FL-4x4", seed=1), lambda: make_env("FL-4x4", seed=2)]),
                          CausalRewardTransform(g, alpha=0.2))
    torch.manual_seed(1)
    btd = senv.rollout(200, break_when_any_done=False)
    assert btd.batch_size == torch.Size([2, 200])
    fresh = CausalRewardTransform(g, alpha=0.2)
    torch.testing.assert_close(fresh(btd.clone())["next", "intrinsic_reward"], btd["next", "intrinsic_reward"])
    senv.close()
    # a replay buffer samples out of order and would count again: refused, with what to do instead
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(1000), batch_size=50)
    rb.extend(plain.clone())
    rb.append_transform(CausalRewardTransform(g, alpha=0.2))
    with pytest.raises(RuntimeError, match="AddIntrinsicReward"):
        rb.sample()
    # the supported way: the bonus stored at collection, mixed in on sampling
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(1000), batch_size=50)
    rb.extend(out.clone())
    rb.append_transform(AddIntrinsicReward(scale=0.5))
    sample = rb.sample()
    bonus = sample["next", "intrinsic_reward"]
    torch.testing.assert_close(sample["next", "reward"], sample["next", "success"].float().reshape(bonus.shape) + 0.5 * bonus)


def farm_graph() -> CausalGraph:
    """The chain of :func:`chain_graph` plus (cell 0, left), a wall bump that repeats in place, as a
    parent of (cell 2, down): depth 4 of height 4 (the attention-order rule off, as the bump scores
    lowest)."""
    g = chain_graph()
    adj = g.adjacency.clone()
    adj[1, 4] = True
    return CausalGraph.from_nodes(g.steps, g.steps[:, :16], g.steps[:, 16:].argmax(-1), g.scores, adj, "exact", 4,
                                  attention_order=False)


def test_causal_reward_once_per_episode_exact_values():
    g = chain_graph()
    alpha = 0.3
    r0 = alpha / 3
    t = CausalRewardTransform(g, alpha=alpha, once_per_episode=True)
    # episode 1: 10 10 6 10 (done); episode 2: 10 2 2
    cells = [(10, 1), (10, 1), (6, 1), (10, 1), (10, 1), (2, 1), (2, 1)]
    done = torch.tensor([0, 0, 0, 1, 0, 0, 0], dtype=torch.bool)[:, None]
    td = TensorDict({"observation": torch.stack([OBS[c] for c, _ in cells]),
                     "action": torch.tensor([a for _, a in cells]),
                     "next": TensorDict({"reward": torch.zeros(7, 1), "done": done}, [7])}, [7])
    r = t(td)["next", "intrinsic_reward"].squeeze(-1)
    expected = [1.0, 0.0, 1 - r0, 0.0, 1 / math.sqrt(4), 1 - 2 * r0, 0.0]
    assert r.tolist() == pytest.approx(expected, abs=1e-6)
    assert t.counts.tolist() == [0, 2, 1, 4, 0]  # every visit counts in n, paid or not
    with pytest.raises(KeyError, match="lacks"):  # no done flags: no episodes to split the batch into
        t(td.exclude(("next", "done")))
    # as Eq. 6 as written, the same steps pay at every visit
    plain = CausalRewardTransform(g, alpha=alpha)(td.clone())["next", "intrinsic_reward"].squeeze(-1)
    assert plain.tolist() == pytest.approx([1.0, 1 / math.sqrt(2), 1 - r0, 1 / math.sqrt(3), 1 / math.sqrt(4),
                                            1 - 2 * r0, (1 - 2 * r0) / math.sqrt(2)], abs=1e-6)


@pytest.mark.parametrize("num_envs", [1, 4])
def test_causal_reward_once_per_episode_bounds_farming(num_envs):
    g = farm_graph()
    assert g.depth.tolist() == [0, 3, 2, 1, 4]
    t = CausalRewardTransform(g, alpha=0.2, once_per_episode=True)
    env = make_env("FL-4x4", seed=1, num_envs=num_envs).append_transform(t)
    torch.manual_seed(1)
    td = env.rollout(200, break_when_any_done=False)
    r = td["next", "intrinsic_reward"].reshape(num_envs, 200)
    done = td["next", "done"].reshape(num_envs, 200)
    assert done.sum(1).min() >= 3  # several episodes per env, each env reset on its own
    # each env's episodes: no node pays twice, so an episode's intrinsic return is at most the tree's sum
    bound = float(t.node_rewards().sum())
    for e in range(num_envs):
        ends = done[e].nonzero().squeeze(-1).tolist()
        for a, b in zip([-1, *ends], [*ends, done.shape[1] - 1]):
            assert float(r[e, a + 1: b + 1].sum()) <= bound + 1e-6
            assert int((r[e, a + 1: b + 1] > 0).sum()) <= g.num_nodes - 1
    # the same steps as a batch ([T] or [4, T]) through a fresh transform: identical values and counts
    fresh = CausalRewardTransform(g, alpha=0.2, once_per_episode=True)
    plain = td.clone()
    torch.testing.assert_close(fresh(plain)["next", "intrinsic_reward"], td["next", "intrinsic_reward"])
    assert fresh.counts.tolist() == t.counts.tolist()
    # Eq. 6 as written pays the wall bump at cell 0 many times in one episode
    farm = CausalRewardTransform(g, alpha=0.2)(plain.clone())["next", "intrinsic_reward"]
    assert (farm > 0).sum() > (r > 0).sum()


def rollout_graph(task: str, K: int, seed: int = 0) -> CausalGraph:
    """K distinct steps of a random rollout of ``task`` as nodes, chained root <- 1 <- 2 ... (depths 0..K-1)."""
    from vacerl_rl.causal import step_vectors

    env = make_env(task, seed=seed)
    torch.manual_seed(seed)
    td = env.rollout(2000, break_when_any_done=False)
    n_actions = int(env.action_spec.space.n)
    steps = torch.unique(step_vectors(td["observation"], td["action"], n_actions), dim=0)
    steps = steps[torch.randperm(steps.shape[0])[:K]]
    adj = torch.zeros(K, K, dtype=torch.bool)
    adj[torch.arange(K - 1), torch.arange(1, K)] = True  # node i + 1 causes node i
    scores = torch.cat([torch.tensor([float("inf")]), torch.linspace(1.0, 0.1, K - 1)])
    obs_dim = steps.shape[-1] - n_actions
    return CausalGraph.from_nodes(steps, steps[:, :obs_dim], steps[:, obs_dim:].argmax(-1), scores, adj,
                                  "exact" if task.startswith("FL") else "obs_cos", n_actions, attention_order=False)


@pytest.mark.parametrize("task", ["FL-4x4", "MG-2"])
@pytest.mark.parametrize("once", [False, True])
def test_causal_reward_one_env_step_is_bit_identical_to_batch(task, once):
    """The unbatched ``env.step`` path (numpy scalars) against the batch path (tensors), on real
    steps of the task: exact matching on FrozenLake, cosine matching on MiniGrid."""
    g = rollout_graph(task, 8 if task == "FL-4x4" else 40)
    t = CausalRewardTransform(g, once_per_episode=once)
    env = make_env(task, seed=0).append_transform(t)
    torch.manual_seed(1)
    td = env.rollout(4000 if task == "FL-4x4" else 1500, break_when_any_done=False)  # FL: visits in the hundreds
    r = td["next", "intrinsic_reward"]
    assert int((r > 0).sum()) >= 50 and int(td["next", "done"].sum()) >= 3  # many paying steps, several episodes
    fresh = CausalRewardTransform(g, once_per_episode=once)
    plain = td.clone()
    assert torch.equal(fresh(plain)["next", "intrinsic_reward"], r)
    assert torch.equal(fresh.counts, t.counts)


def test_causal_reward_once_per_episode_state_round_trip():
    g = farm_graph()
    t = CausalRewardTransform(g, once_per_episode=True)
    env = make_env("FL-4x4", seed=0).append_transform(t)
    env.reset()
    step = TensorDict({"observation": OBS[0][None], "action": torch.tensor([0])}, [1])
    assert float(t._step(step, TensorDict({"reward": torch.zeros(1, 1)}, [1]))["intrinsic_reward"]) > 0
    t2 = CausalRewardTransform()
    t2.load_state_dict(t.state_dict())
    assert t2.once_per_episode and t2.paid.tolist() == t.paid.tolist() == [[False, False, False, False, True]]
    # the paid flag holds within the episode, for the restored transform too
    assert float(t2._step(step, TensorDict({"reward": torch.zeros(1, 1)}, [1]))["intrinsic_reward"]) == 0.0
    # a new graph keeps the flags of the nodes that persist; a reset clears them
    t2.update_graph(chain_graph())
    assert t2.paid.tolist() == [[False, False, False, False, True]]
    t2._reset(TensorDict({}, []), TensorDict({}, []))
    assert not t2.paid.any()


def test_causal_reward_specs_single_serial_parallel_compose():
    g = chain_graph()
    env = make_env("FL-4x4", seed=0).append_transform(CausalRewardTransform(g))
    check_env_specs(env)
    env = TransformedEnv(make_env("FL-4x4", seed=0), Compose(CausalRewardTransform(g), AddIntrinsicReward(scale=0.0)))
    check_env_specs(env)
    senv = TransformedEnv(SerialEnv(2, lambda: make_env("FL-4x4", seed=0)), CausalRewardTransform(g))
    check_env_specs(senv)
    senv.close()
    penv = TransformedEnv(ParallelEnv(2, _fl_env, mp_start_method="fork"), CausalRewardTransform(g))
    try:
        check_env_specs(penv)
    finally:
        penv.close()


def _fl_env():
    return make_env("FL-4x4", seed=0)


def test_causal_reward_state_dict_round_trip_and_update_graph():
    g = chain_graph()
    t = CausalRewardTransform(g, alpha=0.1)
    visit(t, torch.stack([OBS[10], OBS[10], OBS[6]]), torch.tensor([1, 1, 1]))
    t2 = CausalRewardTransform()
    t2.load_state_dict(t.state_dict())
    assert t2.counts.tolist() == t.counts.tolist() == [0, 0, 1, 2, 0]
    assert t2.graph.depth.tolist() == g.depth.tolist() and t2.alpha == 0.1
    obs, act = torch.stack([OBS[10], OBS[2]]), torch.tensor([1, 1])
    assert t2.bonus(obs, act).tolist() == t.bonus(obs, act).tolist()
    # a new graph keeps the counts of the nodes that persist (cell 10 / down), not the others
    steps = torch.stack([fl_step(14, 2), fl_step(10, 1), fl_step(9, 2)])
    adj = torch.zeros(3, 3, dtype=torch.bool)
    adj[0, 2] = adj[2, 1] = True
    g2 = CausalGraph.from_nodes(steps, steps[:, :16], steps[:, 16:].argmax(-1),
                                torch.tensor([float("inf"), .5, .4]), adj, "exact", 4)
    t.update_graph(g2)
    assert t.counts.tolist() == [0, 2, 0]  # the bonus() calls above counted nothing
    r = t.bonus(OBS[10][None], torch.tensor([1]))
    assert float(r) == pytest.approx((1 - 0.1 / 2) / math.sqrt(3))  # depth 2 of height 2, 3rd visit


def test_no_graph_no_bonus():
    env = make_env("FL-4x4", seed=0).append_transform(CausalRewardTransform())
    td = env.rollout(10)
    assert (td["next", "intrinsic_reward"] == 0).all()


def test_simhash_count_values_and_batch_equivalence():
    t = SimHashCountTransform(k=256, alpha=0.5, n_actions=4)
    obs = torch.stack([OBS[0], OBS[0], OBS[1], OBS[0], OBS[0]])
    act = torch.tensor([0, 0, 0, 1, 0])
    assert t.bonus(obs, act).tolist() == visit(t, obs, act).tolist()  # bonus() counts nothing
    t = SimHashCountTransform(k=256, alpha=0.5, n_actions=4)
    r = visit(t, obs, act)
    assert r.tolist() == pytest.approx([0.5, 0.5 / math.sqrt(2), 0.5, 0.5, 0.5 / math.sqrt(3)])
    assert t.count(OBS[[0]], torch.tensor([0])).tolist() == [3]
    check_env_specs(make_env("FL-4x4", seed=0).append_transform(SimHashCountTransform(alpha=0.5, n_actions=4)))
    env = make_env("FL-4x4", seed=0).append_transform(SimHashCountTransform(alpha=0.5, n_actions=4))
    torch.manual_seed(0)
    td = env.rollout(200, break_when_any_done=False)
    fresh = SimHashCountTransform(alpha=0.5, n_actions=4)
    plain = td.clone()
    torch.testing.assert_close(fresh(plain)["next", "intrinsic_reward"], td["next", "intrinsic_reward"])
    t2 = SimHashCountTransform(alpha=0.5, n_actions=4)
    t2.load_state_dict(fresh.state_dict())
    assert t2.bonus(obs[:1], act[:1]).tolist() == fresh.bonus(obs[:1], act[:1]).tolist()


def test_simhash_counts_exact_across_side_table_flushes():
    # a tiny side table forces many merges into the main table; every count must stay exact, and a
    # state_dict taken with codes still in the side table must carry them
    t = SimHashCountTransform(k=64, alpha=1.0, n_actions=None)
    t.side_capacity = 3
    g = torch.Generator().manual_seed(0)
    pool = torch.randn(40, 12, generator=g)
    seen: dict[int, int] = {}
    for step in range(60):
        obs = pool[torch.randint(0, 40, (int(torch.randint(1, 9, (1,), generator=g)),), generator=g)]
        fp = t.fingerprint(obs).tolist()
        expected = []
        for code in fp:
            seen[code] = seen.get(code, 0) + 1
            expected.append(1.0 / math.sqrt(seen[code]))
        assert visit(t, obs, torch.zeros(obs.shape[0], 0)).tolist() == pytest.approx(expected)
        if step == 30:
            visit(t, torch.randn(1, 12, generator=g), torch.zeros(1, 0))  # one fresh code, still in the side table
            assert t._side_keys.numel() > 0
            t2 = SimHashCountTransform(k=64, alpha=1.0, n_actions=None)
            t2.side_capacity = 3
            t2.load_state_dict(t.state_dict())
            assert torch.equal(t2.count(pool, torch.zeros(40, 0)), t.count(pool, torch.zeros(40, 0)))
            t = t2
    assert t.count(pool, torch.zeros(40, 0)).tolist() == [seen.get(c, 0) for c in t.fingerprint(pool).tolist()]
    assert bool((t.keys[1:] > t.keys[:-1]).all())  # the main table stays sorted and duplicate-free


def test_simhash_merges_similar_steps_only():
    t = SimHashCountTransform(k=256, alpha=1.0, n_actions=None)
    x = torch.randn(1, 30)
    near = x * 2.0  # SimHash is scale invariant: the same code
    far = -x
    visit(t, x, torch.zeros(1, 0))
    assert t.count(near, torch.zeros(1, 0)).tolist() == [1]
    assert t.count(far, torch.zeros(1, 0)).tolist() == [0]


def test_attention_reward_values():
    t = AttentionRewardTransform(alpha=0.1, mode="exact", n_actions=4)
    t.update_table(torch.stack([fl_step(1, 2), fl_step(5, 1)]), torch.tensor([0.8, 0.2]))
    r = visit(t, torch.stack([OBS[1], OBS[5], OBS[1], OBS[3]]), torch.tensor([2, 1, 2, 0]))
    assert r.tolist() == pytest.approx([0.08, 0.02, 0.08 / math.sqrt(2), 0.0])
    t.update_table(torch.stack([fl_step(5, 1)]), torch.tensor([0.5]))  # counts carried over
    assert float(t.bonus(OBS[[5]], torch.tensor([1]))) == pytest.approx(0.05 / math.sqrt(2))


def test_every_transform_encodes_steps_with_the_graphs_encoder():
    """A whitened, projected graph (as the stage learns on large continuous-action observations):
    the reward and the attention transforms both find a node's own raw step, because both encode
    with ``graph.encoder``, the encoder the stage fitted."""
    from vacerl_rl.causal import StepEncoder

    obs, action = torch.randn(6, 40), torch.randn(6, 2)
    mask = torch.ones(1, 6, dtype=torch.bool)
    enc, steps = StepEncoder.fit(obs[None], action[None], mask, None, encode_above=16, encode_dim=8, whiten=True)
    assert enc.proj == (40, 8, 0) and enc.whiten.shape == (2, 10)
    steps = steps[0]
    adjacency = torch.zeros(3, 3, dtype=torch.bool)
    adjacency[0, 1] = True  # node 1 causes the goal step
    graph = CausalGraph.from_nodes(steps[[5, 1, 2]], obs[[5, 1, 2]], action[[5, 1, 2]], torch.tensor([1.0, 0.5, 0.4]),
                                   adjacency, "step_cos", None, phi_sim=0.99, proj=list(enc.proj),
                                   whiten=enc.whiten, dictionary=(steps[[1, 2]], torch.tensor([0.5, 0.4])))
    assert graph.encoder.proj == enc.proj and torch.equal(graph.encoder.whiten, enc.whiten)
    torch.testing.assert_close(graph.encode(obs, action), steps)
    reward = CausalRewardTransform(graph, once_per_episode=False, episode_cap=None, scale=1.0)
    assert reward.bonus(obs[[1, 2]], action[[1, 2]]).tolist()[0] > 0  # node 1, in the tree
    attention = AttentionRewardTransform(alpha=1.0, mode="step_cos", phi_sim=0.99, n_actions=None)
    attention.update_graph(graph)
    assert attention.bonus(obs[[1, 2]], action[[1, 2]]).tolist() == pytest.approx([0.5, 0.4])


def test_cai_reward_values_and_labels():
    t = CAIRewardTransform(obs_dim=4, n_actions=2, alpha=1.0, hidden=32)
    torch.manual_seed(0)
    obs = torch.eye(4)[torch.tensor([0, 1, 2, 3] * 64)]
    act = torch.tensor([0, 1] * 128)
    act[torch.arange(256) % 4 == 3] = torch.tensor([0, 1] * 32)  # both actions in cell 3
    label = (obs[:, 3] == 1) & (act == 1)  # only action 1 in cell 3 leads to the goal
    assert float(t.bonus(obs[:1], act[:1])) == 0.0  # not fitted yet
    t.fit(obs, act, label, epochs=300, lr=1e-2, generator=torch.Generator().manual_seed(0))
    r = t.bonus(torch.eye(4), torch.tensor([1, 1, 1, 1]))
    assert float(r[3]) > 0.5 and float(r[:3].max()) < 0.1 * float(r[3])
    batch = TensorDict({"collector": {"traj_ids": torch.tensor([0, 0, 0, 1, 1, 2, 2])},
                        "next": {"success": torch.tensor([0, 0, 1, 0, 0, 0, 1], dtype=torch.bool)}}, [7])
    assert goal_reached_later(batch).tolist() == [True, True, True, False, False, True, True]


def test_rnd_bonus_added_to_reward():
    target = torch.nn.Sequential(torch.nn.Linear(16, 8))
    predictor = torch.nn.Sequential(torch.nn.Linear(16, 8))
    env = TransformedEnv(make_env("FL-4x4", seed=0),
                         Compose(RNDTransform(target, predictor, normalize_reward=False), AddIntrinsicReward(scale=0.5)))
    check_env_specs(env)
    td = env.rollout(20, break_when_any_done=False)
    env_reward = td["next", "success"].float().reshape(td["next", "reward"].shape)  # FrozenLake: 1 at the goal
    torch.testing.assert_close(td["next", "reward"], env_reward + 0.5 * td["next", "intrinsic_reward"])
    assert (td["next", "intrinsic_reward"] > 0).all()


@pytest.mark.parametrize("num_envs", [1, 4])
def test_episode_cap_bounds_every_episode_below_the_goal(num_envs):
    g = farm_graph()  # four tree nodes, each worth about r_g: the uncapped bound would be about 4
    t = CausalRewardTransform(g, alpha=0.2, once_per_episode=True, episode_cap=0.9)
    total = float(t.node_rewards().sum())
    assert total > 3.5 and t.factor == pytest.approx(0.9 / total)
    env = make_env("FL-4x4", seed=1, num_envs=num_envs).append_transform(t)
    torch.manual_seed(1)
    td = env.rollout(400, break_when_any_done=False)
    r = td["next", "intrinsic_reward"].reshape(num_envs, 400)
    done = td["next", "done"].reshape(num_envs, 400)
    worst = 0.0
    for e in range(num_envs):
        ends = done[e].nonzero().squeeze(-1).tolist()
        for a, b in zip([-1, *ends], [*ends, done.shape[1] - 1]):
            worst = max(worst, float(r[e, a + 1: b + 1].sum()))
    assert 0 < worst <= 0.9 + 1e-6
    # a small tree is not capped: the factor stays the scale
    small = CausalRewardTransform(chain_graph(), scale=0.1, once_per_episode=True, episode_cap=0.9)
    assert small.factor == 0.1
    with pytest.raises(ValueError, match="once_per_episode=True"):
        CausalRewardTransform(g, episode_cap=0.9)


def test_attention_alone_pays_alpha_times_the_score_at_every_visit():
    t = AttentionRewardTransform(alpha=0.1, mode="exact", n_actions=4, count_term=False)
    t.update_table(torch.stack([fl_step(1, 2), fl_step(5, 1)]), torch.tensor([0.8, 0.2]))
    r = visit(t, torch.stack([OBS[1], OBS[5], OBS[1], OBS[1], OBS[3]]), torch.tensor([2, 1, 2, 2, 0]))
    assert r.tolist() == pytest.approx([0.08, 0.02, 0.08, 0.08, 0.0])
    assert t.counts.tolist() == [3, 1]  # still counted
    again = AttentionRewardTransform(alpha=0.1, mode="exact", n_actions=4)
    again.load_state_dict(t.state_dict())
    assert again.count_term is False


def test_the_attention_ablation_preset_drops_the_count_term():
    from hydra import compose, initialize_config_dir

    from vacerl_rl.train import CONF_DIR

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=["experiment=ablation/mg2_attention_only"])
    assert cfg.exploration.name == "attention" and cfg.exploration.count_term is False
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        assert compose(config_name="config", overrides=["exploration=attention"]).exploration.count_term is True


def test_without_the_count_term_every_paying_visit_pays_r_causal():
    g = chain_graph()
    t = CausalRewardTransform(g, alpha=0.3, count_term=False)
    cells = [(10, 1), (10, 1), (6, 1), (10, 1)]
    obs, act = torch.stack([OBS[c] for c, _ in cells]), torch.tensor([a for _, a in cells])
    assert visit(t, obs, act).tolist() == pytest.approx([1.0, 1.0, 1 - 0.1, 1.0])
    assert t.counts.tolist() == [0, 0, 1, 3, 0]  # still counted
    env = make_env("FL-4x4", seed=0).append_transform(CausalRewardTransform(g, alpha=0.3, count_term=False))
    torch.manual_seed(0)
    td = env.rollout(300, break_when_any_done=False)
    fresh = CausalRewardTransform(g, alpha=0.3, count_term=False)
    assert torch.equal(fresh(td.clone())["next", "intrinsic_reward"], td["next", "intrinsic_reward"])


def _method_reward(m, cells):
    """The reward a method's transform gives a batch of FrozenLake (cell, action) steps, none of them done."""
    obs = torch.stack([OBS[c] for c, _ in cells])
    act = torch.tensor([a for _, a in cells])
    n = len(cells)
    td = TensorDict({"observation": obs, "action": act,
                     "next": {"reward": torch.zeros(n, 1), "done": torch.zeros(n, 1, dtype=torch.bool)}}, [n])
    return m.transform(td)["next", "reward"].squeeze(-1)


def test_vacerl_pre_tree_count_pays_every_step_until_a_tree_pays_then_hands_over():
    """exploration.pre_tree=count: before any tree, the reward is the env's plus the SimHash count
    bonus alpha / sqrt(n); a round whose tree has no node under the goal keeps it; the first tree
    that pays turns it off, for good and across a checkpoint."""
    from vacerl_rl.causal import CausalDiscoveryConfig
    from vacerl_rl.exploration import make_exploration
    from vacerl_rl.exploration.base import Round, RunContext
    from vacerl_rl.exploration.vacerl import VACERLConfig

    ctx = RunContext("vector", (16,), 4, 100, 0, torch.Generator(), CausalDiscoveryConfig(mode="exact"))
    m = make_exploration(VACERLConfig(pre_tree="count", pre_tree_alpha=0.5, once_per_episode=False,
                                      episode_cap=None, scale=1.0), ctx)

    def reward(cells):
        return _method_reward(m, cells)

    walk = [(0, 1), (4, 1), (0, 1)]
    assert reward(walk).tolist() == pytest.approx([0.5, 0.5, 0.5 / math.sqrt(2)])  # a count bonus, no tree
    root_only = CausalGraph.from_nodes(fl_step(14, 2)[None], OBS[14][None], torch.tensor([2]),
                                       torch.tensor([float("inf")]), torch.zeros(1, 1, dtype=torch.bool), "exact", 4)
    for graph, still_on in ((root_only, True), (chain_graph(), False)):
        m.rounds.run = lambda index, frames, g=graph: Round({"round": index, "frames": frames}, g)
        m.round(1, 100)
        assert m.pre_tree_on is still_on
    # the causal reward alone: (cell 2, down) is the deepest node; (cell 0, down) pays nothing any more
    r0 = 0.001 / 3
    assert reward([(2, 1), (0, 1)]).tolist() == pytest.approx([1 - 2 * r0, 0.0], abs=1e-6)
    fresh = make_exploration(VACERLConfig(pre_tree="count", pre_tree_alpha=0.5, once_per_episode=False,
                                          episode_cap=None, scale=1.0), ctx)
    fresh.load_state_dict(m.state_dict())
    assert fresh.pre_tree_on is False and fresh._pre_tree_mix.scale == 0.0
    with pytest.raises(ValueError, match="exploration.pre_tree"):
        VACERLConfig(pre_tree="rnd")


def test_vacerl_pre_tree_count_idle_pays_again_when_a_later_tree_pays_nothing():
    """exploration.pre_tree=count_idle: the count bonus hands over to a paying tree, pays again (its
    counts kept) from a round whose tree is empty, and its state survives a checkpoint."""
    from vacerl_rl.causal import CausalDiscoveryConfig
    from vacerl_rl.exploration import make_exploration
    from vacerl_rl.exploration.base import Round, RunContext
    from vacerl_rl.exploration.vacerl import VACERLConfig

    ctx = RunContext("vector", (16,), 4, 100, 0, torch.Generator(), CausalDiscoveryConfig(mode="exact"))
    cfg = VACERLConfig(pre_tree="count_idle", pre_tree_alpha=0.5, once_per_episode=False, episode_cap=None, scale=1.0)
    m = make_exploration(cfg, ctx)

    def reward(cells):
        return _method_reward(m, cells)

    root_only = CausalGraph.from_nodes(fl_step(14, 2)[None], OBS[14][None], torch.tensor([2]),
                                       torch.tensor([float("inf")]), torch.zeros(1, 1, dtype=torch.bool), "exact", 4)
    assert reward([(0, 1)]).tolist() == pytest.approx([0.5])  # first visit of (cell 0, down)
    states = []
    for index, (graph, on) in enumerate(((chain_graph(), False), (root_only, True), (root_only, True),
                                         (chain_graph(), False), (root_only, True))):
        m.rounds.run = lambda index, frames, g=graph: Round({"round": index, "frames": frames}, g)
        m.round(index, 100)
        assert m.pre_tree_on is on and m._pre_tree_mix.scale == (1.0 if on else 0.0)
        if index == 0:  # the causal reward alone: (cell 0, down) pays nothing, yet it is counted
            assert reward([(0, 1)]).tolist() == pytest.approx([0.0], abs=1e-6)
        states.append(m.state_dict())
    # on again with the counts it kept while off: (cell 0, down) is at its third visit
    assert reward([(0, 1)]).tolist() == pytest.approx([0.5 / math.sqrt(3)])
    for state in states[2:4]:
        fresh = make_exploration(cfg, ctx)
        fresh.load_state_dict(state)
        assert fresh.pre_tree_on is state["pre_tree_on"]
        assert fresh._pre_tree_mix.scale == (1.0 if state["pre_tree_on"] else 0.0)
    once = make_exploration(VACERLConfig(pre_tree="count", once_per_episode=False, episode_cap=None, scale=1.0), ctx)
    for graph in (chain_graph(), root_only):  # pre_tree=count: handed over for good
        once.rounds.run = lambda index, frames, g=graph: Round({"round": index, "frames": frames}, g)
        once.round(0, 100)
    assert once.pre_tree_on is False
