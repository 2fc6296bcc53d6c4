"""Scripted solvers: known-good action sequences for tests and for seeding the success buffer.

:func:`solve_blocked_rooms` plans on a copy of a :class:`BlockedRoomsEnv` (MG-2 to MG-4) with
breadth-first search over (x, y, direction) and returns the actions that solve it: move the blocking
ball, take the key, open the door, drop the key, pick up the target. :func:`solve_key_corridor` does
the same on MG-1's Key Corridor. :func:`random_episodes` gives failed episodes of a random policy.
"""

from __future__ import annotations

import copy
from collections import deque

__all__ = ["FROZENLAKE_4X4_SOLUTION", "solve_blocked_rooms", "solve_key_corridor", "scripted_episodes", "random_episodes", "pad_episodes",
           "with_failures"]

#: LEFT=0, DOWN=1, RIGHT=2, UP=3 on the 4x4 map SFFF/FHFH/FFFH/HFFG
FROZENLAKE_4X4_SOLUTION = (1, 1, 2, 2, 1, 2)

_LEFT, _RIGHT, _FORWARD, _PICKUP, _DROP, _TOGGLE = range(6)
_DIRS = [(1, 0), (0, 1), (-1, 0), (0, -1)]


def _passable(env, x: int, y: int, doors: bool = False) -> bool:
    cell = env.grid.get(x, y)
    if doors and cell is not None and cell.type == "door" and not cell.is_locked:
        return True
    return cell is None or cell.can_overlap()


def _plan_to_face(env, target: tuple[int, int], forbid: set | None = None, doors: bool = False) -> list[int] | None:
    """Shortest left/right/forward sequence after which the agent faces ``target`` (``doors``:
    through closed unlocked doors, which :func:`_walk` opens on the way)."""
    forbid = forbid or set()
    start = (int(env.agent_pos[0]), int(env.agent_pos[1]), int(env.agent_dir))
    prev = {start: None}
    q = deque([start])
    while q:
        x, y, d = s = q.popleft()
        dx, dy = _DIRS[d]
        if (x + dx, y + dy) == tuple(target):
            acts = []
            while prev[s] is not None:
                s, a = prev[s]
                acts.append(a)
            return acts[::-1]
        nxt = [((x, y, (d - 1) % 4), _LEFT), ((x, y, (d + 1) % 4), _RIGHT)]
        fx, fy = x + dx, y + dy
        if _passable(env, fx, fy, doors) and (fx, fy) not in forbid:
            nxt.append(((fx, fy, d), _FORWARD))
        for ns, a in nxt:
            if ns not in prev:
                prev[ns] = (s, a)
                q.append(ns)
    return None


def _do(env, actions: list[int], out: list[int]) -> None:
    for a in actions:
        env.step(a)
        out.append(a)


def _walk(env, target, action: int, out: list[int]) -> None:
    """Faces ``target`` through closed doors (toggling each one first), then takes ``action``."""
    plan = _plan_to_face(env, target, doors=True)
    if plan is None:
        raise RuntimeError(f"no path to face {target}")
    for a in plan:
        if a == _FORWARD:
            front = env.grid.get(*env.front_pos)
            if front is not None and front.type == "door" and not front.is_open:
                _do(env, [_TOGGLE], out)
        _do(env, [a], out)
    _do(env, [action], out)


def _face_and(env, target, action: int, out: list[int], forbid: set | None = None) -> None:
    plan = _plan_to_face(env, target, forbid)
    if plan is None:
        raise RuntimeError(f"no path to face {target}")
    _do(env, plan + [action], out)


def _drop_somewhere(env, avoid: set, must_reach: list, out: list[int]) -> None:
    """Drops the carried object on a reachable empty cell not in ``avoid`` that leaves every cell of
    ``must_reach`` faceable."""
    from minigrid.core.world_object import Wall

    w, h = env.grid.width, env.grid.height
    cands = []
    for x in range(1, w - 1):
        for y in range(1, h - 1):
            if env.grid.get(x, y) is None and (x, y) not in avoid and (x, y) != tuple(env.agent_pos):
                plan = _plan_to_face(env, (x, y), forbid={(x, y)})
                if plan is not None:
                    cands.append((len(plan), x, y, plan))
    must_reach = [t for t in must_reach if _plan_to_face(env, t) is not None]
    for _, x, y, plan in sorted(cands):
        env.grid.set(x, y, Wall())
        ok = all(_plan_to_face(env, t) is not None for t in must_reach)
        env.grid.set(x, y, None)
        if ok:
            _do(env, plan + [_DROP], out)
            return
    raise RuntimeError("nowhere to drop")


