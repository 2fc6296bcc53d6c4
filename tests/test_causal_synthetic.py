"""Causal discovery on synthetic episodes of known structure.

The chain and fork recovery at the paper's schedule is not reached with the paper's score: Phase 1's
attention does not single out the causal steps among 30 irrelevant kinds (docs/design.md, "Phase 1").
Those tests are strict xfails, so they start failing, as a signal to flip them, the day the paper's
stage recovers them; the default stage recovers both, at their true depths (a slow test).
"""

from __future__ import annotations

import pytest
import torch

from vacerl_rl.causal import CausalDiscovery, CausalDiscoveryConfig
from vacerl_rl.testing import synthetic_episodes

A, B, C, G, X = (1, 0), (5, 1), (9, 2), (15, 3), (6, 0)


def _labels(graph):
    return list(zip(graph.obs.argmax(-1).tolist(), graph.actions.tolist()))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_tv_step_never_becomes_a_node(seed):
    eps = synthetic_episodes([[A], [B], [C]], G, 40, noisy_tv=True, seed=seed)
    tv = eps["action"] == 3
    assert int((tv & eps["mask"]).sum()) >= 40  # the TV is watched in every episode
    cd = CausalDiscovery(CausalDiscoveryConfig(M=8, T=1, F_s=50, Q_s=50, tf_epochs=5), n_actions=4, seed=seed)
    cd(eps)
    assert 3 not in cd.graph.actions.tolist()[1:]  # no "watch TV" node
    assert cd.graph.num_nodes == 8
    # ranked by the paper's attention and without the support rule, the TV frames (unique noise)
    # would crowd the top-M
    cd0 = CausalDiscovery(CausalDiscoveryConfig(M=8, T=1, F_s=50, Q_s=50, tf_epochs=5, min_support=1,
                                                score="attention"), n_actions=4, seed=seed)
    cd0(eps)
    assert 3 in cd0.graph.actions.tolist()[1:]


@pytest.mark.parametrize("score,failures", [("attention", 0), ("support_contrast", 50)])
def test_frequent_distractor_enters_the_tree_in_at_most_3_of_10_seeds(score, failures):
    """A distractor in 90% of the episodes, failures included, at random positions (T 2, F_s = Q_s =
    300, 50 successes, M 8, Phase 3's default rules), over 10 seeds: it entered the tree once ranked
    by attention and never ranked by support_contrast (before Phase 3's rules, 8 times of 10;
    docs/design.md, "Phase 3"). The bound is the structure benchmark's target."""
    in_tree = 0
    for seed in range(10):
        eps = synthetic_episodes([[A], [B], [C]], G, 50, distractor=X, distractor_prob=0.9, seed=seed,
                                 n_failures=failures)
        cd = CausalDiscovery(CausalDiscoveryConfig(M=8, T=2, F_s=300, Q_s=300, score=score), n_actions=4, seed=seed)
        cd(eps)
        lab = _labels(cd.graph)
        in_tree += X in lab and int(cd.graph.depth[lab.index(X)]) >= 0
    assert in_tree <= 3


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the paper's attention score does not put every causal step in the top-M")
@pytest.mark.parametrize("structure", [[[A], [B], [C]], [[A, B], [C]]], ids=["chain", "fork"])
def test_paper_schedule_recovers_the_structure(structure):
    for seed in range(3):
        eps = synthetic_episodes(structure, G, 50, seed=seed)
        cd = CausalDiscovery(CausalDiscoveryConfig(M=8, score="attention"), n_actions=4, seed=seed)
        cd(eps)
        g = cd.graph
        lab = _labels(g)
        assert {A, B, C} <= set(lab)
        idx = {s: lab.index(s) for s in (A, B, C)}
        assert bool(g.adjacency[0, idx[C]])  # C -> goal
        if structure[0] == [A]:
            assert bool(g.adjacency[idx[C], idx[B]]) and bool(g.adjacency[idx[B], idx[A]])
            assert int(g.depth[idx[C]]) == 1 and int(g.depth[idx[B]]) > 1 and int(g.depth[idx[A]]) > 1
        else:
            assert bool(g.adjacency[idx[C], idx[A]]) and bool(g.adjacency[idx[C], idx[B]])


