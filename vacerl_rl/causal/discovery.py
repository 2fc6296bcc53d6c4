"""CausalDiscovery: Phases 1-3 as one TensorDictModule stage (episodes in, graph out).

The stage composes the phases, each in its own module with its own settings:
:mod:`~vacerl_rl.causal.phase1` (the crucial steps), :mod:`~vacerl_rl.causal.scm` (Phase 2, the
structure) and :mod:`~vacerl_rl.causal.tree` (Phase 3, the tree and its rules), on step vectors
made by one :class:`~vacerl_rl.causal.steps.StepEncoder`. :class:`CausalDiscoveryConfig` is the
``causal`` schema: the fields of the four settings classes in one flat group, so every field is
``causal.<field>`` on the command line.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, replace

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from vacerl_rl.causal.graph import CausalGraph
from vacerl_rl.causal.phase1 import SCORES, CrucialStepFinder, Phase1Config
from vacerl_rl.causal.scm import Phase2Config, learn_structure
from vacerl_rl.causal.steps import STEP_INPUTS, StepEncoder, StepsConfig, match
from vacerl_rl.causal.tree import Phase3Config, TreeEvidence, allowed_edges, prune_root_edges

__all__ = ["CausalDiscoveryConfig", "CausalDiscovery", "SCORES", "STEP_INPUTS", "phase_seed"]

log = logging.getLogger(__name__)


def phase_seed(seed: int, round_: int, phase: int) -> int:
    """The seed of one phase of one round: distinct for every ``(seed, round, phase)``, so a run's
    rounds, two runs' seeds and a round's two phases draw from unrelated streams (a change in how
    much Phase 1 draws does not move Phase 2's numbers).

    Args:
        seed: the stage's seed (the run's).
        round_: the round, from 0.
        phase: 1 or 2.

    Examples:
        >>> phase_seed(0, 1, 2) == phase_seed(1, 0, 2)
        False
    """
    return int(np.random.SeedSequence([int(seed), int(round_), int(phase)]).generate_state(1)[0])


@dataclass
class CausalDiscoveryConfig(Phase3Config, Phase2Config, Phase1Config, StepsConfig):
    """Hyperparameters of one discovery round (paper Table A.1 defaults); the ``causal`` config group.

    The fields of :class:`~vacerl_rl.causal.steps.StepsConfig` (how steps are made and compared),
    :class:`~vacerl_rl.causal.phase1.Phase1Config`, :class:`~vacerl_rl.causal.scm.Phase2Config`
    and :class:`~vacerl_rl.causal.tree.Phase3Config`, documented there; every one can be set from
    the command line (``causal.<field>=...``), and an out-of-range value fails when the dataclass
    is built, naming it.

    Examples:
        >>> cfg = CausalDiscoveryConfig(M=4, T=2)
        >>> isinstance(cfg, Phase1Config) and isinstance(cfg, Phase2Config), cfg.M, cfg.T, cfg.min_precedence
        (True, 4, 2, 0.9)
        >>> CausalDiscoveryConfig(phi_sim=1.5)
        Traceback (most recent call last):
        ...
        ValueError: causal.phi_sim=1.5 is out of range; valid: a number in (0, 1)
    """

    @property
    def uses_failures(self) -> bool:
        """Whether any rule reads failed episodes (the contrast scores, ``scm_failures``,
        ``min_contrast``, ``min_contrast_z``)."""
        return SCORES[self.score][1] or self.scm_failures or self.reads_contrast

    def __post_init__(self) -> None:
        self.check_phase1()
        self.check_steps()
        self.check_phase2()
        self.check_phase3()


class CausalDiscovery(TensorDictModuleBase):
    """Crucial-step detection, SCM structure learning and the causal tree, on a batch of episodes.

    Input: a TensorDict ``[E, L]`` of padded episodes with ``"observation"``, ``"action"`` (integer
    indices for discrete actions) and ``"mask"`` (True on real steps; the last real step of each
    episode is its goal step); optionally ``"success"`` ``[E, L]`` (False on failed episodes, the
    evidence of the contrast scores and rules; :meth:`~vacerl_rl.data.SuccessBuffer.episodes` with
    ``with_failures=True`` builds exactly this), and ``("next", "observation")`` with
    ``causal.step_input="delta"``. Output: the same TensorDict with ``("causal", "score")``
    (attention score per step), ``("causal", "node")`` (node index of each step in B*, -1
    otherwise), and two non-tensor entries: ``("causal", "graph")``, the round's
    :class:`CausalGraph` (which carries the attention dictionary and the step encoder, everything
    the transforms need), and ``("causal", "info")``, the round's sizes and timings. ``.graph`` is
    the latest graph too.

    Args:
        cfg: the hyperparameters.
        n_actions: number of discrete actions (``None`` for continuous actions).
        seed: base seed; each phase of each round draws from its own stream, seeded by
            :func:`phase_seed` from ``(seed, round, phase)``.

    Examples:
        >>> from tensordict import TensorDict
        >>> obs = torch.eye(4)[torch.tensor([[0, 1, 2, 3]] * 6)]
        >>> eps = TensorDict({"observation": obs, "action": torch.zeros(6, 4, dtype=torch.long),
        ...     "mask": torch.ones(6, 4, dtype=torch.bool)}, batch_size=[6, 4])
        >>> cd = CausalDiscovery(CausalDiscoveryConfig(M=4, T=1, F_s=5, Q_s=5, tf_epochs=1), n_actions=2)
        >>> out = cd(eps)
        >>> out.get_non_tensor(("causal", "graph")).num_nodes, cd.graph.num_nodes
        (4, 4)
        >>> out["causal", "node"][0].tolist()  # node of each step; the last (the goal step) is the root
        [2, 3, 1, 0]
    """

    in_keys = ["observation", "action", "mask"]
    out_keys = [("causal", "score"), ("causal", "node"), ("causal", "graph"), ("causal", "info")]

    def __init__(self, cfg: CausalDiscoveryConfig, n_actions: int | None, seed: int = 0) -> None:
        super().__init__()
        cfg.__post_init__()  # the checks again, for a config changed after it was built
        if cfg.mode is None or cfg.step_input is None:
            cfg = replace(cfg, mode=cfg.mode or "exact", step_input=cfg.step_input or "observation")
        self.cfg = cfg
        self.n_actions = n_actions
        self.seed = int(seed)
        self.round = 0
        self.graph: CausalGraph | None = None
        self.last_info: dict = {}
        #: Phase 1, with the StepTransformer it keeps between rounds
        self.phase1 = CrucialStepFinder(cfg, cfg.mode, cfg.phi_sim, n_actions)
        #: how the last round made its step vectors (the graph carries it too)
        self.encoder = StepEncoder(n_actions)

    # ------------------------------------------------------------------ public pieces
    def step_vectors(self, episodes: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """The checked episodes as step vectors ``[E, L, D]`` and their mask ``[E, L]``, made by
        the encoder fitted on them (then :attr:`encoder`)."""
        for key in ("observation", "action", "mask"):
            if key not in episodes.keys():
                raise KeyError(f"episodes need the key {key!r}; got {sorted(map(str, episodes.keys()))}")
        if episodes.batch_dims != 2:
            raise ValueError(f"episodes must be a [E, L] TensorDict, got batch_size {list(episodes.batch_size)}")
        mask = episodes["mask"].bool()
        next_obs = None
        if self.cfg.step_input == "delta":
            if ("next", "observation") not in episodes.keys(True):
                raise KeyError("causal.step_input='delta' needs ('next', 'observation') in the episodes (a "
                               "SuccessBuffer built with keys=('observation', 'action', ('next', 'observation')));"
                               f" got {sorted(map(str, episodes.keys(True, True)))}")
            next_obs = episodes["next", "observation"]
        cfg = self.cfg
        self.encoder, steps = StepEncoder.fit(episodes["observation"], episodes["action"], mask, self.n_actions,
                                              cfg.step_input, next_obs, encode_above=cfg.encode_above,
                                              encode_dim=cfg.encode_dim, whiten=cfg.whitens)
        return steps, mask

    def support(self, cand: torch.Tensor, steps: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``[U]``: the share of the episodes (``steps [E, L, D]``, ``mask``) holding a step similar
        to each candidate (:func:`~vacerl_rl.causal.phase1.step_support` with the stage's ``is_sim``)."""
        return self.phase1.support(cand, steps, mask)

    # ------------------------------------------------------------------ the stage
    def forward(self, episodes: TensorDictBase) -> TensorDictBase:
        if episodes.numel() == 0 or episodes.batch_size[0] == 0:
            raise ValueError("CausalDiscovery needs at least one successful episode; the buffer is empty")
        all_steps, all_mask = self.step_vectors(episodes)
        if (all_mask.sum(-1) == 0).any():
            raise ValueError(f"episode {int((all_mask.sum(-1) == 0).nonzero()[0])} has no real step (mask all False)")
        succ = episodes.get("success")[:, 0].bool() if "success" in episodes.keys() else torch.ones(
            episodes.batch_size[0], dtype=torch.bool)
        if not succ.any():
            raise ValueError("CausalDiscovery needs at least one successful episode; every episode has success=False")
        steps, mask = all_steps[succ], all_mask[succ]
        lengths = mask.sum(-1)
        steps, mask = steps[:, : int(lengths.max())], mask[:, : int(lengths.max())]  # the successes' own width
        failures = (all_steps[~succ], all_mask[~succ])
        info = {"round": self.round, "episodes": int(steps.shape[0]), "failures": int((~succ).sum())}
        # Adam's second moments and the MLP's weights drift into denormal floats over thousands of
        # small steps, which slows every later step on x86 (bench_discovery case a: 47.7 s -> 28.5 s);
        # flushing them is exact enough (they are below 1e-38) and keeps every step at full speed.
        flushed = torch.set_flush_denormal(True)
        try:
            # delta steps: the successes' rows, whose views o_t the graph keeps for its nodes
            view_rows = succ.nonzero().squeeze(-1) if self.cfg.step_input == "delta" else None
            crucial = self._discover(episodes, steps, mask, lengths, failures, info, view_rows)
        finally:
            if flushed:
                torch.set_flush_denormal(False)
        E, L = all_mask.shape
        scores = torch.zeros(E, L)
        node = torch.full((E, L), -1, dtype=torch.long)
        scores[succ, : crucial.scores.shape[1]] = crucial.scores
        node[succ, : crucial.node.shape[1]] = crucial.node
        if (~succ).any():  # a failed episode's steps map to nodes by I; none is a goal step
            fs, fm = failures
            fnode = torch.full(fm.shape, -1, dtype=torch.long)
            fnode[fm] = self.graph.match(fs[fm])
            node[~succ] = fnode
        info.update(nodes=self.graph.num_nodes, edges=self.graph.num_edges, height=self.graph.height,
                    tree_nodes=int((self.graph.depth >= 0).sum()))
        self.last_info = info
        log.info("causal discovery round %d: %s", self.round, info)
        self.round += 1
        episodes.set(("causal", "score"), scores)
        episodes.set(("causal", "node"), node)
        episodes.set_non_tensor(("causal", "graph"), self.graph)
        episodes.set_non_tensor(("causal", "info"), dict(info))
        return episodes

    @staticmethod
    def _first_views(obs: torch.Tensor, rows: torch.Tensor, node: torch.Tensor, K: int) -> torch.Tensor:
        """``[K, O]``: the observation of each node's first occurrence in ``node [E, L]``, episode
        ``e`` being row ``rows[e]`` of ``obs [E_all, L_all, ...]``; zeros for a node that never occurs.
        Only the K chosen observations are copied."""
        E, L = node.shape
        flat = node.reshape(-1)
        n = flat.shape[0]
        first = torch.full((K,), n, dtype=torch.long).scatter_reduce(
            0, flat.clamp_min(0), torch.where(flat >= 0, torch.arange(n), n), "amin")
        out = torch.zeros(K, int(obs[0, 0].numel()))
        seen = first < n
        out[seen] = obs[rows[first[seen] // L], first[seen] % L].reshape(int(seen.sum()), -1).float()
        return out

    def _seed_phase(self, phase: int) -> torch.Generator:
        """Seeds torch's global RNG (initial weights, dropout) for one phase of this round and
        returns a generator on the same seed (batches, graph samples)."""
        seed = phase_seed(self.seed, self.round, phase)
        torch.manual_seed(seed)
        return torch.Generator().manual_seed(seed)

    def _evidence(self, node_steps, steps, mask, node, failures) -> TreeEvidence:
        """What Phase 3's rules read (the nodes' support is computed only when a rule reads it)."""
        cfg, (fs, fm) = self.cfg, failures
        p_s = self.support(node_steps, steps, mask) if cfg.reads_support else None
        p_f = self.support(node_steps, fs, fm) if cfg.reads_contrast and fs.shape[0] > 0 else None
        fnode = None
        if p_f is not None and cfg.contrast_context:
            fnode = torch.full(fm.shape, -1, dtype=torch.long)
            fnode[fm] = match(fs[fm], node_steps, self.phase1.mode, self.phase1.phi_sim, self.phase1.n_actions)
        return TreeEvidence(node, p_s, p_f, int(steps.shape[0]), int(fs.shape[0]), fnode,
                            # a success's steps before its goal step; a failure's all
                            mask.sum(-1) - 1 if fnode is not None else None, fm.sum(-1) if fnode is not None else None)

    def _discover(self, episodes, steps, mask, lengths, failures, info, view_rows=None):
        """The three phases on the successes (and the failures as evidence); sets :attr:`graph`
        and returns Phase 1's :class:`~vacerl_rl.causal.phase1.CrucialSteps`."""
        cfg = self.cfg
        Dm = steps.shape[-1]
        fs, fm = failures
        with torch.random.fork_rng():
            # Phase 1
            t0 = time.perf_counter()
            crucial = self.phase1(steps, mask, lengths, fs, fm, self._seed_phase(1), info)
            node_steps, node = crucial.node_steps, crucial.node
            K = node_steps.shape[0]
            info["phase1_s"] = time.perf_counter() - t0
            info["tf_loss"] = crucial.tf_losses[-1] if crucial.tf_losses else float("nan")
            info["tf_epochs_run"] = len(crucial.tf_losses)
            # Phase 2
            t0 = time.perf_counter()
            gen = self._seed_phase(2)
            evidence = allowed = None
            if cfg.rules_in_phase2:
                evidence = self._evidence(node_steps, steps, mask, node, failures)
                allowed = allowed_edges(cfg, evidence, K)
            eta, adjacency, fit = learn_structure(cfg, steps, node, node_steps, fs, fm, cfg.mode, cfg.phi_sim,
                                                  self.n_actions, gen, allowed)
            info["phase2_s"] = time.perf_counter() - t0
            info.update(fit)
            # Phase 3
            t0 = time.perf_counter()
            if evidence is None:
                evidence = self._evidence(node_steps, steps, mask, node, failures)
                allowed = allowed_edges(cfg, evidence, K)
            prune_root_edges(cfg, adjacency, evidence, info)
            if self.n_actions is not None:
                n_obs = Dm - self.n_actions
                actions = node_steps[:, n_obs:].argmax(-1)
            else:
                n_obs = Dm - episodes["action"].shape[-1]
            raw = self.encoder.unwhiten(node_steps)
            if self.n_actions is None:
                actions = raw[:, n_obs:]
            node_obs = (raw[:, :n_obs] if view_rows is None
                        else self._first_views(episodes["observation"], view_rows, node, K))
            self.graph = CausalGraph.from_nodes(
                node_steps, node_obs, actions, crucial.node_scores, adjacency, cfg.mode, self.n_actions,
                cfg.phi_sim, eta=eta, obs_shape=list(episodes["observation"].shape[2:]),
                action_names=cfg.action_names, attention_order=cfg.attention_order, proj=list(self.encoder.proj),
                dictionary=crucial.dictionary, whiten=self.encoder.whiten,
                reduce_shortcuts=cfg.reduce_shortcuts, allowed=allowed, step_input=cfg.step_input,
            )
            info["phase3_s"] = time.perf_counter() - t0
        return crucial

    def config_dict(self) -> dict:
        return asdict(self.cfg)
