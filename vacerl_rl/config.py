"""The Hydra schemas of ``vacerl-train``, registered with Hydra's ConfigStore (docs/design.md, "Config").

Each config group's schema is the dataclass the code itself takes, written once:

| group | schema | selects |
|---|---|---|
| ``task`` | :class:`TaskConfig` | the task id and how its env is built |
| ``algo`` | one dataclass per agent (:data:`ALGOS`, :data:`vacerl_rl.agents.AGENTS`) | ``algo=ppo`` (``ppo_small``: shorter rollouts), ``algo=hac``, ``algo=ddpg_her`` |
| ``exploration`` | one dataclass per method (:data:`vacerl_rl.exploration.EXPLORATIONS`) | ``exploration=<name>`` |
| ``causal`` | :class:`~vacerl_rl.causal.CausalDiscoveryConfig` | the discovery stage |
| ``schedule`` | :class:`~vacerl_rl.exploration.ScheduleConfig` | H_s, T_s, the buffer size |

YAML files under ``conf/`` hold only what differs from these defaults. An unknown key or a value of
the wrong type fails when the config is composed; an out-of-range value fails when the run starts
(:func:`to_objects`), each with a message that names it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from vacerl_rl._checks import check
from vacerl_rl.agents import AGENTS
from vacerl_rl.causal import CausalDiscoveryConfig
from vacerl_rl.collectors import CollectorConfig
from vacerl_rl.exploration import EXPLORATIONS, ScheduleConfig

__all__ = [
    "ALGOS",
    "TaskConfig",
    "LoggerConfig",
    "EvalConfig",
    "CheckpointConfig",
    "TrainConfig",
    "register_configs",
    "typed_config",
    "to_objects",
]


#: ``algo=<name>`` -> its schema (each agent's ``config_class``): PPO on the discrete tasks, HAC and
#: DDPG+HER on the Fetch tasks
ALGOS: dict[str, type] = {name: agent.config_class for name, agent in AGENTS.items()}


@dataclass
class TaskConfig:
    """Which task and how it is built (see :func:`vacerl_rl.envs.make_env`).

    Attributes:
        id: the task id (:data:`vacerl_rl.envs.TASKS`: ``FL-4x4`` ... ``FetchPickAndPlace``).
        noisy_tv: add the Noisy-TV action ("watch TV": white noise, the state unchanged) to a
            discrete task.
        max_steps: the episode cap; ``None``: the task's own (:attr:`vacerl_rl.envs.TaskSpec.max_steps`).
        minihack_obs_key: the MiniHack observation: ``glyphs_crop`` (the 9×9 glyphs around the agent,
            each a fixed code; docs/design.md, "Tasks"), another symbolic key (``chars_crop``,
            ``colors``, ...) or an image (``pixel_crop``, downsampled by ``downsample``).
        downsample: the factor MiniHack pixels are downsampled by.
    """

    id: str = "FL-4x4"
    noisy_tv: bool = False
    max_steps: Optional[int] = None
    minihack_obs_key: str = "glyphs_crop"
    downsample: int = 4


@dataclass
class LoggerConfig:
    """Where metrics go: CSV always; TensorBoard (``pip install tensorboard``) and wandb
    (``pip install wandb``) on request.

    Attributes:
        tensorboard: also log to TensorBoard (``<run dir>/tb``).
        wandb: also log to Weights & Biases.
        wandb_project: the wandb project.
        progress: show a progress bar on the console.
    """

    tensorboard: bool = False
    wandb: bool = False
    wandb_project: str = "vacerl_rl"
    progress: bool = True


@dataclass
class EvalConfig:
    """Evaluation on seeds disjoint from training.

    Attributes:
        episodes: episodes per evaluation.
        every: frames between evaluations (0: only at the end).
        deterministic: PPO acts by the mode of its policy instead of sampling (HAC and DDPG+HER
            always evaluate without noise).
        num_envs: envs PPO's evaluation steps as one batch, the episodes split among them
            (:func:`~vacerl_rl.evaluation.evaluate_policy`; at most ``episodes``; 1: one episode
            after another). HAC and DDPG+HER play theirs one after another.
    """

    episodes: int = 50
    every: int = 0
    deterministic: bool = False
    num_envs: int = 10

    def __post_init__(self) -> None:
        check("eval.episodes", self.episodes, int(self.episodes) >= 1, "an integer >= 1")
        check("eval.num_envs", self.num_envs, int(self.num_envs) >= 1, "an integer >= 1")
        check("eval.every", self.every, int(self.every) >= 0, "an integer >= 0 (0: only at the end)")


@dataclass
class CheckpointConfig:
    """Checkpoints.

    Attributes:
        every: frames between checkpoints (0: only on interruption).
    """

    every: int = 0

    def __post_init__(self) -> None:
        check("checkpoint.every", self.every, int(self.every) >= 0, "an integer >= 0 (0: only on interruption)")


@dataclass
class TrainConfig:
    """Top-level config of ``vacerl-train``; its defaults are the main job (VACERL on FL-4x4 with
    ``algo=ppo_small``, 10k frames; ``conf/config.yaml`` picks the groups).

    Attributes:
        task: the task (:class:`TaskConfig`).
        algo: the agent's config (``algo=<name>``: one dataclass per agent, :data:`ALGOS`).
        exploration: the exploration method's config (``exploration=<name>``).
        causal: the discovery stage (:class:`~vacerl_rl.causal.CausalDiscoveryConfig`).
        schedule: head phase, rounds and buffers (:class:`~vacerl_rl.exploration.ScheduleConfig`).
        logger: where metrics go (:class:`LoggerConfig`).
        eval: evaluations (:class:`EvalConfig`).
        checkpoint: checkpoints (:class:`CheckpointConfig`).
        collector: how batches are collected (:class:`~vacerl_rl.collectors.CollectorConfig`).
        seed: the run's seed (training envs ``seed + i``, evaluation envs a disjoint range).
        frames: environment frames in all, head frames included (rounded up to whole batches).
        device: the torch device of envs and networks.
        torch_threads: torch threads of the training process (1: one core per run).
        resume: a run directory holding ``checkpoint.pt`` to continue (a finished run is left as it is).
        stop_after_frames: stop (with a checkpoint) once this many frames are done, as an
            interruption would.
    """

    task: TaskConfig = field(default_factory=TaskConfig)
    algo: Any = MISSING
    exploration: Any = MISSING
    causal: CausalDiscoveryConfig = field(default_factory=CausalDiscoveryConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    seed: int = 0
    frames: int = 10000
    device: str = "cpu"
    torch_threads: int = 1
    resume: Optional[str] = None
    stop_after_frames: Optional[int] = None

    def __post_init__(self) -> None:
        check("frames", self.frames, int(self.frames) >= 1, "an integer >= 1 (environment frames in all)")
        check("seed", self.seed, int(self.seed) >= 0, "an integer >= 0")
        check("torch_threads", self.torch_threads, int(self.torch_threads) >= 1, "an integer >= 1")
        if self.stop_after_frames is not None:
            check("stop_after_frames", self.stop_after_frames, int(self.stop_after_frames) >= 1,
                  "an integer >= 1, or null")


def register_configs() -> None:
    """Registers ``base_config`` (the schema ``conf/config.yaml`` extends) and every group's
    schema: ``algo/<name>`` for each of :data:`ALGOS`, ``exploration/<name>`` for each method,
    ``causal/default``, ``schedule/default``."""
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=TrainConfig)
    for name, cls in ALGOS.items():
        cs.store(group="algo", name=name, node=cls)
    for name, cls in EXPLORATIONS.items():
        cs.store(group="exploration", name=name, node=cls.config_class)
    cs.store(group="causal", name="default", node=CausalDiscoveryConfig)
    cs.store(group="schedule", name="default", node=ScheduleConfig)


def typed_config(cfg: DictConfig | dict) -> DictConfig:
    """A plain config (as a checkpoint stores it) merged into the schemas, so it is validated as a
    composed one is: ``algo`` into its algorithm's dataclass, ``exploration`` into its method's."""
    plain = OmegaConf.create(cfg) if isinstance(cfg, dict) else cfg
    schema = OmegaConf.structured(TrainConfig)
    algo = plain.algo.get("name", "ppo")
    if algo not in ALGOS:
        raise ValueError(f"Unknown algo {algo!r}; valid: {', '.join(ALGOS)}")
    schema.algo = OmegaConf.structured(ALGOS[algo])
    name = plain.exploration.name
    if name not in EXPLORATIONS:
        raise ValueError(f"Unknown exploration {name!r}; valid: {', '.join(EXPLORATIONS)}")
    schema.exploration = OmegaConf.structured(EXPLORATIONS[name].config_class)
    return OmegaConf.merge(schema, plain)


def to_objects(cfg: DictConfig) -> TrainConfig:
    """The composed config as its dataclasses, every range checked (the first bad value raises a
    ``ValueError`` that names it)."""
    if OmegaConf.get_type(cfg) is not TrainConfig or OmegaConf.get_type(cfg, "algo") is dict:
        cfg = typed_config(cfg)
    return OmegaConf.to_object(cfg)
