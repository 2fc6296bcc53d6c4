import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from vacerl_rl._torchrl_private import gym_env
from vacerl_rl.envs import TASKS, BlockedRoomsEnv, make_env
from vacerl_rl.testing.scripted import FROZENLAKE_4X4_SOLUTION, solve_blocked_rooms

EXPECTED_OBS = {
    "FL-4x4": (16,), "FL-8x8": (64,), "MG-1": (7, 7, 3), "MG-2": (7, 7, 3), "MG-3": (7, 7, 3),
    "MG-4": (7, 7, 3), "MG-2-vec": (147,), "MH-1": (9, 9, 16), "MH-2": (9, 9, 16),
    "MH-3": (9, 9, 16), "MH-4": (9, 9, 16), "FetchReach": (10,), "FetchPush": (25,),
    "FetchPickAndPlace": (25,),
}
EXPECTED_ACTIONS = {"FL": 4, "MG": 6, "MH": 8}


@pytest.mark.parametrize("task", list(TASKS))
def test_specs(task):
    env = make_env(task, seed=0)
    check_env_specs(env)
    obs = env.observation_spec["observation"]
    assert tuple(obs.shape) == EXPECTED_OBS[task]
    assert obs.dtype == torch.float32
    assert env.observation_spec["success"].dtype == torch.bool
    if TASKS[task].discrete:
        assert env.action_spec.dtype == torch.int64
        assert env.action_spec.space.n == EXPECTED_ACTIONS[task[:2]]
    else:
        assert tuple(env.action_spec.shape) == (4,)
        assert tuple(env.observation_spec["desired_goal"].shape) == (3,)


@pytest.mark.parametrize("task", ["FL-4x4", "MG-2", "MH-1"])
def test_specs_noisy_tv(task):
    env = make_env(task, seed=0, noisy_tv=True)
    check_env_specs(env)
    assert env.action_spec.space.n == EXPECTED_ACTIONS[task[:2]] + 1


def test_unknown_task_lists_valid_ids():
    with pytest.raises(ValueError) as e:
        make_env("MG-9", seed=0)
    assert "MG-9" in str(e.value) and "FL-4x4" in str(e.value) and "FetchPush" in str(e.value)


def _unwrapped(env):
    return gym_env(env).unwrapped


def _grid_objects(un, kind):
    return [c for c in un.grid.grid if c is not None and c.type == kind]


@pytest.mark.parametrize("task,rooms,interior,max_steps", [("MG-2", 2, 2, 500), ("MG-3", 2, 3, 1000),
                                                           ("MG-4", 3, 2, 5000)])
def test_blocked_layouts(task, rooms, interior, max_steps):
    for seed in range(5):
        env = make_env(task, seed=seed)
        env.reset()
        un = _unwrapped(env)
        assert isinstance(un, BlockedRoomsEnv)
        assert un.num_cols == rooms and un.room_size == interior + 2 and un.max_steps == max_steps
        doors = _grid_objects(un, "door")
        assert len(doors) == rooms - 1 and all(d.is_locked for d in doors)
        for door in doors:
            x, y = door.cur_pos
            blocker = un.grid.get(x - 1, y)
            assert blocker is not None and blocker.type == "ball"
        key_colors = [k.color for k in _grid_objects(un, "key")]
        for door in doors:
            assert door.color in key_colors
        boxes = _grid_objects(un, "box")
        assert len(boxes) == 1 and boxes[0].color == "blue"
        assert boxes[0].cur_pos[0] > max(d.cur_pos[0] for d in doors)  # in the rightmost room
        if task == "MG-3":
            assert len(_grid_objects(un, "ball")) == 2  # blocker + distractor
            assert len(_grid_objects(un, "key")) == 2  # door key + distractor
            assert len(un.distractor_objs) == 2
        assert gym_env(env)._max_episode_steps == max_steps


def test_mg1_layout():
    env = make_env("MG-1", seed=0)
    env.reset()
    un = _unwrapped(env)
    assert un.num_rows == 1 and un.room_size == 3 and un.max_steps == 270
    assert any(d.is_locked for d in _grid_objects(un, "door"))


def _replay(env, actions):
    td = env.reset()
    succ, done = [], []
    for a in actions:
        td["action"] = torch.tensor(a)
        td = env.step(td)
        succ.append(bool(td["next", "success"]))
        done.append(bool(td["next", "done"]))
        td = td["next"]
    return succ, done, td


def test_scripted_mg2_success_on_last_step():
    for seed in (0, 3, 8):
        env = make_env("MG-2", seed=seed)
        env.reset()
        plan = solve_blocked_rooms(_unwrapped(env))
        env = make_env("MG-2", seed=seed)
        succ, done, _ = _replay(env, plan)
        assert succ[-1] and not any(succ[:-1])
        assert done[-1] and not any(done[:-1])


