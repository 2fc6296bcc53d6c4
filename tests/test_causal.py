import warnings

import pytest
import torch
from tensordict import TensorDict

from vacerl_rl.causal import (
    CausalDiscovery,
    CausalDiscoveryConfig,
    CausalGraph,
    SCMLearner,
    build_samples,
    causal_tree,
    edges_from_eta,
    greedy_group,
    match,
    step_vectors,
)
from vacerl_rl.causal.scm import failure_samples, failure_weight
from vacerl_rl.causal.tree import (
    Phase3Config,
    TreeEvidence,
    allowed_edges,
    alternative_causes,
    explained_away,
    follow_excess,
    low_contrast_parents,
    precedence,
    precedence_z,
)
from vacerl_rl.testing import synthetic_episodes

A, B, C, G = (1, 0), (5, 1), (9, 2), (15, 3)
TINY = dict(T=1, F_s=5, Q_s=5, tf_epochs=1)


def test_step_vectors_one_hot_action():
    v = step_vectors(torch.eye(3)[[0, 2]], torch.tensor([1, 0]), 2)
    assert v.tolist() == [[1, 0, 0, 0, 1], [0, 0, 1, 1, 0]]


def test_match_modes_and_ties():
    nodes = torch.tensor([[1.0, 0, 0, 1, 0], [1.0, 0.05, 0, 1, 0], [0, 1.0, 0, 0, 1]])
    steps = torch.tensor([[1.0, 0, 0, 1, 0], [1.0, 0.02, 0, 1, 0], [1.0, 0, 0, 0, 1], [0, 0, 1.0, 1, 0]])
    assert match(steps, nodes, "exact", 0.9, 2).tolist() == [0, -1, -1, -1]
    # same action and cos(o, o') > 0.9: the first (highest-score) similar node wins
    assert match(steps, nodes, "obs_cos", 0.9, 2).tolist() == [0, 0, -1, -1]
    assert match(steps, nodes, "step_cos", 0.95, None).tolist() == [0, 0, -1, -1]
    with pytest.raises(ValueError, match="Unknown similarity mode 'fuzzy'"):
        match(steps, nodes, "fuzzy", 0.9, 2)


def test_near_duplicates_collapse_into_one_node():
    g = torch.Generator().manual_seed(0)
    base = torch.randn(3, 6, generator=g)
    cands = torch.cat([base[0] + 0.01 * torch.randn(4, 6, generator=g), base[1:2], base[0:1] * 1.02, base[2:3]])
    kept = greedy_group(cands, 10, "step_cos", 0.9, None)
    assert kept.tolist() == [0, 4, 6]


def test_edges_eq4():
    eta = torch.tensor([[0.0, 2.0, 1.0], [0.5, 0.0, -1.0], [1.5, 3.0, 0.0]])
    e = edges_from_eta(eta, 0.7)
    # e_ij iff eta_ij > eta_ji and sigmoid(eta_ij) > 0.7 (logit 0.847)
    assert e.int().tolist() == [[0, 1, 0], [0, 0, 0], [1, 1, 0]]


def test_tree_depths_attention_order_and_cycles():
    A_ = torch.zeros(5, 5, dtype=torch.bool)
    A_[0, 1] = True  # 1 -> root
    A_[1, 2] = True  # 2 -> 1
    A_[2, 3] = True  # 3 -> 2
    A_[3, 1] = True  # 1 -> 3 : a cycle
    A_[1, 4] = True  # 4 -> 1 but score(4) < score(1)
    scores = torch.tensor([float("inf"), 0.5, 0.6, 0.9, 0.1])
    assert causal_tree(A_, scores).tolist() == [0, 1, 2, 3, -1]
    assert causal_tree(A_, scores, attention_order=False).tolist() == [0, 1, 2, 3, 2]


def test_build_samples_latest_earlier_occurrence_and_merge():
    # episode: n2(v=a) n1 n2(v=b) n0 ; vectors differ for the two n2 occurrences
    steps = torch.tensor([[[1.0, 0], [0, 1.0], [2.0, 0], [3.0, 3.0]]] * 2)
    node = torch.tensor([[2, 1, 2, 0]] * 2)
    s = build_samples(steps, node, 3)
    assert len(s) == 3 and s.count.tolist() == [2.0, 2.0, 2.0]
    by_target = {int(t): s.slot_id[k] for k, t in enumerate(s.target_node)}
    vec = s.vectors
    # target node 0 (the goal): latest n2 is the second one (2, 0); n1 present
    assert vec[by_target[0][2]].tolist() == [2.0, 0.0] and by_target[0][1] >= 0 and by_target[0][0] == -1
    assert vec[by_target[1][2]].tolist() == [1.0, 0.0] and by_target[1][1] == -1


def test_scm_recovers_chain_on_clean_sequences():
    steps = torch.eye(3)[torch.tensor([[2, 1, 0]] * 10)]
    node = torch.tensor([[2, 1, 0]] * 10)
    torch.manual_seed(0)
    learner = SCMLearner(3, 3, H=20, generator=torch.Generator().manual_seed(0))
    learner.fit(build_samples(steps, node, 3), T=10, F_s=200, Q_s=200)
    sig = torch.sigmoid(learner.eta)
    assert sig[0, 1] > 0.8  # B causes the goal
    assert sig[0, 1] > sig[0, 2]  # B, not A, is the goal's direct parent
    e = edges_from_eta(learner.eta, 0.7)
    assert bool(e[0, 1]) and not bool(e[1, 0]) and not bool(e[0, 2])


