"""Where a PPO run's frames are collected: in the training process, in local worker processes, or
on a Ray cluster (``collector.backend``; docs/design.md, "Collection").

Every backend is a torchrl collector that yields batches of layout ``[algo.num_envs, algo.n_steps]``:

| backend | torchrl collector | envs |
|---|---|---|
| ``local`` | ``Collector`` over one batched env | ``num_envs`` envs stepped as one batch in the training process |
| ``multi`` | ``MultiSyncCollector`` (``cat_results="stack"``) | one worker process per env on this machine |
| ``ray`` | ``RayCollector`` (``sync=True``) | one remote ``Collector`` per env, on a local Ray instance or the cluster at ``ray_address`` |

With ``multi`` and ``ray``, worker ``i`` builds its env with seed ``seed + i`` (as env ``i`` of the
local batched env is) and seeds its own torch generator with ``seed + i`` (it samples the actions),
so the two give the same numbers for the same seed. Their trajectory ids are rewritten by
:class:`EpisodeIds` (episode ``k`` of env row ``i`` is ``k * num_envs + i``): Ray's remote collectors
number their trajectories each from 0, and a shared id pool numbers them in the order the workers
happen to start them. The exploration transform runs in the training process, as the collector's
``postproc``, so a graph update reaches the next batch. A resumed run restarts its workers on fresh
episodes (only ``local`` carries the envs' state in a checkpoint).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Callable, Optional

import torch
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.envs import EnvBase, Transform

from vacerl_rl._checks import check, check_choice
from vacerl_rl._torchrl_private import set_ray_weight_sync_timeout

__all__ = ["BACKENDS", "CollectorConfig", "EpisodeIds", "WorkerEnvFactory", "make_collector", "sync_policy_weights"]

log = logging.getLogger(__name__)

#: the values of ``collector.backend``
BACKENDS = ("local", "multi", "ray")


@dataclass
class CollectorConfig:
    """How frames are collected (see :mod:`vacerl_rl.collectors`).

    Attributes:
        backend: ``local`` (in the training process, exact resume), ``multi`` (a worker process per
            env) or ``ray`` (a remote collector per env; ``pip install 'vacerl_rl[ray]'``).
        ray_address: the Ray cluster to join (``auto``, ``ray://host:10001``); ``None`` starts a
            local Ray instance.
        ray_num_cpus: CPUs of the local Ray instance (``None``: Ray's default, every core).
        cpus_per_worker: CPUs Ray reserves for each remote collector.
        ray_connect_timeout_s: how long the driver waits for the remote collectors to join the weight
            sync (torchrl's own wait is 60 s, which a loaded machine can exceed).

    Examples:
        >>> CollectorConfig(backend="ray", ray_num_cpus=4).backend
        'ray'
        >>> CollectorConfig(backend="spark")
        Traceback (most recent call last):
        ...
        ValueError: collector.backend='spark' ...
    """

    backend: str = "local"
    ray_address: Optional[str] = None
    ray_num_cpus: Optional[int] = None
    cpus_per_worker: float = 1.0
    ray_connect_timeout_s: float = 600.0

    def __post_init__(self) -> None:
        check_choice("collector.backend", self.backend, BACKENDS)
        check("collector.cpus_per_worker", self.cpus_per_worker, self.cpus_per_worker > 0, "a number > 0")
        check("collector.ray_connect_timeout_s", self.ray_connect_timeout_s, self.ray_connect_timeout_s > 0,
              "a number of seconds > 0")
        if self.ray_num_cpus is not None:
            check("collector.ray_num_cpus", self.ray_num_cpus, int(self.ray_num_cpus) >= 1, "an integer >= 1, or null")


class WorkerEnvFactory:
    """Builds the env of one collector worker (picklable, so a worker process or a Ray actor can
    call it): sets the worker's torch threads, seeds its torch generator with ``seed`` and returns
    ``make_env(seed=seed, **env_kwargs)``.

    Args:
        make_env: the env constructor (``vacerl_rl.envs.make_env``, or a partial of it).
        seed: the worker's seed (``seed + i`` for worker ``i``).
        torch_threads: torch threads of the worker.
        **env_kwargs: the rest of ``make_env``'s arguments.

    Examples:
        >>> from vacerl_rl.envs import make_env
        >>> env = WorkerEnvFactory(make_env, seed=3, task="FL-4x4")()
        >>> env.batch_size
        torch.Size([])
    """

    def __init__(self, make_env: Callable[..., EnvBase], seed: int, torch_threads: int = 1, **env_kwargs) -> None:
        self.make_env, self.seed, self.torch_threads, self.env_kwargs = make_env, int(seed), int(torch_threads), env_kwargs

    def __call__(self) -> EnvBase:
        torch.set_num_threads(self.torch_threads)
        torch.manual_seed(self.seed)
        return self.make_env(seed=self.seed, **self.env_kwargs)


class EpisodeIds:
    """Numbers the episodes of ``[num_envs, T]`` batches by env row and order, whatever the
    collector's own ``("collector", "traj_ids")``: episode ``k`` of row ``i`` (counted from the
    run's start, across batches) gets id ``k * num_envs + i``.

    Args:
        num_envs: the rows of a batch.

    Examples:
        >>> from tensordict import TensorDict
        >>> ids = EpisodeIds(2)
        >>> done = torch.tensor([[False, True, False], [False, False, False]])
        >>> batch = TensorDict({("next", "done"): done[..., None]}, batch_size=[2, 3])
        >>> ids(batch)["collector", "traj_ids"].tolist()
        [[0, 0, 2], [1, 1, 1]]
        >>> ids(batch)["collector", "traj_ids"].tolist()  # the next batch goes on from there
        [[2, 2, 4], [1, 1, 1]]
    """

    def __init__(self, num_envs: int) -> None:
        self.num_envs = int(num_envs)
        self.count = torch.zeros(self.num_envs, dtype=torch.long)

    def __call__(self, batch):
        done = batch.get(("next", "done")).reshape(self.num_envs, -1).long()
        begun = done.cumsum(1) - done  # episodes of the row that ended before each step
        ids = (self.count[:, None] + begun) * self.num_envs + torch.arange(self.num_envs)[:, None]
        batch.set(("collector", "traj_ids"), ids.reshape(batch.shape))
        self.count += done.sum(1)
        return batch

    def restart(self) -> None:
        """Every row starts a new episode (the workers of a resumed run do)."""
        self.count += 1

    def state_dict(self) -> dict:
        return {"count": self.count.clone()}

    def load_state_dict(self, state: dict) -> None:
        self.count = state["count"].clone()


def _ray_init_config(cfg: CollectorConfig) -> dict:
    try:
        import ray  # noqa: F401
    except ImportError as err:
        raise ImportError("collector.backend=ray needs Ray: pip install 'vacerl_rl[ray]' (or pip install ray)") from err
    conf = {"include_dashboard": False, "log_to_driver": False}
    if cfg.ray_address is not None:
        conf["address"] = cfg.ray_address
    elif cfg.ray_num_cpus is not None:
        conf["num_cpus"] = int(cfg.ray_num_cpus)
    return conf


def make_collector(
    cfg: CollectorConfig,
    *,
    policy: torch.nn.Module,
    frames_per_batch: int,
    total_frames: int,
    init_random_frames: int = 0,
    env: EnvBase | None = None,
    worker_envs: list[Callable[[], EnvBase]] | None = None,
    postproc: Transform | None = None,
):
    """The torchrl collector of ``cfg.backend``.

    Args:
        cfg: the backend and its Ray settings.
        policy: the actor.
        frames_per_batch: frames of one batch (``num_envs * n_steps``).
        total_frames: frames to collect.
        init_random_frames: frames collected by a random policy first.
        env: the (batched) env ``local`` steps, its exploration transform appended.
        worker_envs: one env constructor per worker (``multi`` and ``ray``), e.g.
            :class:`WorkerEnvFactory` instances; ``frames_per_batch`` must divide among them.
        postproc: the exploration transform (``multi`` and ``ray``), run on every batch.

    Returns:
        A ``Collector``, ``MultiSyncCollector`` or ``RayCollector``.

    Examples:
        >>> from vacerl_rl.envs import make_env
        >>> collector = make_collector(CollectorConfig(), policy=None, frames_per_batch=64, total_frames=128,
        ...                            env=make_env("FL-4x4", seed=0))
        >>> next(iter(collector)).shape
        torch.Size([64])
        >>> collector.shutdown()
    """
    random_frames = int(init_random_frames) or None
    if cfg.backend == "local":
        if env is None:
            raise ValueError("collector.backend=local steps the training env: pass env")
        return Collector(env, policy, frames_per_batch=frames_per_batch, total_frames=total_frames,
                         init_random_frames=random_frames, auto_register_policy_transforms=False)
    if not worker_envs:
        raise ValueError(f"collector.backend={cfg.backend} needs one env constructor per worker: pass worker_envs")
    if frames_per_batch % len(worker_envs):
        raise ValueError(f"frames_per_batch={frames_per_batch} does not divide among {len(worker_envs)} workers")
    if cfg.backend == "multi":
        from torchrl.weight_update import SharedMemWeightSyncScheme

        return MultiSyncCollector(worker_envs, policy, frames_per_batch=frames_per_batch, total_frames=total_frames,
                                  init_random_frames=random_frames, postproc=postproc, cat_results="stack",
                                  auto_register_policy_transforms=False,
                                  weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)})
    init = _ray_init_config(cfg)
    from torchrl.collectors.distributed import RayCollector

    set_ray_weight_sync_timeout(cfg.ray_connect_timeout_s)

    collector = RayCollector(
        worker_envs, policy, frames_per_batch=frames_per_batch, total_frames=total_frames,
        init_random_frames=random_frames or -1, postproc=postproc, sync=True, num_collectors=len(worker_envs),
        ray_init_config=init, remote_configs={"num_cpus": cfg.cpus_per_worker, "num_gpus": 0})
    collector.update_policy_weights_(policy)
    log.info("Ray collector: %d remote collectors (%s)", len(worker_envs), cfg.ray_address or "local Ray instance")
    return collector


def sync_policy_weights(collector, policy: torch.nn.Module) -> None:
    """Sends the policy's current weights to the collector's workers (a no-op for ``local``)."""
    if isinstance(collector, Collector):
        return
    if isinstance(collector, MultiSyncCollector):
        collector.update_policy_weights_()
    else:
        collector.update_policy_weights_(policy)
