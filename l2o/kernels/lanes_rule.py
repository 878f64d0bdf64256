"""Whether this Warp's scalar min, max and clamp treat NaN and signed zeros as the CPU lanes
kernels emulate them.

The 8-lane CPU kernels (:mod:`l2o.kernels.cartpole_lanes`, the Franka lanes kernel in
:mod:`l2o.kernels.franka_warp`) give the scalar kernels' floats bit for bit only where
their ``L2O_MAX`` / ``L2O_MIN`` follow Warp's scalar ``max`` / ``min``: the first operand
if it compares ``>=`` / ``<=``, else the second unless it is NaN, else the first (Warp
1.20's CPU ``fmax`` / ``fmin``; Warp 1.9, the floor pyproject allows, has ``a > b ? a :
b``, which lets a NaN through and clamps a NaN to the upper bound). :func:`lanes_rule_matches` probes the installed
Warp once per process; the dynamics use the lanes kernels only where it holds, else
their scalar kernels.
"""

from __future__ import annotations

import functools

from l2o._warp import init_warp

wp = init_warp()

#: The probed operands: every pair of these, NaN, infinities and signed zeros included.
VALUES = (float("nan"), float("inf"), -float("inf"), 0.0, -0.0, 1.0, -1.0, 2.0)


@wp.kernel
def _scalar_rule_kernel(
    x: wp.array(dtype=float), y: wp.array(dtype=float), out: wp.array(dtype=float)
):
    i = wp.tid()
    out[3 * i] = wp.max(x[i], y[i])
    out[3 * i + 1] = wp.min(x[i], y[i])
    out[3 * i + 2] = wp.clamp(x[i], y[i], 1.0)


def _lanes_max(a: float, b: float) -> float:
    return a if a >= b else (b if b == b else a)


def _lanes_min(a: float, b: float) -> float:
    return a if a <= b else (b if b == b else a)


def lanes_rule_matches() -> bool:
    """True where this Warp's scalar max, min and clamp give, on every pair of
    :data:`VALUES`, the bits of the rule the lanes kernels use (run once per process)."""
    return _lanes_rule_matches()


@functools.cache
def _lanes_rule_matches() -> bool:
    import struct

    import torch

    pairs = [(a, b) for a in VALUES for b in VALUES]
    x = torch.tensor([a for a, _ in pairs])
    y = torch.tensor([b for _, b in pairs])
    out = torch.empty(3 * len(pairs))
    wp.launch(
        _scalar_rule_kernel,
        dim=len(pairs),
        inputs=[wp.from_torch(x), wp.from_torch(y), wp.from_torch(out)],
        device="cpu",
    )
    want = []
    for a, b in pairs:
        want += [_lanes_max(a, b), _lanes_min(a, b), _lanes_min(_lanes_max(b, a), 1.0)]

    def bits(v: float) -> int:
        return struct.unpack("<I", struct.pack("<f", v))[0]

    return [bits(v) for v in out.tolist()] == [bits(v) for v in want]
