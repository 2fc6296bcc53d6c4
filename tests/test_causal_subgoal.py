"""CausalSubgoalSampler: Eq. 7's 1/d draws over the tree, the goal-space projection, the uniform share."""

import math

import pytest
import torch
from tensordict import TensorDict

from vacerl_rl.causal import CausalGraph
from vacerl_rl.transforms import CausalSubgoalSampler


def tree_graph() -> CausalGraph:
    """root <- 1 <- 2 <- 3, root <- 4; node 5 outside the tree. Node k's observation puts k at
    coordinates 2..4 (the goal space), after two other coordinates."""
    K = 6
    obs = torch.zeros(K, 5)
    obs[:, 2:] = torch.arange(K, dtype=torch.float32)[:, None]
    steps = torch.cat([obs, torch.zeros(K, 2)], -1)
    adj = torch.zeros(K, K, dtype=torch.bool)
    adj[0, 1] = adj[1, 2] = adj[2, 3] = adj[0, 4] = True
    scores = torch.tensor([float("inf"), .5, .4, .3, .2, .1])
    return CausalGraph.from_nodes(steps, obs, torch.zeros(K, 2), scores, adj, "step_cos", None, attention_order=False)


def test_draws_follow_one_over_depth():
    g = tree_graph()
    assert g.depth.tolist() == [0, 1, 2, 3, 1, -1]
    s = CausalSubgoalSampler(g, goal_index=[2, 3, 4], low=-1.0, high=1.0, fraction=1.0, seed=0)
    w = torch.tensor([0, 1, 1 / 2, 1 / 3, 1, 0])
    torch.testing.assert_close(s.node_probs(), w / w.sum())
    n = 30000
    draws = s.sample(n)
    node = draws[:, 0].round().long()
    assert torch.equal(draws, s.subgoals()[node])  # every draw is a node's goal coordinates
    counts = torch.bincount(node, minlength=6).float()
    expected = n * w / w.sum()
    chi2 = float((((counts - expected) ** 2)[1:5] / expected[1:5]).sum())
    assert counts[0] == 0 and counts[5] == 0
    assert chi2 < 16.3  # chi-square, 3 degrees of freedom, p = 0.001


def test_fraction_splits_random_subgoals_between_the_tree_and_the_box():
    s = CausalSubgoalSampler(tree_graph(), goal_index=[2, 3, 4], low=[10.0, 10.0, 10.0], high=[11.0, 11.0, 11.0],
                             fraction=0.7, seed=1)
    draws = s.random_subgoal(20000)
    from_box = (draws >= 10.0).all(-1)
    share = 1 - float(from_box.float().mean())
    assert abs(share - 0.7) < 4 * math.sqrt(0.7 * 0.3 / 20000)
    assert ((draws[from_box] >= 10.0) & (draws[from_box] <= 11.0)).all()
    # as a transform: one draw per row
    td = s(TensorDict({}, batch_size=[4, 3]))
    assert td["causal_subgoal"].shape == (4, 3, 3)


def test_no_tree_draws_uniformly_and_state_round_trip():
    s = CausalSubgoalSampler(goal_index=[0, 1], low=0.0, high=1.0, fraction=1.0)
    u = s.random_subgoal(100)
    assert u.shape == (100, 2) and ((u >= 0) & (u <= 1)).all()
    s.update_graph(tree_graph())
    s2 = CausalSubgoalSampler(goal_index=[0, 1], low=0.0, high=1.0)
    s2.load_state_dict(s.state_dict())
    assert torch.equal(s2.sample(50), s.sample(50))
    with pytest.raises(ValueError, match="fraction=1.5"):
        CausalSubgoalSampler(goal_index=[0], low=0.0, high=1.0, fraction=1.5)