@pytest.mark.slow
@pytest.mark.parametrize("structure", [[[A], [B], [C]], [[A, B], [C]]], ids=["chain", "fork"])
def test_default_stage_recovers_the_structure_at_its_true_depths(structure):
    """The default stage (support_contrast, Phase 3's precedence, support-order, contrast and explain-away rules,
    shortcuts reduced) at the paper's schedule, with failed episodes beside the successes, over 3
    seeds: every causal step is a node, C causes the goal at depth 1, and every causal step sits at
    its true depth (chain A → B → C: 3, 2, 1; fork A, B → C: 2, 2, 1)."""
    at_depth = 0
    for seed in range(3):
        eps = synthetic_episodes(structure, G, 50, seed=seed, n_failures=50)
        cd = CausalDiscovery(CausalDiscoveryConfig(M=8), n_actions=4, seed=seed)
        cd(eps)
        g = cd.graph
        lab = _labels(g)
        assert {A, B, C} <= set(lab), seed
        idx = {s: lab.index(s) for s in (A, B, C)}
        assert bool(g.adjacency[0, idx[C]]) and int(g.depth[idx[C]]) == 1, seed  # C -> goal
        want = {A: 3, B: 2, C: 1} if structure[0] == [A] else {A: 2, B: 2, C: 1}
        at_depth += sum(int(g.depth[idx[s]]) == d for s, d in want.items())
    assert at_depth == 9


@pytest.mark.slow
@pytest.mark.parametrize("structure", [[[A], [B], [C]], [[A, B], [C]]], ids=["chain", "fork"])
def test_phase2_recovers_every_true_edge_when_every_step_is_a_node(structure):
    """Phase 2 alone at the paper's schedule: with M above the 34 distinct steps, A, B and C are
    nodes whatever Phase 1 ranks, and the learned graph holds every true edge with C at depth 1
    (``python experiments/synthetic_chain.py --M 40 --T 10 --seeds 0 1 2 [--structure fork]``).
    It also holds spurious ones: 17-25 irrelevant steps became parents of the goal, and on the
    chain's seed 1 B did too (B at depth 1), so the depths of A and B are not asserted."""
    for seed in range(3):
        eps = synthetic_episodes(structure, G, 50, seed=seed)
        with pytest.warns(UserWarning, match="Only 33 distinct crucial steps"):
            cd = CausalDiscovery(CausalDiscoveryConfig(M=40, T=10, F_s=600, Q_s=600, attention_source="decoder",
                                                       score="attention"), n_actions=4, seed=seed)
            cd(eps)
        g = cd.graph
        lab = _labels(g)
        idx = {s: lab.index(s) for s in (A, B, C)}
        true_edges = [(C, G)] + ([(B, C), (A, B)] if structure[0] == [A] else [(A, C), (B, C)])
        for cause, effect in true_edges:
            e = 0 if effect == G else idx[effect]
            assert bool(g.adjacency[e, idx[cause]]), (seed, cause, effect)
        assert int(g.depth[idx[C]]) == 1


def test_recurring_steps_are_nodes_and_one_off_steps_are_not():
    """Exact rule of the support filter: a step in a single episode is not a node when others recur."""
    obs = torch.eye(8)
    seq = [[0, 1, 7], [0, 1, 7], [2, 1, 7], [0, 3, 7]]  # step 2 and 3 occur once, 0 and 1 recur
    from tensordict import TensorDict

    o = obs[torch.tensor(seq)]
    eps = TensorDict({"observation": o, "action": torch.zeros(4, 3, dtype=torch.long),
                      "mask": torch.ones(4, 3, dtype=torch.bool)}, [4, 3])
    with pytest.warns(UserWarning, match="Only 2 distinct crucial steps"):
        cd = CausalDiscovery(CausalDiscoveryConfig(M=6, T=1, F_s=5, Q_s=5, tf_epochs=1), n_actions=1)
        cd(eps)
    assert sorted(cd.graph.obs.argmax(-1).tolist()[1:]) == [0, 1]


