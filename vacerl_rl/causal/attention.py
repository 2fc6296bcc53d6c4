"""Phase 1: the StepTransformer and the attention score of every step (docs/design.md, "Phase 1")."""

from __future__ import annotations

from typing import Callable

import torch
from torch import nn

__all__ = ["StepTransformer", "train_step_transformer", "attention_scores"]


class StepTransformer(nn.Module):
    """Predicts the last step of an episode from the steps before it.

    ``nn.Transformer(d_model=128, 2 encoder + 2 decoder layers, dropout 0.1)`` over a learned
    linear embedding of step vectors plus a learned positional embedding; the decoder reads one
    learned query token; a linear head outputs the predicted step vector.

    Args:
        step_dim: length of a step vector.
        max_len: longest source sequence.
        d_model: model width.
        nhead: attention heads.
        layers: encoder and decoder layers each.
        dropout: dropout.
        attn_dropout: dropout on the attention weights; ``None``: ``dropout``, as in
            ``nn.Transformer``. ``0.0`` lets training use the fused attention kernel instead of
            materialising the ``[B, heads, L, L]`` weights (docs/design.md, "Speed").

    Examples:
        >>> tf = StepTransformer(step_dim=20, max_len=16)
        >>> src = torch.zeros(3, 16, 20); pad = torch.zeros(3, 16, dtype=torch.bool)
        >>> tf(src, pad).shape
        torch.Size([3, 20])
    """

    def __init__(self, step_dim: int, max_len: int, d_model: int = 128, nhead: int = 4,
                 layers: int = 2, dropout: float = 0.1, attn_dropout: float | None = None) -> None:
        super().__init__()
        self.embed = nn.Linear(step_dim, d_model)
        self.pos = nn.Embedding(max_len, d_model)
        self.query = nn.Parameter(torch.randn(1, 1, d_model) * 0.02)
        self.transformer = nn.Transformer(
            d_model=d_model, nhead=nhead, num_encoder_layers=layers, num_decoder_layers=layers,
            dim_feedforward=4 * d_model, dropout=dropout, batch_first=True,
        )
        self.head = nn.Linear(d_model, step_dim)
        self.max_len = max_len
        if attn_dropout is not None:
            for m in self.modules():
                if isinstance(m, nn.MultiheadAttention):
                    m.dropout = float(attn_dropout)

    def _src(self, src: torch.Tensor) -> torch.Tensor:
        pos = torch.arange(src.shape[1], device=src.device)
        return self.embed(src) + self.pos(pos)[None]

    def forward(self, src: torch.Tensor, pad_mask: torch.Tensor) -> torch.Tensor:
        """``src`` ``[B, L, D]``, ``pad_mask`` ``[B, L]`` (True = padding) → ``[B, D]``."""
        x = self._src(src)
        tgt = self.query.expand(src.shape[0], 1, -1)
        out = self.transformer(x, tgt, src_key_padding_mask=pad_mask, memory_key_padding_mask=pad_mask)
        return self.head(out[:, 0])

    @torch.no_grad()
    def attention(self, src: torch.Tensor, pad_mask: torch.Tensor, source: str = "encoder") -> torch.Tensor:
        """Attention each source step receives, ``[B, L]`` (0 on padding).

        ``source="encoder"``: the last encoder layer's self-attention (averaged over heads) from the
        query at the last real position. ``source="decoder"``: the last decoder layer's
        cross-attention from the learned query token.
        """
        x = self._src(src)
        enc = self.transformer.encoder
        for layer in enc.layers[:-1]:
            x = layer(x, src_key_padding_mask=pad_mask)
        last = enc.layers[-1]
        lengths = (~pad_mask).sum(-1)
        if source == "encoder":
            _, w = last.self_attn(x, x, x, key_padding_mask=pad_mask, need_weights=True,
                                  average_attn_weights=True)
            rows = (lengths - 1).clamp_min(0)
            return w[torch.arange(w.shape[0]), rows].masked_fill(pad_mask, 0.0)
        if source != "decoder":
            raise ValueError(f"Unknown attention source {source!r}; valid: encoder, decoder")
        memory = last(x, src_key_padding_mask=pad_mask)
        if enc.norm is not None:
            memory = enc.norm(memory)
        dec = self.transformer.decoder
        y = self.query.expand(src.shape[0], 1, -1)
        for layer in dec.layers[:-1]:
            y = layer(y, memory, memory_key_padding_mask=pad_mask)
        lay = dec.layers[-1]
        y = lay.norm1(y + lay.self_attn(y, y, y, need_weights=False)[0])
        _, w = lay.multihead_attn(y, memory, memory, key_padding_mask=pad_mask, need_weights=True,
                                  average_attn_weights=True)
        return w[:, 0].masked_fill(pad_mask, 0.0)


