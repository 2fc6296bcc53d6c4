"""CausalGraph: the output of causal discovery, the input of the exploration transforms."""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from tensordict import tensorclass

from vacerl_rl.causal.steps import StepEncoder
from vacerl_rl.causal.steps import match as _match

__all__ = ["CausalGraph"]


@tensorclass(shadow=True, nocast=True)
class CausalGraph:
    """Nodes (crucial steps), their scores, the learned adjacency and the causal tree.

    Node 0 is the root (the goal step); nodes 1.. follow in descending attention score.

    Attributes:
        steps: ``[K, D]`` node step vectors.
        obs: ``[K, O]`` node observations (flattened; ``obs_shape`` restores them).
        actions: ``[K]`` (discrete) or ``[K, A]`` node actions.
        scores: ``[K]`` attention score of each node (``inf`` for the root).
        adjacency: ``[K, K]`` bool, ``adjacency[i, j]``: node j causes node i (Eq. 4).
        depth: ``[K]`` depth in the causal tree, -1 outside it.
        eta: ``[K, K]`` the structural parameters.
        mode: similarity mode of ``is_sim`` (``"exact" | "obs_cos" | "step_cos"``).
        phi_sim: cosine threshold.
        n_actions: number of discrete actions, 0 for continuous actions.
        obs_shape: shape of one observation.
        action_names: optional labels of the discrete actions.
        proj: ``[obs_dim, proj_dim, proj_seed]`` of the observation encoding
            (:func:`~vacerl_rl.causal.steps.obs_projection`), ``[]`` when observations are raw.
        whiten: ``[2, D]``: the mean and std that standardise a step vector before ``is_sim``
            (``causal.whiten``), ``[0, D]`` when steps are compared as they are; ``steps`` are
            whitened, ``obs`` and ``actions`` raw.
        dictionary_steps: ``[U, D]`` the dictionary D of Phase 1: every distinct non-goal step of
            the round's episodes, in descending attention score (the ATTENTION baseline rewards
            from it; not saved by :meth:`to_dict`, empty in a loaded graph).
        dictionary_scores: ``[U]`` their scores.
        step_input: ``"observation"``: a step's observation part is ``o_t``; ``"delta"``: it is
            ``o_{t+1} - o_t`` (``causal.step_input``), and ``obs`` holds the view ``o_t`` of each
            node's first occurrence (for drawings and subgoals), not the step's observation part.

    Examples:
        >>> g = CausalGraph.from_nodes(torch.eye(3), torch.eye(3)[:, :2], torch.tensor([0, 1, 0]),
        ...     scores=torch.tensor([float("inf"), .5, .2]), adjacency=torch.tensor(
        ...     [[0, 1, 0], [0, 0, 1], [0, 0, 0]], dtype=torch.bool), mode="exact", n_actions=2,
        ...     attention_order=False)
        >>> g.depth.tolist(), g.height
        ([0, 1, 2], 2)
    """

    steps: torch.Tensor
    obs: torch.Tensor
    actions: torch.Tensor
    scores: torch.Tensor
    adjacency: torch.Tensor
    depth: torch.Tensor
    eta: torch.Tensor
    mode: str
    phi_sim: float
    n_actions: int
    obs_shape: list
    action_names: list
    proj: list
    whiten: torch.Tensor
    dictionary_steps: torch.Tensor
    dictionary_scores: torch.Tensor
    step_input: str = "observation"

    @classmethod
    def from_nodes(cls, steps, obs, actions, scores, adjacency, mode, n_actions, phi_sim=0.9, eta=None,
                   obs_shape=None, action_names=None, attention_order=True, proj=None,
                   dictionary=None, whiten=None, reduce_shortcuts=False, allowed=None,
                   step_input="observation") -> "CausalGraph":
        """Builds a graph and its tree (root = node 0); ``attention_order``, ``reduce_shortcuts``
        and ``allowed`` are :func:`~vacerl_rl.causal.tree.causal_tree`'s rules."""
        from vacerl_rl.causal.tree import causal_tree

        K = steps.shape[0]
        d_steps, d_scores = dictionary if dictionary is not None else (steps[:0], scores[:0])
        depth = causal_tree(adjacency, scores, 0, attention_order, reduce_shortcuts, allowed) if K else torch.zeros(0, dtype=torch.long)
        return cls(
            steps=steps.float(), obs=obs.reshape(K, -1).float(), actions=actions, scores=scores.float(),
            adjacency=adjacency.bool(), depth=depth, eta=eta if eta is not None else torch.zeros(K, K),
            mode=mode, phi_sim=float(phi_sim), n_actions=int(n_actions or 0),
            obs_shape=[int(x) for x in (obs_shape or [obs.reshape(K, -1).shape[-1]])],
            action_names=list(action_names or []), proj=[int(x) for x in (proj or [])],
            whiten=whiten.float() if whiten is not None else torch.zeros(0, steps.shape[-1]),
            dictionary_steps=d_steps.float(), dictionary_scores=d_scores.float(), step_input=str(step_input),
            batch_size=[],
        )

    # ---------------------------------------------------------------- queries
    @property
    def num_nodes(self) -> int:
        return int(self.steps.shape[0])

    @property
    def height(self) -> int:
        """Tree height h (0 when only the root is in the tree)."""
        return int(self.depth.max()) if self.num_nodes else 0

    @property
    def num_edges(self) -> int:
        return int(self.adjacency.sum())

    @property
    def encoder(self) -> StepEncoder:
        """The :class:`~vacerl_rl.causal.steps.StepEncoder` the graph's steps were made with."""
        return StepEncoder(self.n_actions or None, self.step_input, tuple(self.proj_spec),
                           self.whiten if self.whiten.shape[0] else None)

    def encode(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor | None = None) -> torch.Tensor:
        """Step vectors of raw ``(obs [N, ...], action [N])`` in the graph's space (:attr:`encoder`);
        a ``"delta"`` graph also needs ``next_obs``."""
        return self.encoder.encode(obs, action, next_obs)

    def raw_steps(self) -> torch.Tensor:
        """``[K, D]``: the node step vectors before whitening (``steps`` itself without ``whiten``)."""
        return self.encoder.unwhiten(self.steps)

    def whiten_steps(self, steps: torch.Tensor) -> torch.Tensor:
        """Step vectors standardised as the graph's ``steps`` are (unchanged without ``whiten``)."""
        return self.encoder.whiten_steps(steps)

    @property
    def proj_spec(self) -> list[int]:
        """``[obs_dim, dim, seed]`` of the observation encoding, ``[]`` for raw observations."""
        p = self.proj
        p = p.tolist() if isinstance(p, torch.Tensor) else list(p)
        return [int(x) for x in p]

    def match(self, steps: torch.Tensor) -> torch.Tensor:
        """The map I: node index of each step vector in ``steps`` ``[N, D]``, or -1."""
        return _match(steps.reshape(-1, steps.shape[-1]).float(), self.steps, self.mode, self.phi_sim,
                      self.n_actions or None).reshape(steps.shape[:-1])

    def tree_edges(self) -> list[tuple[int, int]]:
        """(cause, effect) pairs of the tree: each node's edge to a node one level closer to the root."""
        out = []
        for i in range(self.num_nodes):
            d = int(self.depth[i])
            if d <= 0:
                continue
            for j in range(self.num_nodes):
                if int(self.depth[j]) == d - 1 and bool(self.adjacency[j, i]):
                    out.append((i, j))
                    break
        return out

    # ---------------------------------------------------------------- serialisation
    def to_dict(self) -> dict:
        return {
            "steps": self.steps.tolist(), "obs": self.obs.tolist(), "actions": self.actions.tolist(),
            "scores": [float(s) if torch.isfinite(s) else "inf" for s in self.scores],
            "adjacency": self.adjacency.int().tolist(), "depth": self.depth.tolist(),
            "eta": self.eta.tolist(), "mode": self.mode, "phi_sim": self.phi_sim,
            "n_actions": int(self.n_actions), "obs_shape": [int(x) for x in self.obs_shape],
            "action_names": list(self.action_names), "proj": self.proj_spec, "whiten": self.whiten.tolist(),
            "step_input": self.step_input,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, d: dict) -> "CausalGraph":
        K = len(d["steps"])
        dim = len(d["steps"][0]) if K else 0
        obs_dim = len(d["obs"][0]) if K else 0
        scores = torch.tensor([float("inf") if s == "inf" else s for s in d["scores"]], dtype=torch.float32)
        return cls(
            steps=torch.tensor(d["steps"], dtype=torch.float32).reshape(K, dim),
            obs=torch.tensor(d["obs"], dtype=torch.float32).reshape(K, obs_dim),
            actions=torch.tensor(d["actions"]), scores=scores.reshape(K),
            adjacency=torch.tensor(d["adjacency"], dtype=torch.bool).reshape(K, K),
            depth=torch.tensor(d["depth"], dtype=torch.long).reshape(K),
            eta=torch.tensor(d["eta"], dtype=torch.float32).reshape(K, K), mode=d["mode"],
            phi_sim=float(d["phi_sim"]), n_actions=int(d["n_actions"]), obs_shape=list(d["obs_shape"]),
            action_names=list(d.get("action_names", [])), proj=list(d.get("proj", [])),
            whiten=torch.tensor(d.get("whiten", []), dtype=torch.float32).reshape(-1, dim),
            dictionary_steps=torch.zeros(0, dim), dictionary_scores=torch.zeros(0),
            step_input=str(d.get("step_input", "observation")), batch_size=[],
        )

    @classmethod
    def from_json(cls, s: str) -> "CausalGraph":
        return cls.from_dict(json.loads(s))

    def save(self, path: str | os.PathLike) -> None:
        Path(path).write_text(self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "CausalGraph":
        return cls.from_json(Path(path).read_text())

    def node_label(self, i: int) -> str:
        if i == 0:
            return "goal (root)"
        if self.n_actions:
            a = int(self.actions[i])
            name = self.action_names[a] if a < len(self.action_names) else f"a={a}"
        else:
            name = "a=" + ",".join(f"{x:.2f}" for x in self.actions[i].tolist())
        o = self.obs[i]
        where = ""
        if o.numel() and bool(((o == 0) | (o == 1)).all()) and int(o.sum()) == 1:  # one-hot (FrozenLake)
            where = f" at cell {int(o.argmax())}"
        return f"#{i} {name}{where} s={float(self.scores[i]):.3f}"

    def tree_text(self) -> str:
        """The causal tree as indented text, one node a line, each under the node it causes.

        A line reads ``#k <action> [at cell c] s=<score>``: ``#k`` is the node's index in the graph
        (0 is the goal step, the root), the action is its label (``action_names``; ``a=<index>``
        without them), ``at cell c`` the one-hot cell of a FrozenLake observation, and ``s`` the
        node's Phase 1 score. Nodes outside the tree are not listed.

        Examples:
            >>> g = CausalGraph.from_nodes(torch.eye(3), torch.eye(3)[:, :2], torch.tensor([0, 1, 0]),
            ...                            torch.tensor([1.0, 0.3, 0.4]), torch.tensor([[0, 1, 0], [0, 0, 1],
            ...                            [0, 0, 0]], dtype=torch.bool), "exact", 2)
            >>> print(g.tree_text())
            goal (root)
              #1 a=1 at cell 1 s=0.300
                #2 a=0 s=0.400
        """
        children: dict[int, list[int]] = {}
        for child, parent in self.tree_edges():
            children.setdefault(parent, []).append(child)
        lines: list[str] = []

        def walk(i: int, indent: int) -> None:
            lines.append("  " * indent + self.node_label(i))
            for c in children.get(i, []):
                walk(c, indent + 1)

        walk(0, 0)
        return "\n".join(lines)

    def to_dot(self) -> str:
        """Graphviz source: every learned edge; tree edges bold, nodes outside the tree grey."""
        lines = ["digraph causal {", "  rankdir=BT;"]
        for i in range(self.num_nodes):
            style = "" if int(self.depth[i]) >= 0 else ", color=grey, fontcolor=grey"
            lines.append(f'  n{i} [label="{self.node_label(i)}\\ndepth {int(self.depth[i])}"{style}];')
        tree = set(self.tree_edges())
        for i, j in self.adjacency.nonzero().tolist():
            bold = ", penwidth=2" if (j, i) in tree else ", style=dashed"
            lines.append(f"  n{j} -> n{i} [label=\"{torch.sigmoid(self.eta[i, j]):.2f}\"{bold}];")
        lines.append("}")
        return "\n".join(lines)

    def draw(self, path: str | os.PathLike, max_nodes: int = 24) -> None:
        """Draws the causal tree to a PNG: one row per depth (the root on top), each node with its label and, for
        image observations (MiniGrid's 7×7×3 view), the observation drawn with MiniGrid's tiles
        (:func:`~vacerl_rl.envs.render.render_minigrid_view`)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        in_tree = [i for i in range(self.num_nodes) if int(self.depth[i]) >= 0][:max_nodes]
        levels: dict[int, list[int]] = {}
        for i in in_tree:
            levels.setdefault(int(self.depth[i]), []).append(i)
        ncol = max(len(v) for v in levels.values()) if levels else 1
        nrow = max(len(levels), 1)
        fig = plt.figure(figsize=(2.2 * ncol + 1, 2.4 * nrow))
        pos = {}
        for d, nodes in sorted(levels.items()):
            for k, i in enumerate(nodes):
                x = (k + 0.5) / ncol
                y = 1 - (d + 0.5) / nrow
                pos[i] = (x, y)
                image = len(self.obs_shape) == 3 and int(self.obs_shape[-1]) == 3 and not self.proj_spec
                ax = fig.add_axes([x - 0.35 / ncol, y - 0.3 / nrow, 0.7 / ncol, 0.6 / nrow])
                side = int(round(self.obs[i].numel() ** 0.5))
                if image:  # MiniGrid's 7×7×3 view, drawn with MiniGrid's tiles
                    from vacerl_rl.envs.render import render_minigrid_view

                    ax.imshow(render_minigrid_view(self.obs[i].reshape([int(x) for x in self.obs_shape]).numpy()))
                elif side * side == self.obs[i].numel() and len(self.obs_shape) == 1:  # FrozenLake one-hot
                    ax.imshow(self.obs[i].reshape(side, side).numpy(), cmap="Blues", vmin=0, vmax=1)
                else:
                    ax.imshow(self.obs[i].reshape(1, -1).numpy(), cmap="viridis", aspect="auto")
                ax.set_xticks([]), ax.set_yticks([])
                ax.set_title(self.node_label(i), fontsize=8)
        overlay = fig.add_axes([0, 0, 1, 1], facecolor="none")
        overlay.set_xlim(0, 1), overlay.set_ylim(0, 1), overlay.axis("off")
        for child, parent in self.tree_edges():
            if child in pos and parent in pos:
                (x0, y0), (x1, y1) = pos[child], pos[parent]
                overlay.annotate("", xy=(x1, y1 - 0.3 / nrow), xytext=(x0, y0 + 0.32 / nrow),
                                 arrowprops=dict(arrowstyle="->", color="tab:red"))
        fig.savefig(path, dpi=90)
        plt.close(fig)
