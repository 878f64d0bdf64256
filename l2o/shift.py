"""The shift operator Phi: warm-start the next problem from the previous solution."""

from __future__ import annotations

from typing import Literal

import torch

Tail = Literal["repeat", "zero", "init"]


_REPEAT: dict[int, torch.Tensor] = {}
_ZEROS: dict[tuple, torch.Tensor] = {}


def _zero_tail(shape: tuple, like: torch.Tensor) -> torch.Tensor:
    """Zeros of ``shape`` like ``like``, only ever read (by the shift's cat): cached on the
    CPU, where making them is four dispatches per call; made anew elsewhere (a CUDA graph
    must not hold on to a cached one)."""
    if not like.is_cpu:
        return like.new_zeros(shape)
    key = (shape, like.dtype)
    zeros = _ZEROS.get(key)
    if zeros is None:
        zeros = _ZEROS[key] = like.new_zeros(shape)
    return zeros


#: (fill, its (B, 1, A) view) per (id(fill), B, A): a fill of the sequence's dtype on the
#: CPU, so the view (which follows the fill's in-place changes) is made once
_TAILS: dict[tuple, tuple] = {}


def _init_tail(fill: torch.Tensor, like: torch.Tensor, b: int, a: int) -> torch.Tensor:
    """``fill`` (A,) or (B, A) as the (B, 1, A) new last step of ``like``."""
    cached = fill.is_cpu and like.is_cpu and fill.dtype == like.dtype and fill.dim() == 1
    if cached and not fill.requires_grad:
        key = (id(fill), b, a)
        entry = _TAILS.get(key)
        if entry is None or entry[0] is not fill:
            entry = _TAILS[key] = (fill, fill.expand(b, 1, a))
        return entry[1]
    last = fill.to(like)
    return last.expand(b, 1, a) if last.dim() == 1 else last.expand(b, a)[:, None]


def shift(sequence: torch.Tensor, tail: Tail = "repeat", fill: torch.Tensor | None = None):
    """Drop the first step of a planned sequence and append a new last step.

    Args:
        sequence: (B, H, A) per-step parameters (a mean or a diagonal covariance).
        tail: the new last step: "repeat" the old last one, "zero", or "init" = ``fill``.
        fill: (A,) or (B, A) value for ``tail="init"``.
    Returns:
        (B, H, A): ``(theta_1, ..., theta_{H-1}, theta_bar)``.
    """
    # Each op is a dispatch per step, so the shift takes as few as it can (same values).
    b, a, h = sequence.shape[0], sequence.shape[-1], sequence.shape[1]
    # the steps 1, ..., H-1, H-1 by a cached index on the CPU (autograd keeps the cat: the
    # index's backward sums the last step's two gradients in another order)
    if tail == "repeat" and sequence.is_cpu and not sequence.requires_grad:
        index = _REPEAT.get(h)
        if index is None:
            index = _REPEAT[h] = torch.tensor([*range(1, h), h - 1])
        return sequence.index_select(1, index)
    if tail == "repeat":
        last = sequence[:, -1:]
    elif tail == "zero":
        last = _zero_tail((b, 1, *sequence.shape[2:]), sequence)
    elif tail == "init":
        if fill is None:
            raise ValueError("tail='init' needs a fill value")
        last = _init_tail(fill, sequence, b, a)
    else:
        raise ValueError(f"unknown tail {tail!r}; choose repeat, zero or init")
    return torch.cat([sequence[:, 1:], last], dim=1)


def cov_tail(tail: Tail) -> Tail:
    """The covariance's tail rule for the mean's ``tail``: a zero variance would stop
    sampling the new last step, so a zero mean tail gets the initial variance."""
    return "init" if tail == "zero" else tail


def shift_cov(cov: torch.Tensor, tail: Tail, init_cov: torch.Tensor) -> torch.Tensor:
    """Phi on a (B, H, A) diagonal covariance whose mean shifts with ``tail``; ``init_cov``
    (A,) is the initial variance (:func:`cov_tail`)."""
    return shift(cov, cov_tail(tail), init_cov)