def _sources(steps: torch.Tensor, lengths: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Splits padded episodes into (source steps 1..T-1, padding mask, target step T)."""
    L = steps.shape[1]
    src_len = (lengths - 1).clamp_min(1)
    pad = torch.arange(L)[None] >= src_len[:, None]
    target = steps[torch.arange(steps.shape[0]), lengths - 1]
    src = steps.masked_fill(pad[..., None] | (lengths[:, None, None] <= 1), 0.0)
    # length-1 episodes: a single zero source step (there is nothing before the goal)
    return src, pad, target


def _batches(src_len: torch.Tensor, batch_size: int, length_buckets: bool,
             generator: torch.Generator | None) -> list[torch.Tensor]:
    """One epoch's mini-batches of episode indices.

    ``length_buckets=False``: a uniform shuffle cut into batches. ``True``: the shuffle, stably
    sorted by source length and cut into batches, whose order is shuffled again; every episode is
    still seen once per epoch, but a batch pads to about its own length rather than to the
    longest episode in the buffer (attention costs the square of it).
    """
    n = src_len.shape[0]
    perm = torch.randperm(n, generator=generator)
    if not length_buckets:
        return list(perm.split(batch_size))
    perm = perm[torch.argsort(src_len[perm], stable=True)]
    batches = perm.split(batch_size)
    return [batches[i] for i in torch.randperm(len(batches), generator=generator).tolist()]


def train_step_transformer(model: StepTransformer, steps: torch.Tensor, lengths: torch.Tensor,
                           epochs: int, batch_size: int, lr: float,
                           generator: torch.Generator | None = None, length_buckets: bool = True,
                           max_episodes: int | None = None, stop_tol: float | None = None,
                           on_epoch: Callable[[int, float], None] | None = None,
                           bf16: bool = False) -> list[float]:
    """Trains on all episodes in shuffled padded mini-batches; returns the mean loss per epoch.

    ``length_buckets``: mini-batches of episodes of similar length (see :func:`_batches`; False
    gives uniformly shuffled batches).
    ``max_episodes``: with more episodes than this, each epoch trains on a uniform draw of this many
    (without replacement, from ``generator``), so an epoch's cost stops growing with the buffer;
    with fewer, every episode, and the same numbers as without it.
    ``stop_tol``: stop after the first epoch whose mean loss is less than ``stop_tol`` times the
    previous epoch's below it (a plateau); ``None``: every epoch.
    ``on_epoch(epoch, loss)``: called after each epoch (from 1), the model in eval mode; training
    goes on in train mode.
    ``bf16``: the forward passes of training run under bfloat16 autocast (the weights, the
    optimiser and the loss stay float32); it shortens training on CPUs with bfloat16 matrix
    instructions (docs/design.md, "Speed").
    """
    src, pad, target = _sources(steps, lengths)
    src_len = (~pad).sum(-1)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    model.train()
    n = src.shape[0]
    losses = []
    for _ in range(epochs):
        total = 0.0
        if max_episodes is not None and n > max_episodes:
            chosen = torch.randperm(n, generator=generator)[:max_episodes]
            batches = [chosen[i] for i in _batches(src_len[chosen], batch_size, length_buckets, generator)]
        else:
            chosen, batches = None, _batches(src_len, batch_size, length_buckets, generator)
        for idx in batches:
            width = int(src_len[idx].max())
            with torch.autocast(src.device.type, dtype=torch.bfloat16, enabled=bf16):
                pred = model(src[idx, :width], pad[idx, :width])
            loss = nn.functional.mse_loss(pred.float(), target[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * idx.numel()
        losses.append(total / (n if chosen is None else chosen.numel()))
        if on_epoch is not None:
            model.eval()
            on_epoch(len(losses), losses[-1])
            model.train()
        if stop_tol is not None and len(losses) > 1 and losses[-2] - losses[-1] < stop_tol * losses[-2]:
            break
    model.eval()
    return losses


def attention_scores(model: StepTransformer, steps: torch.Tensor, lengths: torch.Tensor,
                     batch_size: int = 64, source: str = "encoder", length_buckets: bool = True) -> torch.Tensor:
    """``a_s`` of every source step, ``[E, L]`` (0 for padding and for each episode's last step).

    ``length_buckets``: episodes go through in batches sorted by length, so each pads to about its
    own length (False: in buffer order). In eval mode an episode's scores do not depend
    on its batch, up to float rounding.
    """
    src, pad, _ = _sources(steps, lengths)
    src_len = (~pad).sum(-1)
    out = torch.zeros(steps.shape[:2])
    order = torch.argsort(src_len, stable=True) if length_buckets else torch.arange(src_len.shape[0])
    for idx in order.split(batch_size):
        width = int(src_len[idx].max())
        out[idx, :width] = model.attention(src[idx, :width], pad[idx, :width], source)
    return out