def test_large_observations_are_encoded_and_matched_from_raw():
    """MiniHack-sized observations (2,000 values) are encoded by a fixed projection; the graph
    carries it, so raw steps map to the nodes the stage assigned them to."""
    from tensordict import TensorDict

    from vacerl_rl.transforms import CausalRewardTransform

    g = torch.Generator().manual_seed(0)
    vocab = torch.rand(12, 2000, generator=g)
    idx = torch.randint(0, 12, (20, 15), generator=g)
    eps = TensorDict({"observation": vocab[idx], "action": torch.randint(0, 3, (20, 15), generator=g),
                      "mask": torch.ones(20, 15, dtype=torch.bool)}, [20, 15])
    cd = CausalDiscovery(CausalDiscoveryConfig(M=6, mode="obs_cos", phi_sim=0.99, T=1, F_s=10, Q_s=10,
                                               tf_epochs=2), n_actions=3)
    cd(eps)
    graph = cd.graph
    assert graph.proj_spec == [2000, 128, 0] and graph.steps.shape[-1] == 128 + 3
    node = eps["causal", "node"].clone()
    node[:, -1] = -1  # the last step of each episode is the root by definition, not by match
    mapped = node >= 0
    raw = graph.match(graph.encode(eps["observation"][mapped], eps["action"][mapped]))
    assert torch.equal(raw, node[mapped])
    # and the reward transform, fed raw observations, rewards exactly the tree nodes
    t = CausalRewardTransform(graph)
    bonus = t.bonus(eps["observation"][mapped], eps["action"][mapped])
    in_tree = graph.depth[node[mapped]] >= 1
    assert bool((bonus[in_tree] > 0).all()) and bool((bonus[~in_tree] == 0).all())
    assert _json_roundtrip(graph).proj_spec == graph.proj_spec


def _json_roundtrip(graph):
    from vacerl_rl.causal import CausalGraph

    return CausalGraph.from_json(graph.to_json())


def _steps_of(graph, steps):
    from vacerl_rl.causal import step_vectors

    obs = torch.eye(16)[torch.tensor([s[0] for s in steps])]
    return graph.match(step_vectors(obs, torch.tensor([s[1] for s in steps]), 4))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_support_contrast_ranks_the_causal_steps_above_a_frequent_distractor(seed):
    """A, B, C in every success; a distractor X in 90% of all episodes, failures included. With no
    slack (M = causal steps + root), support_contrast's nodes are exactly the causal steps."""
    A, B, C, X, G = (1, 0), (5, 1), (9, 2), (3, 1), (15, 3)
    eps = synthetic_episodes([[A], [B], [C]], G, 30, distractor=X, distractor_prob=0.9, n_failures=30, seed=seed)
    cd = CausalDiscovery(CausalDiscoveryConfig(M=4, T=1, F_s=5, Q_s=5, tf_epochs=2, score="support_contrast"),
                         n_actions=4, seed=seed)
    out = cd(eps)
    assert out.get_non_tensor(("causal", "info"))["score"] == "support_contrast"
    assert (_steps_of(cd.graph, [A, B, C]) > 0).all() and int(_steps_of(cd.graph, [X])[0]) == -1
    # the failed episodes are not discovery input: their steps map to nodes, none to the root
    failed = out[30:]
    assert not (failed["causal", "node"] == 0).any() and (failed["causal", "node"] > 0).any()


def test_a_contrast_score_without_failures_falls_back_to_support(caplog):
    A, B, G = (1, 0), (5, 1), (15, 3)
    eps = synthetic_episodes([[A], [B]], G, 10, seed=0)
    cd = CausalDiscovery(CausalDiscoveryConfig(M=3, T=1, F_s=5, Q_s=5, tf_epochs=2, score="contrast"), n_actions=4)
    with caplog.at_level("INFO", logger="vacerl_rl.causal"):
        info = cd(eps).get_non_tensor(("causal", "info"))
    assert info["score"] == "support" and any("ranking by support" in m for m in caplog.messages)
    with pytest.raises(ValueError, match="success=False"):
        eps2 = eps.clone()
        eps2["success"] = torch.zeros(eps.shape, dtype=torch.bool)
        cd(eps2)