def test_scripted_frozenlake_success_on_last_step():
    env = make_env("FL-4x4", seed=0)
    succ, done, td = _replay(env, FROZENLAKE_4X4_SOLUTION)
    assert succ == [False] * 5 + [True]
    assert done[-1]
    assert float(td["episode_reward"]) == 1.0


def test_frozenlake_hole_is_not_success():
    env = make_env("FL-4x4", seed=0)
    succ, done, _ = _replay(env, [2, 1])  # (0,1) then (1,1): a hole
    assert done[-1] and not any(succ)


@pytest.mark.parametrize("noisy_tv", [False, True])
@pytest.mark.parametrize("task", ["FL-4x4", "MG-2", "MH-1"])
def test_task_action_names_label_every_action(task, noisy_tv):
    from vacerl_rl.envs import task_action_names

    n = make_env(task, seed=0, noisy_tv=noisy_tv).action_spec.space.n
    names = task_action_names(TASKS[task].family, n, noisy_tv)
    assert len(names) == n and len(set(names)) == n
    assert (names[-1] == "watch TV") == noisy_tv
    if task == "MG-2":
        assert names[3] == "pickup"  # MiniGrid's own action order


@pytest.mark.parametrize("task,tv", [("MG-2", 6), ("FL-4x4", 4)])
def test_noisy_tv(task, tv):
    env = make_env(task, seed=0, noisy_tv=True)
    td = env.reset()
    un = _unwrapped(env)
    pos = un.agent_pos if hasattr(un, "agent_pos") else un.s
    pos = tuple(np.atleast_1d(pos))
    noise = []
    for _ in range(40):
        td["action"] = torch.tensor(tv)
        td = env.step(td)
        noise.append(td["next", "observation"])
        assert not bool(td["next", "done"])
        td = td["next"]
    noise = torch.stack(noise)
    assert abs(float(noise.mean())) < 0.1
    assert abs(float(noise.std()) - 1.0) < 0.1
    pos_after = un.agent_pos if hasattr(un, "agent_pos") else un.s
    assert tuple(np.atleast_1d(pos_after)) == pos
    assert int(td["step_count"]) == 40


def test_noisy_tv_steps_count_towards_limit():
    env = make_env("FL-4x4", seed=0, noisy_tv=True, max_steps=10)
    td = env.reset()
    for i in range(10):
        td["action"] = torch.tensor(4)
        td = env.step(td)
        assert bool(td["next", "truncated"]) == (i == 9)
        td = td["next"]


@pytest.mark.parametrize("task", ["MG-2", "MG-1", "FL-4x4", "MH-1"])
def test_seeding(task):
    a = make_env(task, seed=1).reset()["observation"]
    b = make_env(task, seed=1).reset()["observation"]
    assert torch.equal(a, b)
    if task.startswith("MG"):
        maps = {str(_layout(task, s)) for s in range(4)}
        assert len(maps) > 1


def _layout(task, seed):
    env = make_env(task, seed=seed)
    env.reset()
    return _unwrapped(env).grid.encode().tobytes()


@pytest.mark.parametrize("task", ["FL-4x4", "MG-2", "MH-1"])
def test_vectorised_env_replays_the_single_envs(task):
    """``num_envs=N``: one batched env whose env i is ``make_env(task, seed=seed + i)``, step for step,
    with torchrl's partial resets (a finished env restarts; the others carry on)."""
    n, T = 3, 120
    check_env_specs(make_env(task, seed=5, num_envs=n, max_steps=40))
    venv = make_env(task, seed=5, num_envs=n, max_steps=40)
    assert venv.batch_size == torch.Size([n])
    assert venv.observation_spec["success"].shape == (n,)
    g = torch.Generator().manual_seed(0)
    actions = torch.randint(int(venv.action_spec.space.n), (T, n), generator=g)
    td = venv.reset()
    out = []
    for t in range(T):
        td["action"] = actions[t]
        step, td = venv.step_and_maybe_reset(td)
        out.append(step.clone())
    vec = torch.stack(out, 1)  # [n, T]
    for i in range(n):
        env = make_env(task, seed=5 + i, max_steps=40)
        td = env.reset()
        for t in range(T):
            td["action"] = actions[t, i]
            step, td = env.step_and_maybe_reset(td)
            assert torch.equal(step["observation"], vec[i, t]["observation"]), (i, t)
            for key in ["reward", "done", "success", "step_count"]:
                assert torch.equal(step["next", key], vec[i, t]["next", key]), (key, i, t)
    assert bool(vec["next", "done"].any())  # the comparison crossed at least one reset


