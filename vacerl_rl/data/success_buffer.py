"""SuccessBuffer: a replay buffer whose items are whole successful episodes (padded with a mask)."""

from __future__ import annotations

import logging
from collections import deque

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer

from vacerl_rl._torchrl_private import buffer_state_holds_data

__all__ = ["SuccessBuffer"]

log = logging.getLogger(__name__)


class SuccessBuffer(TensorDictReplayBuffer):
    """Keeps the successful episodes seen in collector batches, each padded to ``max_len``.

    One item is one episode: ``"observation"`` ``[max_len, *obs]``, ``"action"`` ``[max_len, ...]``,
    ``"mask"`` ``[max_len]`` (True on real steps) and ``"length"``. Episodes that span two
    batches are stitched per trajectory id; an episode is kept only if its last step has
    ``("next", "success")``. The storage is a ring: past ``capacity`` the oldest episode goes.
    With ``failure_capacity > 0`` the episodes that end without success (terminated or truncated)
    go to a second ring of that size, :attr:`failures`, beside it: the evidence a contrast score of
    the discovery stage compares against (docs/design.md, "Phase 1").

    Args:
        capacity: most episodes kept.
        max_len: padding length (the task's max steps).
        keys: per-step keys stored (default observation and action); nested keys such as
            ``("next", "observation")`` (what ``causal.step_input="delta"`` reads) keep their nesting.
        scratch_dir: keep the storage on disk (``LazyMemmapStorage``) so a run resumes with it.
        failure_capacity: most failed episodes kept (0: none).
        failures_per_success: ``None``: every failed episode enters the failure ring as it ends
            (the ring holds the most recent). ``k``: the last ``k`` failed episodes wait until a
            successful one is kept and then enter the ring with it; failures that no success
            follows never do. The ring then holds failures of the same stretch of training as the
            successes (a late PPO policy's failures are no contrast for a random head phase's
            successes).

    Examples:
        >>> from vacerl_rl.envs import make_env
        >>> from torchrl.collectors import Collector
        >>> buf = SuccessBuffer(capacity=100, max_len=100)
        >>> col = Collector(make_env("FL-4x4", seed=0), None, frames_per_batch=500, total_frames=1000)
        >>> for batch in col:
        ...     _ = buf.extend_from_batch(batch)
        >>> col.shutdown()
    """

    def __init__(self, capacity: int, max_len: int, keys: tuple = ("observation", "action"),
                 scratch_dir: str | None = None, failure_capacity: int = 0,
                 failures_per_success: int | None = None) -> None:
        storage = LazyMemmapStorage(capacity, scratch_dir=scratch_dir) if scratch_dir else LazyTensorStorage(capacity)
        super().__init__(storage=storage, batch_size=None)
        #: the failed episodes, or ``None`` when ``failure_capacity`` is 0
        self.failures = (TensorDictReplayBuffer(storage=LazyTensorStorage(int(failure_capacity)), batch_size=None)
                         if failure_capacity > 0 else None)
        self.failures_per_success = None if failures_per_success is None else int(failures_per_success)
        # failures waiting for a success (failures_per_success): the last k
        self._pending: deque = deque(maxlen=self.failures_per_success)
        self.max_len = int(max_len)
        self.step_keys = tuple(keys)
        self._partial: dict[int, TensorDictBase] = {}
        self.episodes_seen = 0

    def _pad(self, ep: TensorDictBase) -> TensorDictBase:
        n = ep.shape[0]
        if n > self.max_len:
            raise ValueError(f"episode of {n} steps is longer than max_len={self.max_len}")
        mask = torch.zeros(self.max_len, dtype=torch.bool)
        mask[:n] = True
        out = TensorDict({"mask": mask, "length": torch.tensor(n)}, batch_size=[])
        for k in self.step_keys:
            v = ep.get(k)
            pad = torch.zeros((self.max_len - n, *v.shape[1:]), dtype=v.dtype)
            out.set(k, torch.cat([v, pad]))
        return out

    def extend_from_batch(self, batch: TensorDictBase) -> int:
        """Adds the successful episodes that end in ``batch``; returns how many were added.

        Accepts flat ``[N]`` or ``[B, T]`` batches with ``("collector", "traj_ids")``, and padded
        ``[K, T]`` batches (``trajs_per_batch``) with ``("collector", "mask")``.
        """
        if ("collector", "mask") in batch.keys(True):
            batch = batch[batch.get(("collector", "mask"))]
        if batch.batch_dims > 1:
            batch = batch.reshape(-1)
        if ("collector", "traj_ids") not in batch.keys(True):
            raise KeyError("the batch needs ('collector', 'traj_ids') (a torchrl collector batch)")
        traj = batch.get(("collector", "traj_ids"))
        done = batch.get(("next", "done")).reshape(-1)
        success = batch.get(("next", "success")).reshape(-1)
        kept, failed = [], []
        for tid in torch.unique(traj).tolist():  # trajectory ids count up as episodes start
            seg = batch[traj == tid].select(*self.step_keys)
            if tid in self._partial:
                seg = torch.cat([self._partial.pop(tid), seg])
            idx = (traj == tid).nonzero().squeeze(-1)
            if not bool(done[idx[-1]]):
                self._partial[tid] = seg
                continue
            self.episodes_seen += 1
            if bool(success[idx[-1]]):
                kept.append(self._pad(seg))
                if self.failures_per_success is not None:
                    failed += self._pending
                    self._pending.clear()
            elif self.failures is not None:
                if self.failures_per_success is None:
                    failed.append(self._pad(seg))
                else:
                    self._pending.append(self._pad(seg))
        if kept:
            self.extend(torch.stack(kept))
        if failed:
            self.failures.extend(torch.stack(failed))
        return len(kept)

    def checkpoint_state(self) -> dict:
        """Everything a resumed run needs: both rings with their cursors, the partial episodes."""
        return {"rb": self.state_dict(), "partial": dict(self._partial), "episodes_seen": self.episodes_seen,
                "pending": list(self._pending),
                "failures": self.failures.state_dict() if self.failures is not None else None}

    def load_checkpoint_state(self, state: dict) -> None:
        """Restores :meth:`checkpoint_state` (into a buffer built with the same arguments)."""
        if buffer_state_holds_data(state["rb"]):  # an empty lazy storage has no shape yet
            self.load_state_dict(state["rb"])
        self._partial = dict(state["partial"])
        self.episodes_seen = int(state["episodes_seen"])
        self._pending = deque(state.get("pending", []), maxlen=self.failures_per_success)
        failures = state.get("failures")
        if self.failures is not None and failures is not None:
            if isinstance(failures, TensorDictBase):  # the episodes alone, in slot order: no ring cursor
                self.failures.extend(failures)
            elif buffer_state_holds_data(failures):  # the ring with its cursor
                self.failures.load_state_dict(failures)

    def episodes(self, with_failures: bool = False) -> TensorDictBase:
        """All stored episodes as one ``[E, L]`` TensorDict, ``L`` the longest stored episode
        (``"length"`` is ``[E, L]`` too, repeated), the input of :class:`~vacerl_rl.causal.CausalDiscovery`.

        With ``with_failures`` the failed episodes follow the successful ones and ``"success"``
        (``[E, L]``, repeated per episode) tells them apart.
        """
        if len(self) == 0:
            raise ValueError("the SuccessBuffer holds no successful episode yet; keep collecting")
        items = self.storage.get(torch.arange(len(self)))
        n_success = items.shape[0]
        if with_failures and self.failures is not None and len(self.failures):
            items = torch.cat([items, self.failures.storage.get(torch.arange(len(self.failures)))])
        E = items.shape[0]
        L = int(items.get("length").max())  # trimmed to the longest stored episode, not max_len
        out = TensorDict({"length": items.get("length")[:, None].expand(E, L)}, batch_size=[E, L])
        for k in (*self.step_keys, "mask"):
            out.set(k, items.get(k)[:, :L])
        if with_failures:
            out.set("success", (torch.arange(E) < n_success)[:, None].expand(E, L))
        return out