def solve_blocked_rooms(env) -> list[int]:
    """Returns an action sequence that solves a freshly reset MG-2 / MG-3 / MG-4 layout.

    Args:
        env: the *unwrapped* :class:`~vacerl_rl.envs.BlockedRoomsEnv`, right after ``reset``. It is
            not modified (the plan runs on a deep copy).

    Returns:
        The actions (MiniGrid indices 0..5); replaying them on the same env solves it.
    """
    sim = copy.deepcopy(env)
    out: list[int] = []
    door_fronts = {(d.cur_pos[0] - 1, d.cur_pos[1]) for d in sim.doors}
    door_cells = {tuple(d.cur_pos) for d in sim.doors}
    for door, ball, key in zip(sim.doors, sim.blockers, sim.keys):
        front = (door.cur_pos[0] - 1, door.cur_pos[1])
        _face_and(sim, front, _PICKUP, out)  # lift the ball off the door
        _drop_somewhere(sim, door_fronts | door_cells | {tuple(key.cur_pos)},
                        [tuple(key.cur_pos), front], out)
        _face_and(sim, tuple(key.cur_pos), _PICKUP, out)
        _face_and(sim, tuple(door.cur_pos), _TOGGLE, out)
        if sim.grid.get(*door.cur_pos).is_locked:
            raise RuntimeError("door did not open")
        rest = [tuple(sim.obj.cur_pos)] + [(d.cur_pos[0] - 1, d.cur_pos[1]) for d in sim.doors[1:]]
        rest += [tuple(b.cur_pos) for b in sim.blockers] + [tuple(k.cur_pos) for k in sim.keys if k is not key]
        _drop_somewhere(sim, door_fronts | door_cells, rest, out)
    _face_and(sim, tuple(sim.obj.cur_pos), _PICKUP, out)
    if sim.carrying is not sim.obj:
        raise RuntimeError("target not picked up")
    return out


def solve_key_corridor(env) -> list[int]:
    """Returns an action sequence that solves MG-1's Key Corridor from the env's current state:
    take the key, open the locked door, drop the key, pick up the ball.

    Args:
        env: the *unwrapped* :class:`~vacerl_rl.envs.KeyCorridorUnitRewardEnv`; not modified.
    """
    from minigrid.core.world_object import Door, Key

    sim = copy.deepcopy(env)
    cells = [(x, y, sim.grid.get(x, y)) for x in range(sim.grid.width) for y in range(sim.grid.height)]
    key = next((x, y) for x, y, c in cells if isinstance(c, Key))
    door = next((x, y) for x, y, c in cells if isinstance(c, Door) and c.is_locked)
    out: list[int] = []
    _walk(sim, key, _PICKUP, out)
    _walk(sim, door, _TOGGLE, out)
    _drop_somewhere(sim, {door}, [tuple(sim.obj.cur_pos)], out)
    _walk(sim, tuple(sim.obj.cur_pos), _PICKUP, out)
    if sim.carrying is not sim.obj:
        raise RuntimeError("target not picked up")
    return out


def scripted_episodes(task: str, seeds: list[int], detour: int = 0):
    """Successful episodes of the scripted solver as a padded ``[E, L]`` TensorDict.

    Keys: ``"observation"``, ``"action"``, ``"mask"`` (the input of
    :class:`~vacerl_rl.causal.CausalDiscovery`) and ``("next", "observation")``. One episode per seed of
    ``make_env(task, seed=s)``.

    Args:
        task: a MiniGrid task id (``"MG-1"`` to ``"MG-4"``).
        seeds: env seeds.
        detour: before the plan, up to this many random turns and forward moves (their number
            uniform in ``[0, detour]``, drawn with ``torch.Generator().manual_seed(seed)``): the
            long wandering successes of a late buffer. Walk and plan must fit in the task's
            episode length, or the episode fails and this raises.
    """
    import torch

    from vacerl_rl._torchrl_private import gym_env
    from vacerl_rl.envs.registry import make_env

    rollouts = []
    for seed in seeds:
        env = make_env(task, seed=seed)
        td = env.reset()
        g = torch.Generator().manual_seed(seed)
        wander = [int(a) for a in torch.randint(3, (int(torch.randint(detour + 1, (), generator=g)),), generator=g)]
        parts = []
        if wander:  # left, right, forward: nothing is picked up, dropped or opened
            parts.append(_play(env, td, iter(wander).__next__, len(wander)))
            td = parts[-1][-1]["next"]
        unwrapped = gym_env(env).unwrapped
        plan = solve_key_corridor(unwrapped) if task == "MG-1" else solve_blocked_rooms(unwrapped)
        parts.append(_play(env, td, iter(plan).__next__, len(plan)))
        if not bool(parts[-1][-1]["next", "success"]):
            raise RuntimeError(f"the scripted plan did not solve {task} seed {seed}")
        rollouts.append(torch.cat(parts))
    return pad_episodes(rollouts)


