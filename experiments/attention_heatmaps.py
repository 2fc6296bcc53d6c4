"""The attention heatmaps of the paper: Phase 1's score of every (cell, action) on FL-4x4 and MG-2.

    python experiments/attention_heatmaps.py                         # FL-4x4 10 / 100, MG-2 4 / 40
    python experiments/attention_heatmaps.py --fl 10 100 --mg 4 40 --seed 0

For each buffer size, Phase 1 as ``CausalDiscovery`` runs it (the StepTransformer of
``vacerl_rl.causal.attention`` trained with ``CausalDiscoveryConfig``'s defaults on the buffer, the
decoder's attention as the score) on a buffer of that many successful episodes: on FL-4x4 the
first successes of a uniformly random policy (the buffer of the paper's early rounds), on MG-2 the
scripted solver after random walks of up to ``--detour`` moves (env seeds 0, 1, ...). Each grid
cell is split into one small cell per action, coloured by the highest score a step with that cell
(the agent's position) and action got; the 8 highest are framed in red. Writes
``attention_heatmaps.png`` and ``attention_heatmaps.md`` (the top-8 of each panel) under ``--out``.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from vacerl_rl._torchrl_private import gym_env  # noqa: E402
from vacerl_rl.causal import CausalDiscovery, CausalDiscoveryConfig  # noqa: E402
from vacerl_rl.envs import MINIGRID_ACTIONS, make_env  # noqa: E402
from vacerl_rl.testing.scripted import pad_episodes, scripted_episodes  # noqa: E402

from table1 import head_commit  # experiments/ is on sys.path when this runs as a script  # isort: skip

log = logging.getLogger("attention_heatmaps")

FL_ACTIONS = ["left", "down", "right", "up"]
#: where each action's small cell sits in a grid cell (column, row of a 3 x 3 split): FL's moves at
#: their compass points; MiniGrid's six actions in two rows
FL_LAYOUT = {0: (0, 1), 1: (1, 2), 2: (2, 1), 3: (1, 0)}
MG_LAYOUT = {a: (a % 3, a // 3) for a in range(6)}


def fl_successes(n: int, seed: int):
    """The first ``n`` successful episodes of a random policy on FL-4x4 (``[n, L]``), with the
    agent's cell of every step (``[n, L, 2]``: column, row)."""
    env = make_env("FL-4x4", seed=seed)
    torch.manual_seed(seed)
    kept, tries = [], 0
    while len(kept) < n:
        td = env.rollout(100, break_when_any_done=True)
        tries += 1
        if bool(td[-1]["next", "success"]):
            kept.append(td)
    log.info("FL-4x4: %d successes in %d random episodes", n, tries)
    eps = pad_episodes(kept)
    cell = eps["observation"].argmax(-1)
    return eps, torch.stack([cell % 4, cell // 4], -1)


def mg_successes(n: int, detour: int):
    """``n`` scripted MG-2 successes (env seeds 0..n-1) and the agent's cell of every step, read
    by replaying each episode's actions."""
    eps = scripted_episodes("MG-2", list(range(n)), detour=detour)
    pos = torch.zeros(*eps.batch_size, 2, dtype=torch.long)
    for e in range(n):
        env = make_env("MG-2", seed=e)
        td = env.reset()
        for t in range(int(eps["mask"][e].sum())):
            pos[e, t] = torch.tensor(gym_env(env).unwrapped.agent_pos)
            td["action"] = eps["action"][e, t]
            td = env.step(td)["next"]
    return eps, pos


def phase1_scores(eps, n_actions: int, seed: int) -> torch.Tensor:
    """Phase 1's attention score of every step, ``[E, L]``: the stage's own ``("causal", "score")``
    with its default settings (no Phase 2 steps, which the score does not read)."""
    stage = CausalDiscovery(CausalDiscoveryConfig(T=1, F_s=0, Q_s=0), n_actions=n_actions, seed=seed)
    return stage(eps.select("observation", "action", "mask").clone())["causal", "score"]


def cell_scores(eps, pos, scores, width: int, height: int, n_actions: int) -> torch.Tensor:
    """The highest score of each (row, column, action), ``[height, width, n_actions]`` (0: never taken)."""
    mask = eps["mask"].bool()
    out = torch.zeros(height * width * n_actions)
    idx = (pos[..., 1] * width + pos[..., 0]) * n_actions + eps["action"].long()
    out.scatter_reduce_(0, idx[mask], scores[mask], "amax", include_self=True)
    return out.reshape(height, width, n_actions)


def draw(ax, grid: torch.Tensor, layout: dict, walls: set, labels: dict, title: str, top: int = 8) -> list:
    """One panel (``labels``: a letter per cell, e.g. the objects); returns the top-``top``
    (score, column, row, action)."""
    H, W, A = grid.shape
    vmax = float(grid.max()) or 1.0
    cmap = plt.get_cmap("viridis")
    flat = [(float(grid[r, c, a]), c, r, a) for r in range(H) for c in range(W) for a in range(A) if grid[r, c, a] > 0]
    best = sorted(flat, reverse=True)[:top]
    for r in range(H):
        for c in range(W):
            ax.add_patch(Rectangle((c, r), 1, 1, facecolor="0.35" if (c, r) in walls else "white", edgecolor="0.6"))
    for s, c, r, a in flat:
        col, row = layout[a]
        ax.add_patch(Rectangle((c + col / 3, r + row / 3), 1 / 3, 1 / 3, facecolor=cmap(s / vmax), edgecolor="none"))
    for s, c, r, a in best:
        col, row = layout[a]
        ax.add_patch(Rectangle((c + col / 3, r + row / 3), 1 / 3, 1 / 3, fill=False, edgecolor="red", linewidth=1.5))
    for (c, r), text in labels.items():
        ax.text(c + 0.83, r + 0.2, text, fontsize=7, ha="center", va="center", color="black")
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=9)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fl", type=int, nargs="*", default=[10, 100], help="FL-4x4 buffer sizes")
    ap.add_argument("--mg", type=int, nargs="*", default=[4, 40], help="MG-2 buffer sizes")
    ap.add_argument("--detour", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    panels = []
    fl_map = gym_env(make_env("FL-4x4", seed=0)).unwrapped.desc
    fl_holes = {(c, r) for r in range(4) for c in range(4) if fl_map[r][c] == b"H"}
    fl_labels = {(c, r): "G" for r in range(4) for c in range(4) if fl_map[r][c] == b"G"}
    for n in args.fl:
        eps, pos = fl_successes(n, args.seed)
        grid = cell_scores(eps, pos, phase1_scores(eps, 4, args.seed), 4, 4, 4)
        panels.append((f"FL-4x4, {n} trajectories", grid, FL_LAYOUT, fl_holes, fl_labels, FL_ACTIONS))
    if args.mg:
        mg = gym_env(make_env("MG-2", seed=0)).unwrapped
        mg.reset(seed=0)
        cells = {(c, r): mg.grid.get(c, r) for r in range(mg.height) for c in range(mg.width)}
        walls = {p for p, o in cells.items() if o is not None and o.type == "wall"}
        letters = {"door": "D", "key": "K", "ball": "B", "box": "X"}
        mg_labels = {p: letters[o.type] for p, o in cells.items() if o is not None and o.type in letters}
    for n in args.mg:
        eps, pos = mg_successes(n, args.detour)
        grid = cell_scores(eps, pos, phase1_scores(eps, 7, args.seed), mg.width, mg.height, 7)[..., :6]
        panels.append((f"MG-2, {n} trajectories", grid, MG_LAYOUT, walls, mg_labels, MINIGRID_ACTIONS[:6]))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.4), squeeze=False)
    lines = [f"# Attention heatmaps\n\n`python experiments/attention_heatmaps.py --fl {' '.join(map(str, args.fl))} "
             f"--mg {' '.join(map(str, args.mg))} --detour {args.detour} --seed {args.seed}` at {head_commit()}.\n",
             "FL-4x4 buffers: the first successes of a random policy; MG-2 buffers: the scripted solver after "
             f"random walks of up to {args.detour} moves (env seeds 0..n-1). Phase 1 with the stage's default "
             "settings; each cell's small squares are its actions, coloured by the highest score a step there got "
             "(grey: wall on MG-2, hole on FL-4x4); red frames: the top 8. Letters: FL-4x4's goal (G); the objects "
             "of MG-2's env seed 0 (D door, K key, B ball, X box; other seeds place them elsewhere). Small cells: "
             "FL-4x4's moves at their compass points; MG-2's left, right, forward (top row), pickup, drop, toggle.\n"]
    for ax, (title, grid, layout, walls, labels, names) in zip(axes[0], panels):
        best = draw(ax, grid, layout, walls, labels, title)
        lines.append(f"\n## {title}\n\n| rank | cell (column, row) | action | score |\n|---|---|---|---|")
        lines += [f"| {i + 1} | ({c}, {r}) | {names[a]} | {s:.3f} |" for i, (s, c, r, a) in enumerate(best)]
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "attention_heatmaps.png", dpi=130)
    (args.out / "attention_heatmaps.md").write_text("\n".join(lines) + "\n")
    log.info("wrote %s", args.out / "attention_heatmaps.png")


if __name__ == "__main__":
    main()