@pytest.mark.parametrize("seed", [0, 1])
def test_scm_empty_parents_marginal_keeps_the_chains_first_edge(seed):
    # A -> B -> goal: B's samples see A alone. With the learned prediction for an empty input,
    # "no parent visible" comes to mean B (nothing else lacks parents), so A -> B earns nothing;
    # predicting the marginal there makes A the evidence for B.
    steps = torch.eye(3)[torch.tensor([[2, 1, 0]] * 10)]
    node = torch.tensor([[2, 1, 0]] * 10)
    sig = {}
    for empty in ("marginal", "learned"):
        torch.manual_seed(seed)
        learner = SCMLearner(3, 3, H=20, generator=torch.Generator().manual_seed(seed), empty_parents=empty)
        learner.fit(build_samples(steps, node, 3), T=10, F_s=200, Q_s=200)
        sig[empty] = torch.sigmoid(learner.eta)
    assert sig["marginal"][1, 2] > 0.8 and sig["learned"][1, 2] < 0.5  # A causes B
    assert sig["marginal"][0, 1] > 0.8 and sig["marginal"][0, 1] > sig["marginal"][0, 2]  # B, not A, the goal's parent
    e = edges_from_eta(torch.logit(sig["marginal"]), 0.7)
    assert e.nonzero().tolist() == [[0, 1], [1, 2]]
    with pytest.raises(ValueError, match="empty_parents 'zero'.*marginal, learned"):
        SCMLearner(3, 3, empty_parents="zero")
    with pytest.raises(ValueError, match="causal.empty_parents='zero' is not valid; valid: marginal, learned"):
        CausalDiscoveryConfig(empty_parents="zero")



def _long_successes(seed: int, E: int = 20, L: int = 120, fillers: int = 8):
    """Each success: A (one of two values) first, ``L - 2`` steps of filler nodes of random value,
    then the goal step, whose value follows A's: the goal is one sample in ``L - 1``."""
    g = torch.Generator().manual_seed(seed)
    steps, node = torch.zeros(E, L, 4 + fillers), torch.full((E, L), -1)
    for e in range(E):
        k = int(torch.randint(2, (1,), generator=g))
        steps[e, 0, k], node[e, 0] = 1.0, 1
        f = torch.randint(fillers, (L - 2,), generator=g)
        steps[e, torch.arange(1, L - 1), 4 + f] = 1.0 + torch.rand(L - 2, generator=g)
        node[e, 1:L - 1] = 2 + f
        steps[e, L - 1, 2 + k], node[e, L - 1] = 1.0, 0
    return steps, node, 2 + fillers


def test_stratified_batches_draw_every_target_node_alike():
    steps, node, M = _long_successes(0)
    s = build_samples(steps, node, M)
    for stratify in ("structural", "both"):
        learner = SCMLearner(M, steps.shape[-1], struct_batch_size=40, generator=torch.Generator().manual_seed(0),
                             stratify=stratify)
        idx, w = learner._draw(s, 40, True)  # A is first in every episode, never a target: 9 nodes, 4 each
        assert torch.bincount(s.target_node[idx], minlength=M).tolist() == [4, 0] + [4] * (M - 2)
        assert torch.equal(w, torch.ones(36))
        small = build_samples(steps[:1, :6], node[:1, :6], M)  # fewer samples than a batch: all, each node to one
        idx, w = learner._draw(small, 40, True)
        assert idx.tolist() == list(range(len(small)))
        per_node = torch.zeros(M).index_add_(0, small.target_node, w)
        assert torch.allclose(per_node[per_node > 0], torch.ones(int((per_node > 0).sum())))
    # "none" draws by count over all samples, from the same stream as a plain multinomial
    learner = SCMLearner(M, steps.shape[-1], generator=torch.Generator().manual_seed(3))
    ref = torch.Generator()
    ref.set_state(learner.g.get_state())
    expect = torch.multinomial(s.count / s.count.sum(), 40, replacement=True, generator=ref)
    assert torch.equal(learner._draw(s, 40, False)[0], expect)
    with pytest.raises(ValueError, match="causal.scm_stratify='rows' is not valid; valid: none, structural, both"):
        CausalDiscoveryConfig(scm_stratify="rows")


def test_stratified_phase2_learns_the_cause_of_a_rare_goal_step():
    # The goal is 1 sample in 119: drawn by count, f_δ hardly fits it and its row of η is in few
    # structural batches while the sparsity term pulls it down; per target node, A -> goal passes φ.
    steps, node, M = _long_successes(0)
    s = build_samples(steps, node, M)
    sig = {}
    for stratify in ("none", "both"):
        learner = SCMLearner(M, steps.shape[-1], generator=torch.Generator().manual_seed(0), stratify=stratify)
        learner.fit(s, T=6, F_s=300, Q_s=300)
        sig[stratify] = float(torch.sigmoid(learner.eta[0, 1]))
    assert sig["both"] > 0.7 > sig["none"]

def _chain(n=30, seed=0, **kw):
    return synthetic_episodes([[A], [B], [C]], G, n, seed=seed, **kw)


