"""The private torchrl attributes behind exact resume (vacerl_rl/_torchrl_private.py): if a torchrl
upgrade renames them, this fails here, not as a silently inexact resume."""

import gymnasium as gym
from tensordict import TensorDictBase
from torchrl.collectors import Collector

from vacerl_rl._torchrl_private import collector_carrier, gym_env, set_collector_carrier, set_gym_env
from vacerl_rl.envs import make_env


def test_collector_carries_a_tensordict_between_batches():
    env = make_env("FL-4x4", seed=0)
    col = Collector(env, None, frames_per_batch=16, total_frames=32)
    it = iter(col)
    next(it)
    carrier = collector_carrier(col)
    assert isinstance(carrier, TensorDictBase) and "observation" in carrier.keys()
    set_collector_carrier(col, carrier.clone())
    assert collector_carrier(col) is not carrier
    col.shutdown()


def test_gym_env_behind_the_wrapper():
    env = make_env("FL-4x4", seed=0)
    inner = gym_env(env)
    assert isinstance(inner, gym.Env)
    set_gym_env(env, inner)
    assert gym_env(env) is inner
    vec = make_env("FL-4x4", seed=0, num_envs=2)
    assert isinstance(gym_env(vec), gym.vector.VectorEnv)


def test_ray_weight_sync_wait_is_settable():
    from datetime import timedelta

    from vacerl_rl._torchrl_private import ray_weight_sync_timeout, set_ray_weight_sync_timeout

    before = ray_weight_sync_timeout()
    assert isinstance(before, timedelta)
    try:
        set_ray_weight_sync_timeout(123.0)
        assert ray_weight_sync_timeout() == timedelta(seconds=123)
    finally:
        set_ray_weight_sync_timeout(before.total_seconds())


def test_partial_reset_mask_and_empty_buffer_state():
    import torch
    from tensordict import TensorDict
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from vacerl_rl._torchrl_private import buffer_state_holds_data, reset_mask

    td = TensorDict({"_reset": torch.tensor([[True], [False]])}, [2])
    assert reset_mask(td).reshape(-1).tolist() == [True, False]
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(4))
    assert not buffer_state_holds_data(rb.state_dict())
    rb.extend(TensorDict({"x": torch.zeros(2)}, [2]))
    assert buffer_state_holds_data(rb.state_dict())


def test_time_limit_step_counter():
    from vacerl_rl._gym_private import elapsed_steps, set_elapsed_steps, time_limits

    env = gym.make("FrozenLake-v1", max_episode_steps=7)
    env.reset(seed=0)
    env.step(0)
    (limit,) = time_limits(env)
    assert elapsed_steps(limit) == 1
    set_elapsed_steps(limit, 5)
    assert elapsed_steps(limit) == 5


def test_inductor_says_whether_it_finds_its_cpp_compiler():
    import torch._inductor.config as inductor_config
    import torch._inductor.cpp_builder as cpp_builder

    from vacerl_rl._torchrl_private import have_cpp_compiler

    assert isinstance(have_cpp_compiler(), bool)
    cpp_builder.cpp_compiler_search.cache_clear()
    try:
        with inductor_config.patch({"cpp.cxx": ("/nonexistent/c++",)}):
            assert have_cpp_compiler() is False
    finally:
        cpp_builder.cpp_compiler_search.cache_clear()
