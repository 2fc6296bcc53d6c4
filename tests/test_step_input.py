"""``causal.step_input="delta"``: steps as what the action changed, from the buffer to the reward."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector

from vacerl_rl.causal import CausalDiscovery, CausalDiscoveryConfig, CausalGraph
from vacerl_rl.data import SuccessBuffer
from vacerl_rl.envs import make_env
from vacerl_rl.testing.scripted import FROZENLAKE_4X4_SOLUTION
from vacerl_rl.transforms import AddIntrinsicReward, CausalRewardTransform

#: toy task: P cells, then "carries the key", "door open", "at the goal"
P, KEY, DOOR, GOAL = 6, 6, 7, 8
MOVE, PICKUP, TOGGLE = 0, 1, 2


def _key_door_episodes(n_success: int, n_failure: int, seed: int = 0) -> TensorDict:
    """Successes: walk, pick the key up in a random cell, walk to the last cell, open the door,
    step through it. Failures: the same walks without the key (the door stays shut) and no goal."""
    g = torch.Generator().manual_seed(seed)
    eps = []
    for e in range(n_success + n_failure):
        success = e < n_success
        o = torch.zeros(GOAL + 1)
        pos = int(torch.randint(P - 1, (), generator=g))
        o[pos] = 1
        obs, act = [o.clone()], []

        def do(a, change):
            nonlocal o
            o = o.clone()
            change(o)
            act.append(a)
            obs.append(o.clone())

        def move_to(q):
            nonlocal pos
            while pos != q:
                new = pos + (1 if q > pos else -1)
                do(MOVE, lambda v, a=pos, b=new: (v.__setitem__(a, 0), v.__setitem__(b, 1)))
                pos = new

        move_to(int(torch.randint(P - 1, (), generator=g)))
        if success:
            do(PICKUP, lambda v: v.__setitem__(KEY, 1))
        move_to(P - 1)
        do(TOGGLE, (lambda v: v.__setitem__(DOOR, 1)) if success else (lambda v: None))
        if success:
            do(MOVE, lambda v: (v.__setitem__(P - 1, 0), v.__setitem__(GOAL, 1)))
        eps.append((torch.stack(obs), torch.tensor(act)))
    L = max(len(a) for _, a in eps)
    out = TensorDict({"observation": torch.zeros(len(eps), L, GOAL + 1), "action": torch.zeros(len(eps), L, dtype=torch.long),
                      "next": {"observation": torch.zeros(len(eps), L, GOAL + 1)},
                      "mask": torch.zeros(len(eps), L, dtype=torch.bool),
                      "success": (torch.arange(len(eps)) < n_success)[:, None].expand(len(eps), L).clone()},
                     batch_size=[len(eps), L])
    for e, (o, a) in enumerate(eps):
        n = a.shape[0]
        out["observation"][e, :n], out["next", "observation"][e, :n] = o[:-1], o[1:]
        out["action"][e, :n], out["mask"][e, :n] = a, True
    return out


def _stage(step_input: str) -> CausalDiscovery:
    cfg = CausalDiscoveryConfig(M=6, mode="exact", T=5, F_s=300, Q_s=300, tf_epochs=2, step_input=step_input)
    return CausalDiscovery(cfg, n_actions=3, seed=0)


def _nodes_with(graph: CausalGraph, action: int) -> list[int]:
    return [i for i in range(1, graph.num_nodes) if int(graph.actions[i]) == action]


def _ancestors(graph: CausalGraph, i: int) -> set:
    out, frontier = set(), {i}
    while frontier:
        frontier = {c for c, e in graph.tree_edges() if e in frontier} - out
        out |= frontier
    return out


def test_delta_steps_make_one_node_of_an_act_seen_from_many_cells_and_chain_it():
    eps = _key_door_episodes(30, 30)
    cd = _stage("delta")
    cd(eps.clone())
    g = cd.graph
    assert g.step_input == "delta"
    pickup, toggle = _nodes_with(g, PICKUP), _nodes_with(g, TOGGLE)
    assert len(pickup) == 1 and len(toggle) == 1  # one node each, wherever the key was picked up
    n_obs = GOAL + 1
    assert g.raw_steps()[pickup[0], :n_obs].tolist() == torch.eye(n_obs)[KEY].tolist()
    # the door opens the way to the goal; the key (through the last move to the door) opens the door
    assert int(g.depth[toggle[0]]) == 1 and pickup[0] in _ancestors(g, toggle[0])
    # the node's obs is the view it was first taken in: a cell one-hot without the key yet
    view = g.obs[pickup[0]]
    assert float(view[:P].sum()) == 1 and float(view[KEY]) == 0

    # the same episodes as views: the pickup in each cell is another step, in a fifth of the
    # successes each, and none is a cause of the door
    cd_obs = _stage("observation")
    cd_obs(eps.clone())
    go = cd_obs.graph
    assert go.step_input == "observation"
    assert not set(_nodes_with(go, PICKUP)) & _ancestors(go, _nodes_with(go, TOGGLE)[0])


def test_delta_stage_needs_the_next_observation_and_a_valid_step_input():
    eps = _key_door_episodes(4, 0)
    del eps["next"]
    with pytest.raises(KeyError, match=r"\('next', 'observation'\)"):
        _stage("delta")(eps)
    with pytest.raises(ValueError, match="causal.step_input='pixels' is not valid; valid: observation, delta"):
        CausalDiscoveryConfig(step_input="pixels")


def test_delta_graph_roundtrips_and_encode_needs_next_obs():
    g = CausalGraph.from_nodes(torch.eye(3), torch.eye(3)[:, :2], torch.tensor([0, 1, 0]), torch.tensor([float("inf"), .5, .2]),
                               torch.zeros(3, 3, dtype=torch.bool), "exact", 1, attention_order=False, step_input="delta")
    assert CausalGraph.from_dict(g.to_dict()).step_input == "delta"
    assert CausalGraph.from_dict({k: v for k, v in g.to_dict().items() if k != "step_input"}).step_input == "observation"
    with pytest.raises(ValueError, match="pass next_obs"):
        g.encode(torch.zeros(2, 2), torch.zeros(2, dtype=torch.long))
    torch.testing.assert_close(g.encode(torch.zeros(1, 2), torch.zeros(1, dtype=torch.long), torch.ones(1, 2)),
                               torch.ones(1, 3))


def _fl_delta_graph() -> CausalGraph:
    """FL-4x4: the root is the goal step (RIGHT 14 -> 15), node 1 RIGHT 8 -> 9, node 2 DOWN 0 -> 4."""
    e = torch.eye(16)
    delta = torch.stack([e[15] - e[14], e[9] - e[8], e[4] - e[0]])
    actions = torch.tensor([2, 2, 1])
    steps = torch.cat([delta, torch.eye(4)[actions]], -1)
    adj = torch.tensor([[0, 1, 0], [0, 0, 1], [0, 0, 0]], dtype=torch.bool)  # 2 -> 1 -> root
    return CausalGraph.from_nodes(steps, e[[14, 8, 0]], actions, torch.tensor([float("inf"), .5, .4]), adj, "exact", 4,
                                  attention_order=False, step_input="delta")


def _solution_policy():
    plan = iter(list(FROZENLAKE_4X4_SOLUTION) * 4)
    return TensorDictModule(lambda o: torch.tensor(next(plan)), in_keys=["observation"], out_keys=["action"])


@pytest.mark.parametrize("once", [False, True])
def test_delta_reward_pays_the_act_in_env_step_and_forward_alike(once):
    # 0 -DOWN-> 4 -DOWN-> 8 -RIGHT-> 9 -RIGHT-> 10 -DOWN-> 14 -RIGHT-> 15 (goal), twice
    t = CausalRewardTransform(_fl_delta_graph(), once_per_episode=once)
    env = make_env("FL-4x4", seed=0).append_transform(t)
    td = env.rollout(12, _solution_policy(), break_when_any_done=False)
    paid = td["next", "intrinsic_reward"].squeeze(-1)
    r1, r2 = CausalRewardTransform.expected(1, 2, 1), CausalRewardTransform.expected(2, 2, 1)
    first = [r2, 0, r1, 0, 0, 0]
    second = [CausalRewardTransform.expected(2, 2, 2), 0, CausalRewardTransform.expected(1, 2, 2), 0, 0, 0]
    torch.testing.assert_close(paid, torch.tensor(first + second))
    assert t.counts.tolist() == [2, 2, 2]  # the root (the goal step) is counted, never paid

    batch = CausalRewardTransform(_fl_delta_graph(), once_per_episode=once)
    out = batch(td.exclude(("next", "intrinsic_reward")).unsqueeze(0))  # [B=1, T] as a collector gives it
    torch.testing.assert_close(out["next", "intrinsic_reward"].reshape(-1), paid)
    # the same graph read as views pays nothing: no view equals a difference of two cells
    as_views = _fl_delta_graph()
    as_views.step_input = "observation"
    flat = CausalRewardTransform(as_views, once_per_episode=once)
    assert float(flat(td.exclude(("next", "intrinsic_reward")).unsqueeze(0))["next", "intrinsic_reward"].abs().sum()) == 0
    # and with the mixer in the env, the reward carries the bonus
    env2 = make_env("FL-4x4", seed=0).append_transform(CausalRewardTransform(_fl_delta_graph(), once_per_episode=once))
    env2.append_transform(AddIntrinsicReward())
    r = env2.rollout(12, _solution_policy(), break_when_any_done=False)["next", "reward"].squeeze(-1)
    torch.testing.assert_close(r, paid + td["next", "reward"].squeeze(-1))


def test_buffer_keeps_the_next_observation_of_every_step():
    buf = SuccessBuffer(capacity=100, max_len=100, keys=("observation", "action", ("next", "observation")))
    torch.manual_seed(0)
    col = Collector(make_env("FL-4x4", seed=0), None, frames_per_batch=64, total_frames=4000)
    col.set_seed(0)
    for batch in col:  # 64-frame batches: episodes span two batches
        buf.extend_from_batch(batch)
    col.shutdown()
    eps = buf.episodes()
    assert len(buf) > 0
    for e in range(eps.batch_size[0]):
        n = int(eps["length"][e, 0])
        torch.testing.assert_close(eps["next", "observation"][e, : n - 1], eps["observation"][e, 1:n])
        assert int(eps["next", "observation"][e, n - 1].argmax()) == 15  # the goal cell, after the last step


def test_attention_reward_matches_a_delta_graphs_dictionary_on_differences():
    from vacerl_rl.transforms import AttentionRewardTransform

    g = _fl_delta_graph()
    e = torch.eye(16)
    steps = torch.cat([(e[9] - e[8])[None], torch.eye(4)[[2]]], -1)  # RIGHT from cell 8 to cell 9
    g = CausalGraph.from_nodes(g.steps, g.obs, g.actions, g.scores, g.adjacency, "exact", 4, attention_order=False,
                               dictionary=(steps, torch.tensor([0.5])), step_input="delta")
    t = AttentionRewardTransform(alpha=1.0, mode="exact", n_actions=4)
    t.update_graph(g)
    assert t.step_input == "delta"
    env = make_env("FL-4x4", seed=0).append_transform(t)
    paid = env.rollout(6, _solution_policy(), break_when_any_done=False)["next", "intrinsic_reward"].squeeze(-1)
    assert paid.tolist() == [0, 0, 0.5, 0, 0, 0]  # the third step, 8 -> 9, and no other
    again = AttentionRewardTransform(alpha=1.0, mode="exact", n_actions=4)
    again.load_state_dict(t.state_dict())
    assert again.step_input == "delta"