def test_discovery_writes_keys_and_graph():
    eps = _chain()
    cd = CausalDiscovery(CausalDiscoveryConfig(M=8, **TINY), n_actions=4, seed=0)
    out = cd(eps)
    g = cd.graph
    assert g.num_nodes == 8 and int(g.depth[0]) == 0
    assert out["causal", "node"].shape == eps.shape
    last = eps["mask"].sum(-1) - 1
    assert (out["causal", "node"][torch.arange(30), last] == 0).all()
    # the root is the goal step
    assert int(g.obs[0].argmax()) == G[0] and int(g.actions[0]) == G[1]
    assert {"phase1_s", "phase2_s", "phase3_s", "nodes", "edges", "height"} <= set(cd.last_info)


def test_same_seed_same_graph_and_roundtrips(tmp_path):
    eps = _chain()
    graphs = []
    for _ in range(2):
        cd = CausalDiscovery(CausalDiscoveryConfig(M=6, T=1, F_s=20, Q_s=20, tf_epochs=2), n_actions=4, seed=7)
        cd(eps.clone())
        graphs.append(cd.graph)
    a, b = graphs
    assert torch.equal(a.steps, b.steps) and torch.equal(a.eta, b.eta) and torch.equal(a.depth, b.depth)
    c = CausalGraph.from_json(a.to_json())
    assert torch.equal(c.steps, a.steps) and torch.equal(c.adjacency, a.adjacency) and torch.equal(c.eta, a.eta)
    assert torch.equal(c.depth, a.depth) and c.mode == a.mode and c.n_actions == 4
    a.save(tmp_path / "g.json")
    d = CausalGraph.load(tmp_path / "g.json")
    assert torch.equal(d.match(a.steps), torch.arange(a.num_nodes))
    assert "digraph" in a.to_dot() and "n0" in a.to_dot()
    a.draw(tmp_path / "g.png")
    assert (tmp_path / "g.png").stat().st_size > 1000


def test_empty_buffer_raises():
    eps = TensorDict({"observation": torch.zeros(0, 5, 4), "action": torch.zeros(0, 5, dtype=torch.long),
                      "mask": torch.zeros(0, 5, dtype=torch.bool)}, batch_size=[0, 5])
    with pytest.raises(ValueError, match="at least one successful episode"):
        CausalDiscovery(CausalDiscoveryConfig(**TINY), n_actions=2)(eps)


def test_nan_observation_raises():
    eps = _chain(5)
    eps["observation"][2, 1, 0] = float("nan")
    with pytest.raises(ValueError, match=r"NaN or inf in observations \(episode 2, step 1\)"):
        CausalDiscovery(CausalDiscoveryConfig(**TINY), n_actions=4)(eps)


def test_fewer_distinct_steps_than_m_warns_and_shrinks():
    eps = synthetic_episodes([[A], [B]], G, 4, n_noise_kinds=1, noise_per_episode=(0, 0), seed=0)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        cd = CausalDiscovery(CausalDiscoveryConfig(M=10, **TINY), n_actions=4)
        cd(eps)
    assert cd.graph.num_nodes == 3
    assert any("Only 2 distinct crucial steps" in str(x.message) for x in w)