def test_vectorised_env_flags_success_in_the_right_env():
    venv = make_env("FL-4x4", seed=0, num_envs=2)
    td = venv.reset()
    for t, a in enumerate(FROZENLAKE_4X4_SOLUTION):
        td["action"] = torch.tensor([a, 0])  # env 0 solves the lake, env 1 walks into the left wall
        td = venv.step(td)
        assert td["next", "success"].tolist() == [t == len(FROZENLAKE_4X4_SOLUTION) - 1, False]
        td = td["next"]
    with pytest.raises(ValueError, match="num_envs must be >= 1, got 0"):
        make_env("FL-4x4", num_envs=0)


def test_scripted_mg1_and_detours_end_in_success():
    from vacerl_rl.testing.scripted import scripted_episodes

    eps = scripted_episodes("MG-1", [0, 1, 2], detour=40)
    plain = scripted_episodes("MG-1", [0, 1, 2])
    lengths, plain_lengths = eps["mask"].sum(-1), plain["mask"].sum(-1)
    assert (lengths >= plain_lengths).all() and (lengths > plain_lengths).any()
    # the last real step of each episode is the pickup of the ball (MiniGrid action 3)
    assert eps["action"][torch.arange(3), lengths - 1].tolist() == [3, 3, 3]


def test_random_episodes_are_failures_of_full_length():
    from vacerl_rl.testing.scripted import random_episodes

    eps = random_episodes("MG-2", [5, 6], max_steps=30)
    assert eps.batch_size[0] == 2 and not eps["success"].any()
    assert eps["mask"].sum(-1).tolist() == [30, 30]


def test_minigrid_view_is_drawn_with_minigrid_tiles():
    import numpy as np

    from vacerl_rl.envs.render import render_minigrid_view

    view = np.zeros((7, 7, 3))
    view[..., 0] = 1  # empty cells
    view[3, 5] = (5, 4, 0)  # a yellow key in front of the agent
    img = render_minigrid_view(view, tile_size=8)
    key_tile = img[5 * 8:6 * 8, 3 * 8:4 * 8].reshape(-1, 3).astype(int)
    yellow = (key_tile[:, 0] > 200) & (key_tile[:, 1] > 200) & (key_tile[:, 2] < 80)
    assert yellow.any()
    empty_tile = img[5 * 8:6 * 8, 0:8].reshape(-1, 3).astype(int)
    assert not ((empty_tile[:, 0] > 200) & (empty_tile[:, 1] > 200) & (empty_tile[:, 2] < 80)).any()



def test_minihack_symbols_are_unit_codes_whose_cosine_counts_equal_cells():
    import nle.nethack as nethack

    env = make_env("MH-2", seed=0, num_envs=2)  # glyphs_crop, the default
    check_env_specs(env)
    codes = gym_env(env).envs[0].get_wrapper_attr("codes")
    assert codes.shape == (nethack.MAX_GLYPH + 1, 16)
    td = env.rollout(30, break_when_any_done=False)
    obs = td["observation"]
    assert obs.shape == (2, 30, 9, 9, 16) and obs.dtype == torch.float32
    torch.testing.assert_close(obs.norm(dim=-1), torch.ones(2, 30, 9, 9))  # every cell one unit code
    # the agent's own glyph sits at the centre of its crop in every step
    assert torch.equal(obs[..., 4, 4, :], obs[0, 0, 4, 4].expand(2, 30, 16))
    # the cosine of two views is the share of equal cells, off by at most the share of differing
    # cells times the largest inner product of two codes in them
    views = obs.reshape(60, 81, 16)
    equal = (views - views[0]).abs().amax(-1).lt(1e-6).float().mean(-1)
    cos = torch.nn.functional.cosine_similarity(views.reshape(60, -1), views[0].reshape(1, -1), dim=-1)
    ids = torch.unique(views.reshape(-1, 16), dim=0)
    inner = (ids @ ids.T - torch.eye(len(ids))).abs().max()
    assert (equal < 0.9).sum() >= 10 and 0 < inner < 1
    assert ((cos - equal).abs() <= (1 - equal) * inner + 1e-5).all()
    assert ((cos - equal).abs()[equal == 1] < 1e-5).all()
    assert TASKS["MH-2"].obs_kind_for("glyphs_crop") == "grid" and TASKS["MG-2"].obs_kind_for("glyphs_crop") == "grid"
    assert TASKS["MH-2"].obs_kind_for("pixel_crop") == "pixels"
    assert make_env("MH-2", seed=0, minihack_obs_key="pixel_crop").observation_spec["observation"].shape == (36, 36, 3)