def random_episodes(task: str, seeds: list[int], max_steps: int | None = None):
    """Episodes of a uniformly random policy, one per seed, kept only where they fail.

    The failed-episode counterpart of :func:`scripted_episodes` (the contrast scores and
    ``causal.scm_failures`` read them): the same keys plus ``"success"`` (False). An episode that
    reaches the goal by chance is dropped.

    Args:
        task: a task id.
        seeds: env seeds; the action draws use ``torch.Generator().manual_seed(seed)``.
        max_steps: episode length (default: the task's).
    """
    import torch

    from vacerl_rl.envs.registry import make_env

    rollouts = []
    for seed in seeds:
        env = make_env(task, seed=seed, max_steps=max_steps)
        n = int(env.action_spec.space.n)
        g = torch.Generator().manual_seed(seed)
        steps = _play(env, env.reset(), lambda: torch.randint(n, (), generator=g), None)
        if not bool(steps[-1]["next", "success"]):
            rollouts.append(steps)
    out = pad_episodes(rollouts)
    out["success"] = torch.zeros(out.batch_size, dtype=torch.bool)
    return out


def _play(env, td, next_action, n: int | None):
    """``env.rollout`` from ``td`` (no reset) with the actions ``next_action()`` returns, for ``n``
    steps or (``None``) until the episode ends; the ``[T]`` steps as the rollout gives them."""
    import torch
    from tensordict.nn import TensorDictModule

    def act(_obs):
        a = next_action()
        return a if isinstance(a, torch.Tensor) else torch.tensor(a)

    policy = TensorDictModule(act, in_keys=["observation"], out_keys=["action"])
    return env.rollout(n if n is not None else 1 << 30, policy, auto_reset=False, tensordict=td,
                       break_when_any_done=True)


def pad_episodes(rollouts: list):
    """``[T_i]`` TensorDicts of ``"observation"``, ``"action"`` and ``("next", "observation")`` as
    one padded ``[E, L]`` TensorDict with ``"observation"``, ``"action"``, ``("next", "observation")``
    and ``"mask"``."""
    import torch
    from tensordict import TensorDict, pad_sequence

    rollouts = [r.select("observation", "action", ("next", "observation")) for r in rollouts]
    out = pad_sequence(rollouts)  # zeros after each episode's end: [E, L]
    L = out.batch_size[1]
    mask = torch.arange(L)[None] < torch.tensor([r.shape[0] for r in rollouts])[:, None]
    return TensorDict({"observation": out["observation"], "action": out["action"],
                       "next": {"observation": out["next", "observation"]}, "mask": mask},
                      batch_size=[len(rollouts), L])


def with_failures(successes, failures):
    """Successful and failed ``[E, L]`` episode sets as one, padded to the wider of the two, with
    ``"success"`` (``[E, L]``, per episode): the input of a
    :class:`~vacerl_rl.causal.CausalDiscovery` that reads failed episodes.

    Examples:
        >>> from vacerl_rl.testing import synthetic_episodes
        >>> s = synthetic_episodes([[(1, 0)]], (3, 2), 2, seed=0)
        >>> f = synthetic_episodes([[(1, 0)]], (3, 2), 0, n_failures=3, noise_per_episode=(9, 9), seed=1)
        >>> out = with_failures(s, f)
        >>> out.batch_size, out["success"][:, 0].tolist()
        (torch.Size([5, 9]), [True, True, False, False, False])
    """
    import torch
    from tensordict import pad as pad_td

    L = max(successes.batch_size[1], failures.batch_size[1])

    def pad(td):  # zeros after the last step, to L steps
        return pad_td(td, [0, 0, 0, L - td.batch_size[1]])

    successes = successes.clone()
    successes["success"] = torch.ones(successes.batch_size, dtype=torch.bool)
    failures = failures.clone()
    failures["success"] = torch.zeros(failures.batch_size, dtype=torch.bool)
    return torch.cat([pad(successes), pad(failures)], 0)