def test_one_episode_and_length_one_episodes():
    cd = CausalDiscovery(CausalDiscoveryConfig(M=4, **TINY), n_actions=4)
    cd(_chain(1))
    assert 2 <= cd.graph.num_nodes <= 4
    eps = TensorDict({"observation": torch.eye(4)[torch.tensor([[3], [3]])], "action": torch.zeros(2, 1, dtype=torch.long),
                      "mask": torch.ones(2, 1, dtype=torch.bool)}, batch_size=[2, 1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cd(eps)
    assert cd.graph.num_nodes == 1 and cd.graph.height == 0


def test_real_mg2_episodes_through_the_stage():
    from vacerl_rl.envs import MINIGRID_ACTIONS
    from vacerl_rl.testing.scripted import scripted_episodes

    eps = scripted_episodes("MG-2", [0, 1, 2, 3])
    m = eps["mask"]
    cd = CausalDiscovery(CausalDiscoveryConfig(M=12, mode="obs_cos", phi_sim=0.9, T=1, F_s=20, Q_s=20, tf_epochs=2,
                                               action_names=list(MINIGRID_ACTIONS)), n_actions=6)
    cd(eps)
    g = cd.graph
    assert MINIGRID_ACTIONS[int(g.actions[0])] == "pickup"  # the goal step picks up the box
    assert 2 <= g.num_nodes <= 12 and [int(x) for x in g.obs_shape] == [7, 7, 3]
    assert (eps["causal", "node"][m] >= -1).all()


def test_phase1_length_buckets_cover_each_episode_once_and_cut_padding():
    from vacerl_rl.causal.attention import _batches

    src_len = torch.randint(1, 500, (203,), generator=torch.Generator().manual_seed(0))
    plain = _batches(src_len, 32, False, torch.Generator().manual_seed(1))
    # the releases before buckets: one uniform shuffle, cut in order
    assert torch.equal(torch.cat(plain), torch.randperm(203, generator=torch.Generator().manual_seed(1)))
    bucketed = _batches(src_len, 32, True, torch.Generator().manual_seed(1))
    assert sorted(torch.cat(bucketed).tolist()) == list(range(203))  # every episode once per epoch
    assert sorted(map(len, bucketed)) == sorted(map(len, plain))
    # each batch holds a contiguous run of lengths, so it pads far less than a uniform batch
    padded = [sum(int(src_len[b].max()) * len(b) for b in bs) for bs in (plain, bucketed)]
    assert padded[1] < 0.6 * padded[0]
    spans = sorted((int(src_len[b].min()), int(src_len[b].max())) for b in bucketed)
    assert all(hi <= lo2 for (_, hi), (lo2, _) in zip(spans, spans[1:]))
    # a new epoch (the generator moved on) mixes the ties and the batch order differently
    gen = torch.Generator().manual_seed(1)
    first, second = _batches(src_len, 32, True, gen), _batches(src_len, 32, True, gen)
    assert [b.tolist() for b in first] != [b.tolist() for b in second]


def test_phase1_max_episodes_bounds_an_epoch_and_leaves_small_buffers_as_they_were(monkeypatch):
    import vacerl_rl.causal.attention as attention

    g = torch.Generator().manual_seed(0)
    steps = torch.randn(40, 30, 12, generator=g)
    lengths = torch.randint(2, 31, (40,), generator=g)

    def trained(max_episodes, seen=None):
        torch.manual_seed(0)
        tf = attention.StepTransformer(12, max_len=30)
        if seen is not None:
            real = tf.forward
            monkeypatch.setattr(tf, "forward", lambda src, pad: (seen.append(src.shape[0]), real(src, pad))[1])
        losses = attention.train_step_transformer(tf, steps, lengths, 3, 8, 1e-3, torch.Generator().manual_seed(1),
                                                  max_episodes=max_episodes)
        return losses, [p.detach().clone() for p in tf.parameters()]

    # a buffer no larger than the cap trains exactly as without it
    for cap in (40, 100):
        a, b = trained(None), trained(cap)
        assert a[0] == b[0] and all(torch.equal(x, y) for x, y in zip(a[1], b[1]))
    # a larger buffer: each epoch sees exactly `cap` episodes, in batches of at most 8
    seen = []
    trained(12, seen)
    assert sum(seen) == 3 * 12 and max(seen) <= 8
    with pytest.raises(ValueError, match="causal.tf_max_episodes=0"):
        CausalDiscoveryConfig(tf_max_episodes=0)


def test_phase1_training_stops_after_the_first_epoch_on_a_plateau():
    from vacerl_rl.causal.attention import StepTransformer, train_step_transformer

    g = torch.Generator().manual_seed(0)
    steps = 0.1 * torch.randn(24, 10, 6, generator=g)
    lengths = torch.full((24,), 10)
    steps[:, 9] = torch.tensor([1.0, 0, 0, 0, 1, 0])  # one goal step: a constant target, learned fast

    def losses(stop_tol):
        torch.manual_seed(0)
        return train_step_transformer(StepTransformer(6, max_len=10, d_model=16), steps, lengths, 60, 8, 1e-2,
                                      torch.Generator().manual_seed(1), stop_tol=stop_tol)

    full, stopped = losses(None), losses(0.1)
    assert len(full) == 60
    assert 1 < len(stopped) < 60
    assert stopped == full[: len(stopped)]  # the same epochs, cut at the first plateau
    gains = [(a - b) / a for a, b in zip(stopped, stopped[1:])]
    assert all(x >= 0.1 for x in gains[:-1]) and gains[-1] < 0.1
    with pytest.raises(ValueError, match="causal.tf_stop_tol=1.5"):
        CausalDiscoveryConfig(tf_stop_tol=1.5)


def test_bf16_training_runs_the_forward_in_bfloat16_and_keeps_float32_weights_and_scores():
    """``causal.tf_bf16``: the training forward passes produce bfloat16 activations, the weights stay
    float32, the losses follow the float32 run's closely, and the attention scores stay float32."""
    from vacerl_rl.causal.attention import StepTransformer, attention_scores, train_step_transformer

    g = torch.Generator().manual_seed(0)
    steps, lengths = torch.randn(24, 12, 6, generator=g), torch.randint(3, 13, (24,), generator=g)
    seen = []
    runs = {}
    for bf16 in (False, True):
        torch.manual_seed(0)
        tf = StepTransformer(6, max_len=12, d_model=16)
        hook = tf.head.register_forward_hook(lambda m, i, o: seen.append(o.dtype) if m.training else None)
        runs[bf16] = train_step_transformer(tf, steps, lengths, 6, 8, 1e-2, torch.Generator().manual_seed(0),
                                            bf16=bf16)
        hook.remove()
        assert all(p.dtype == torch.float32 for p in tf.parameters())
        assert attention_scores(tf, steps, lengths, source="decoder").dtype == torch.float32
    assert seen[:18] == [torch.float32] * 18 and seen[18:] == [torch.bfloat16] * 18  # 3 batches x 6 epochs each
    assert runs[True][-1] < runs[True][0]
    assert all(abs(a - b) <= 0.05 * a for a, b in zip(runs[False], runs[True]))
    assert CausalDiscoveryConfig().tf_bf16 is False  # opt-in: emulated without bfloat16 instructions


def test_attention_dropout_zero_keeps_the_feed_forward_dropout_and_the_eval_output():
    """``causal.tf_attn_dropout=0`` removes dropout from the attention weights only: the model's
    other dropout stays, and from the same seed the two models agree in eval mode."""
    from vacerl_rl.causal.attention import StepTransformer

    torch.manual_seed(0)
    plain = StepTransformer(6, max_len=10, d_model=16)
    torch.manual_seed(0)
    fused = StepTransformer(6, max_len=10, d_model=16, attn_dropout=0.0)
    mha = [m for m in fused.modules() if isinstance(m, torch.nn.MultiheadAttention)]
    assert len(mha) == 6  # 2 encoder self-attentions, 2 decoder self- and 2 cross-attentions
    assert all(m.dropout == 0.0 for m in mha)
    assert all(m.dropout == 0.1 for m in plain.modules() if isinstance(m, torch.nn.MultiheadAttention))
    assert all(m.p == 0.1 for m in fused.modules() if isinstance(m, torch.nn.Dropout))
    src, pad = torch.randn(3, 10, 6), torch.arange(10)[None].expand(3, 10) >= torch.tensor([[4], [7], [10]])
    plain.eval(), fused.eval()
    with torch.no_grad():
        assert torch.allclose(plain(src, pad), fused(src, pad), atol=1e-5)
    with pytest.raises(ValueError, match="causal.tf_attn_dropout=1.0"):
        CausalDiscoveryConfig(tf_attn_dropout=1.0)


def test_phase2_draws_the_same_numbers_however_long_phase1_trained():
    """Each phase seeds its own stream: two stages that differ only in Phase 1's epochs and pick
    the same nodes learn the same η."""
    eps = synthetic_episodes([[A], [B], [C]], G, 30, seed=0, n_failures=30)
    graphs = []
    for epochs in (1, 3):
        cd = CausalDiscovery(CausalDiscoveryConfig(M=6, T=1, F_s=40, Q_s=40, tf_epochs=epochs, tf_stop_tol=None),
                             n_actions=4, seed=0)
        cd(eps)
        graphs.append(cd.graph)
        assert cd.last_info["tf_epochs_run"] == epochs
    assert torch.equal(graphs[0].steps, graphs[1].steps)
    assert torch.equal(graphs[0].eta, graphs[1].eta)


def test_the_attention_baseline_trains_phase1_for_every_epoch():
    from vacerl_rl.exploration import make_exploration
    from vacerl_rl.exploration.attention import AttentionConfig
    from vacerl_rl.exploration.base import RunContext
    from vacerl_rl.exploration.vacerl import VACERLConfig

    causal = CausalDiscoveryConfig(tf_stop_tol=0.1)
    ctx = RunContext("vector", (16,), 4, 100, 0, torch.Generator(), causal)
    method = make_exploration(AttentionConfig(), ctx)
    assert method.rounds.stage.cfg.tf_stop_tol is None
    assert causal.tf_stop_tol == 0.1  # the run's config is left as it was
    assert make_exploration(VACERLConfig(), ctx).rounds.stage.cfg.tf_stop_tol == 0.1


def test_phase1_length_buckets_leave_attention_scores_per_episode():
    from vacerl_rl.causal.attention import StepTransformer, attention_scores

    g = torch.Generator().manual_seed(0)
    steps = torch.randn(37, 60, 12, generator=g)
    lengths = torch.randint(1, 61, (37,), generator=g)
    torch.manual_seed(0)
    tf = StepTransformer(12, max_len=60).eval()
    for source in ("encoder", "decoder"):
        a = attention_scores(tf, steps, lengths, batch_size=8, source=source, length_buckets=True)
        b = attention_scores(tf, steps, lengths, batch_size=8, source=source, length_buckets=False)
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
        assert (a[torch.arange(60)[None] >= (lengths - 1).clamp_min(1)[:, None]] == 0).all()


def test_reduced_tree_puts_a_chain_at_its_true_depths():
    # chain 3 -> 2 -> 1 -> root with the shortcuts 3 -> root and 2 -> root
    A_ = torch.zeros(4, 4, dtype=torch.bool)
    A_[0, 1] = A_[1, 2] = A_[2, 3] = True
    A_[0, 2] = A_[0, 3] = True
    scores = torch.tensor([float("inf"), 0.5, 0.5, 0.5])
    assert causal_tree(A_, scores, attention_order=False).tolist() == [0, 1, 1, 1]
    assert causal_tree(A_, scores, attention_order=False, reduce=True).tolist() == [0, 1, 2, 3]
    # reachability is kept on a cycle: 1 -> 2 -> 1 with both into the root
    Cy = torch.zeros(3, 3, dtype=torch.bool)
    Cy[0, 1] = Cy[0, 2] = Cy[1, 2] = Cy[2, 1] = True
    assert (causal_tree(Cy, scores[:3], attention_order=False, reduce=True) >= 0).all()


def test_score_order_keeps_a_rare_step_from_causing_a_common_one():
    A_ = torch.zeros(3, 3, dtype=torch.bool)
    A_[0, 1] = True  # 1 -> root (always kept)
    A_[1, 2] = True  # 2 -> 1: allowed only if value(2) >= value(1) - tol
    values = torch.tensor([float("inf"), 1.0, 0.2])
    allowed = values[None, :] >= values[:, None] - 0.1
    allowed[0] = True
    g = CausalGraph.from_nodes(torch.eye(3), torch.eye(3), torch.zeros(3, dtype=torch.long), values, A_,
                               "exact", 1, attention_order=False, allowed=allowed)
    assert g.depth.tolist() == [0, 1, -1]
    assert bool(g.adjacency[1, 2])  # the learned edge stays in the graph; only the tree drops it


def test_failures_add_one_root_sample_each_weighted_like_the_successes():
    # 2 successes  n1 n2 goal ; 4 failures  n1 x (x: not a node), each ending in a "no goal" target
    eps = synthetic_episodes([[(1, 0)], [(2, 1)]], (3, 2), 2, obs_dim=6, n_actions=3, noise_per_episode=(0, 0),
                             n_failures=4, seed=0)
    cd = CausalDiscovery(CausalDiscoveryConfig(M=3, scm_failures=True, **TINY), n_actions=3)
    succ = eps["success"][:, 0]
    steps, mask = cd.step_vectors(eps)
    node = torch.full(mask[succ].shape, -1, dtype=torch.long)
    node[mask[succ]] = match(steps[succ][mask[succ]], steps[0, [2, 0, 1]], "exact", 0.9, 3)
    all_steps, all_node, targets = failure_samples(steps[succ], node, steps[~succ], mask[~succ], steps[0, [2, 0, 1]],
                                                   "exact", 0.9, 3)
    s = build_samples(all_steps, all_node, 3, weight=failure_weight(2, 4), targets=targets)
    root = s.target_node == 0
    goal = (s.vectors[s.target_id] != 0).any(-1)
    # the successes' goal samples count 2 in all, the failures' "no goal" samples 2 in all (4 x 0.5)
    assert float(s.count[root & goal].sum()) == 2.0
    assert float(s.count[root & ~goal].sum()) == pytest.approx(2.0)
    # failures only add root samples (a failure that lost both nodes has no earlier node and no sample)
    assert float(s.count[~root].sum()) == 2.0  # the successes' n2 samples


def test_failures_in_phase2_keep_the_stage_deterministic():
    eps = synthetic_episodes([[A], [B]], G, 8, n_failures=8, seed=1)
    cfg = CausalDiscoveryConfig(M=4, scm_failures=True, reduce_shortcuts=True, support_order_tol=0.1, **TINY)
    g1 = CausalDiscovery(cfg, n_actions=4, seed=3)(eps.clone()).get_non_tensor(("causal", "graph"))
    g2 = CausalDiscovery(cfg, n_actions=4, seed=3)(eps.clone()).get_non_tensor(("causal", "graph"))
    assert torch.equal(g1.eta, g2.eta) and torch.equal(g1.depth, g2.depth)


def test_precedence_counts_first_occurrences():
    node = torch.tensor([[1, 2, 0, -1], [2, 1, 0, -1], [1, 2, 1, 0]])
    prec = precedence(node, 3)
    # [i, j]: share of the episodes holding both in which j first occurs before i first does
    assert prec[0].tolist() == [0.0, 1.0, 1.0]
    assert prec[1, 2].item() == pytest.approx(1 / 3) and prec[2, 1].item() == pytest.approx(2 / 3)


def test_min_precedence_z_needs_the_order_in_enough_episodes():
    # node 1 precedes node 2 in every episode holding both: 2 episodes, then 3; 2 is in 4 successes
    two = torch.tensor([[1, 2, 0], [1, 2, 0], [3, 2, 0], [3, 2, 0]])
    three = torch.tensor([[1, 2, 0], [1, 2, 0], [1, 2, 0], [3, 2, 0]])
    cfg = Phase3Config(support_order_tol=None)  # min_precedence 0.9 and min_precedence_z 1.5
    z2, z3 = precedence_z(two, 4), precedence_z(three, 4)
    assert z2[2, 1].item() == pytest.approx(2 ** 0.5) and z3[2, 1].item() == pytest.approx(3 ** 0.5)
    assert z2[1, 2].item() == pytest.approx(-(2 ** 0.5)) and z2[3, 1].item() == float("-inf")  # never together
    # 1 -> 2 is allowed at share 1.0 only once three episodes show it; 2 -> 1 never; into the root always
    assert not bool(allowed_edges(cfg, TreeEvidence(two), 4)[2, 1])
    assert bool(allowed_edges(cfg, TreeEvidence(three), 4)[2, 1])
    assert not bool(allowed_edges(cfg, TreeEvidence(three), 4)[1, 2])
    assert bool(allowed_edges(Phase3Config(support_order_tol=None, min_precedence_z=None), TreeEvidence(two), 4)[2, 1])
    assert allowed_edges(cfg, TreeEvidence(two), 4)[0].all()
    # a round whose effect is in one or two successes keeps their order: as much as they can show
    one = torch.tensor([[1, 2, 0]])
    assert bool(allowed_edges(cfg, TreeEvidence(one), 4)[2, 1]) and not bool(allowed_edges(cfg, TreeEvidence(one), 4)[1, 2])
    both_of_two = torch.tensor([[1, 2, 0], [1, 2, 0]])
    assert bool(allowed_edges(cfg, TreeEvidence(both_of_two), 4)[2, 1])
    assert not bool(allowed_edges(cfg, TreeEvidence(torch.tensor([[1, 2, 0], [3, 2, 0]])), 4)[2, 1])  # 1 in one of 2
    with pytest.raises(ValueError, match="causal.min_precedence_z"):
        Phase3Config(min_precedence_z=-1.0)


def test_support_order_admits_a_family_of_alternative_causes():
    # 3 is in every success; 1 and 2 (one act in two forms) each before it in half, never together;
    # 4 and 5 each before 3 in half too, but together in two successes: no family covers 3
    node = torch.tensor([[1, 4, 5, 3, 0], [1, 4, 5, 3, 0], [1, 6, 6, 3, 0], [2, 6, 6, 3, 0],
                         [2, 4, 6, 3, 0], [2, 5, 6, 3, 0]])
    support = torch.tensor([1.0, 0.5, 0.5, 1.0, 0.5, 0.5, 0.5])
    ev = TreeEvidence(node, support)
    on = allowed_edges(Phase3Config(min_precedence_z=None), ev, 7)
    off = allowed_edges(Phase3Config(min_precedence_z=None, support_alternatives=False), ev, 7)
    assert on[3, 1] and on[3, 2] and not off[3, 1] and not off[3, 2]
    assert not on[3, 4] and not on[3, 5]  # 4 and 5 meet: each covers half, no family of them all
    fam = alternative_causes(node, support, torch.ones(7, 7, dtype=torch.bool), 0.1)
    assert fam[3, 1] and not fam[3, 4] and not fam[3, 6]  # 6 meets every other rare cause


def _one_hot_episodes(steps: list, successes: int | None = None) -> TensorDict:
    """``[E, 3]`` episodes of one-hot cells (16) from lists of ``(cell, action)``; with
    ``successes``, the first that many have ``success`` True and the rest False."""
    E = len(steps)
    obs = torch.zeros(E, 3, 16)
    act = torch.zeros(E, 3, dtype=torch.long)
    mask = torch.zeros(E, 3, dtype=torch.bool)
    for e, seq in enumerate(steps):
        for t, (o, a) in enumerate(seq):
            obs[e, t, o], act[e, t], mask[e, t] = 1.0, a, True
    eps = TensorDict({"observation": obs, "action": act, "mask": mask}, [E, 3])
    if successes is not None:
        eps["success"] = (torch.arange(E) < successes)[:, None].expand(E, 3)
    return eps


def test_a_step_failures_hold_as_often_loses_its_edge_to_the_goal(monkeypatch):
    import vacerl_rl.causal.scm as scm

    # every learned pair an edge, so only Phase 3's rules decide
    monkeypatch.setattr(scm, "edges_from_eta", lambda eta, phi: ~torch.eye(eta.shape[0], dtype=torch.bool))
    X, Y = (7, 1), (8, 2)
    steps = [[A, X, G]] * 6 + [[X, Y]] * 6  # X in every episode: contrast 0; A only in successes
    eps = _one_hot_episodes(steps, successes=6)
    cd = CausalDiscovery(CausalDiscoveryConfig(M=3, min_precedence=None, min_precedence_z=None, support_order_tol=None, **TINY), n_actions=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = cd(eps).get_non_tensor(("causal", "graph"))
    lab = list(zip(g.obs.argmax(-1).tolist(), g.actions.tolist()))
    a, x = lab.index(A), lab.index(X)
    assert cd.last_info["low_contrast_root_edges"] == 1
    # X's edge into the root is dropped; the tree reaches X through A
    assert not bool(g.adjacency[0, x]) and int(g.depth[a]) == 1 and int(g.depth[x]) == 2
    off = CausalDiscovery(CausalDiscoveryConfig(M=3, min_precedence=None, min_precedence_z=None, support_order_tol=None, min_contrast=None, min_contrast_z=None,
                                                **TINY), n_actions=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g_off = off(eps.clone()).get_non_tensor(("causal", "graph"))
    assert int(g_off.depth[x]) == 1  # without the rule X is a direct cause of the goal


def test_a_root_parent_that_successes_lack_beside_a_necessary_one_is_explained_away():
    adjacency = torch.zeros(4, 4, dtype=torch.bool)
    adjacency[0, 1:] = True  # nodes 1, 2, 3 all parents of the root
    # node 1 in every success; node 2 in three of four, node 3 in the fourth only
    node = torch.tensor([[1, 2, 0], [1, 2, 0], [2, 1, 0], [1, 3, 0]])
    drop = explained_away(adjacency, node, 0.0)
    # node 3 substitutes for node 2 (in the success lacking it, in none holding it), so both stay
    assert drop.tolist() == [False, False, False, False]
    node_d = torch.tensor([[1, 2, 0], [1, 2, 0], [2, 1, 0], [1, 0, -1]])  # the fourth success holds 1 only
    adjacency[0, 3] = False
    assert explained_away(adjacency, node_d, 0.0).tolist() == [False, False, True, False]
    # a parent in at least 1 - tol of the successes counts as necessary itself
    assert explained_away(adjacency, node_d, 0.3).tolist() == [False, False, False, False]
    # no necessary parent (two alternative routes): the rule does nothing
    routes = torch.tensor([[1, 0], [1, 0], [2, 0], [2, 0]])
    adjacency[0, 3] = True
    assert not explained_away(adjacency, routes, 0.0).any()


def test_the_stage_drops_an_explained_root_edge_and_keeps_the_node_through_its_cause(monkeypatch):
    import vacerl_rl.causal.scm as scm

    monkeypatch.setattr(scm, "edges_from_eta", lambda eta, phi: ~torch.eye(eta.shape[0], dtype=torch.bool))
    X = (7, 1)
    steps = [[X, A, G]] * 6 + [[A, G]] * 2  # A in every success, X in six of eight
    eps = _one_hot_episodes(steps)

    def graph(**kw):
        cd = CausalDiscovery(CausalDiscoveryConfig(M=3, min_precedence=None, min_precedence_z=None, support_order_tol=None, **TINY, **kw),
                             n_actions=4)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return cd, cd(eps.clone()).get_non_tensor(("causal", "graph"))

    cd, g = graph()
    lab = list(zip(g.obs.argmax(-1).tolist(), g.actions.tolist()))
    a, x = lab.index(A), lab.index(X)
    assert cd.last_info["explained_root_edges"] == 1
    assert not bool(g.adjacency[0, x]) and int(g.depth[a]) == 1 and int(g.depth[x]) == 2
    _, g_off = graph(explain_away=None)
    assert int(g_off.depth[x]) == 1  # without the rule X is a direct cause of the goal


def test_scm_never_samples_a_pair_outside_allowed():
    from vacerl_rl.causal.scm import SCMLearner, build_samples

    allowed = torch.ones(3, 3, dtype=torch.bool)
    allowed[2, 1] = False  # node 1 may not cause node 2
    steps = torch.eye(3)[torch.tensor([[1, 2, 0]] * 4)]
    samples = build_samples(steps, torch.tensor([[1, 2, 0]] * 4), 3)
    learner = SCMLearner(3, 3, H=8, hidden=8, allowed=allowed, generator=torch.Generator().manual_seed(0))
    assert float(learner.eta[2, 1]) == -10.0
    learner.fit(samples, T=2, F_s=3, Q_s=3)
    assert float(learner.eta[2, 1]) == -10.0  # never updated
    assert learner._sample_graphs(200)[:, 2, 1].sum() == 0
    assert learner._sample_graphs(200)[:, 2, 0].sum() > 0  # the allowed pairs still are


def test_a_registered_score_ranks_the_candidates(monkeypatch):
    """A new Phase 1 score is one function: registered, it is a valid causal.score and ranks the candidates."""
    from vacerl_rl.causal import phase1

    monkeypatch.setitem(phase1.SCORES, "rarest", (lambda x: -x.support(), False))
    eps = _chain(20, seed=0)
    cd = CausalDiscovery(CausalDiscoveryConfig(M=3, score="rarest", **TINY), n_actions=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = cd(eps)
    assert out.get_non_tensor(("causal", "info"))["score"] == "rarest"
    support = cd.support(cd.graph.steps[1:], *cd.step_vectors(eps))
    assert bool((support < 1.0).all())  # the rarest steps, not the chain's (in every episode), became nodes


def _contrast_case() -> TreeEvidence:
    """Nodes 1 = B, 2 = A (B's effect, the root's parent), 3 = D (a distractor); -1 an unmatched step.
    Every success and every failure holds A, B and D: no node has a contrast of its own. The
    successes hold A after B; the failures hold A before B (out of order). D sits at either end of
    each episode, half the time, in successes and failures alike."""
    succ = torch.tensor([[1, -1, 2, 3, 0], [3, 1, -1, 2, 0]] * 10)
    fail = torch.tensor([[2, -1, 1, 3, -1], [3, 2, -1, 1, -1]] * 10)
    ones = torch.ones(4)
    return TreeEvidence(succ, ones, ones, 20, 20, fail, torch.full((20,), 4), torch.full((20,), 4))


def test_the_contrast_in_context_keeps_a_chains_step_and_drops_a_distractor():
    evidence = _contrast_case()
    adjacency = torch.zeros(4, 4, dtype=torch.bool)
    adjacency[0, 2] = adjacency[0, 3] = True  # A and D: the root's parents
    adjacency[2, 1] = adjacency[3, 1] = True  # B causes A, and (as Phase 2 may learn) D
    low = low_contrast_parents(Phase3Config(), adjacency, evidence)
    assert low.tolist() == [False, True, False, True]  # A follows its cause B in successes only: kept
    # without the context every node is judged by its own contrast, 0 for all: A loses its edge too
    off = low_contrast_parents(Phase3Config(contrast_context=False), adjacency, evidence)
    assert off.tolist() == [False, True, True, True]
    # D placed after B in every success and before it in every failure: a context that passes
    evidence.node[:, :] = torch.tensor([-1, 1, 2, 3, 0])
    evidence.failure_node[:, :] = torch.tensor([3, -1, 2, 1, -1])
    assert low_contrast_parents(Phase3Config(), adjacency, evidence).tolist() == [False, True, False, False]


def test_follow_excess_is_zero_for_a_step_at_a_random_place():
    # node 1 second of four steps; D at each other place once: after it in 2 of 3, the random share
    node = torch.tensor([[3, 1, 2, 2], [2, 1, 3, 2], [2, 1, 2, 3]])
    x = follow_excess(node, torch.full((3,), 4), 4)
    assert x[:, 3, 1].tolist() == pytest.approx([-2 / 3, 1 / 3, 1 / 3])
    assert x[:, 2, 1].tolist() == pytest.approx([1 / 3] * 3)  # 2 after 1 in every episode
    assert torch.isnan(follow_excess(torch.tensor([[2, 3]]), torch.tensor([2]), 4)[0, :, 1]).all()  # 1 not held
