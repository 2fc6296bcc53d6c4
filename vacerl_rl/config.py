"""Structured-config schemas registered with Hydra's ConfigStore (DESIGN section 7).

Every YAML file under ``conf/`` is validated against these dataclasses: an unknown key or a value
of the wrong type fails at start with a message that names it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from hydra.core.config_store import ConfigStore

__all__ = [
    "TaskConfig",
    "AlgoConfig",
    "ExplorationConfig",
    "CausalConfig",
    "LoggerConfig",
    "EvalConfig",
    "CheckpointConfig",
    "TrainConfig",
    "register_configs",
]


@dataclass
class TaskConfig:
    """Which task and how it is built (see :func:`vacerl_rl.envs.make_env`)."""

    id: str = "FL-4x4"
    noisy_tv: bool = False
    max_steps: Optional[int] = None
    minihack_obs_key: str = "pixel_crop"
    downsample: int = 4


@dataclass
class AlgoConfig:
    """PPO hyperparameters (stable-baselines3 defaults, entropy 0.001)."""

    name: str = "ppo"
    num_envs: int = 1
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    lr: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.001
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    hidden: int = 64


@dataclass
class ExplorationConfig:
    """The exploration bonus: ``none | count | rnd | attention | cai | vacerl`` (DESIGN section 6).

    ``alpha`` scales every bonus (the paper uses 0.001 throughout); ``simhash_k`` is the SimHash
    width of ``count``; ``rnd_*`` the predictor's Adam rate and passes per batch; ``cai_*`` the
    width, training passes and window (most recent steps) of CAI's MLP.
    """

    name: str = "none"
    alpha: float = 0.001
    simhash_k: int = 256
    rnd_lr: float = 1e-4
    rnd_epochs: int = 4
    cai_hidden: int = 64
    cai_epochs: int = 20
    cai_window: int = 20000


@dataclass
class CausalConfig:
    """Causal discovery (paper Table A.1 defaults; M / H_s / T_s per task).

    These keys are the CLI contract of DESIGN section 7; the runner maps them onto
    :class:`~vacerl_rl.causal.CausalDiscoveryConfig`. ``mode`` is the ``is_sim`` rule (``None``:
    ``exact`` for FrozenLake, ``obs_cos`` for the other discrete tasks).
    """

    M: int = 8
    head_frames: int = 2000
    rebuild_every: int = 2000
    phi_sim: float = 0.9
    phi_causal: float = 0.7
    alpha: float = 0.001
    bonus_scale: float = 1.0
    once_per_episode: bool = False
    r_goal: float = 1.0
    T: int = 10
    F_s: int = 600
    Q_s: int = 600
    lr_tf: float = 1e-3
    lr_delta: float = 5e-3
    lr_eta: float = 5e-3
    H: int = 20
    sparsity: float = 0.05
    tf_epochs: int = 20
    tf_batch: int = 32
    tf_length_buckets: bool = True
    attention_order: bool = True
    early_stop_tol: float = 0.0
    buffer_capacity: int = 500
    warm_start: bool = False
    mode: Optional[str] = None
    min_support: int = 2
    attention_source: str = "decoder"
    scm_batch: int = 256
    scm_struct_batch: int = 64


@dataclass
class LoggerConfig:
    """Where metrics go. CSV always; TensorBoard / wandb on request."""

    tensorboard: bool = False
    wandb: bool = False
    wandb_project: str = "vacerl_rl"
    progress: bool = True


@dataclass
class EvalConfig:
    """Evaluation: ``episodes`` episodes on seeds disjoint from training, every ``every`` frames
    (0: only at the end)."""

    episodes: int = 50
    every: int = 0
    deterministic: bool = False


@dataclass
class CheckpointConfig:
    """Checkpoint every ``every`` frames (0: only on interruption and at the end)."""

    every: int = 0


@dataclass
class TrainConfig:
    """Top-level config of ``vacerl-train``."""

    task: TaskConfig = field(default_factory=TaskConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    causal: CausalConfig = field(default_factory=CausalConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    seed: int = 0
    frames: int = 5000
    device: str = "cpu"
    torch_threads: int = 1
    resume: Optional[str] = None
    stop_after_frames: Optional[int] = None  # testing aid: simulate an interruption


def register_configs() -> None:
    """Registers the ``base_config`` schema that ``conf/config.yaml`` extends.

    The groups' YAML files are merged into its typed nodes, so they are validated too.
    """
    ConfigStore.instance().store(name="base_config", node=TrainConfig)
