"""The MPC's candidate sampling on the CPU in one pass: U = clip(mean + sqrt(cov) eps).

Torch takes three passes over the (B, N, H, A) candidates (the product, the sum, the clip),
each reading and writing tens of MB at B = 128; this kernel reads the perturbations and
writes each candidate once. The operations are torch's, in its order (the product rounded,
then the sum, then the clip), so the floats are the same.
"""

from __future__ import annotations

import torch
import warp as wp

from l2o._warp import init_warp, repoint

init_warp()  # one quiet initialisation, shared by every kernel module


# The row of one (b, n) in C++: Warp's scalar loop computes every element's address from
# four strides and compiles to scalar instructions, this loop over contiguous rows
# compiles to vector ones. IEEE per element, no contraction of the product and the sum.
_ROW_SNIPPET = r"""
#if !defined(__CUDA_ARCH__)
{
#pragma clang fp contract(off)
    const int nh = out.shape[2];
    const int na = out.shape[3];
    const char* sc = (const char*)scale.data + b * scale.strides[0];
    const char* mu = (const char*)mean.data + b * mean.strides[0];
    const char* ep = (const char*)eps.data + e * eps.strides[0] + n * eps.strides[1];
    char* ou = (char*)out.data + b * out.strides[0] + n * out.strides[1];
    const int f = (int)sizeof(float);
    const bool flat = scale.strides[2] == f && mean.strides[2] == f && eps.strides[3] == f
        && out.strides[3] == f && scale.strides[1] == na * f && mean.strides[1] == na * f
        && eps.strides[2] == na * f && out.strides[2] == na * f;
    if (flat) {
        const float* s = (const float*)sc;
        const float* m = (const float*)mu;
        const float* x = (const float*)ep;
        float* o = (float*)ou;
        const int len = nh * na;
        for (int i = 0; i < len; ++i) {
            float v = s[i] * x[i];
            v = v + m[i];
            if (clip) {
                v = v < low ? low : v;
                v = v > high ? high : v;
            }
            o[i] = v;
        }
    } else {
        for (int h = 0; h < nh; ++h) {
            for (int k = 0; k < na; ++k) {
                float v = *(const float*)(sc + h * scale.strides[1] + k * scale.strides[2])
                    * *(const float*)(ep + h * eps.strides[2] + k * eps.strides[3]);
                v = v + *(const float*)(mu + h * mean.strides[1] + k * mean.strides[2]);
                if (clip) {
                    v = v < low ? low : v;
                    v = v > high ? high : v;
                }
                *(float*)(ou + h * out.strides[2] + k * out.strides[3]) = v;
            }
        }
    }
}
#endif
"""


@wp.func_native(_ROW_SNIPPET)
def _sample_row(
    scale: wp.array3d(dtype=float),
    mean: wp.array3d(dtype=float),
    eps: wp.array4d(dtype=float),
    out: wp.array4d(dtype=float),
    b: int,
    n: int,
    e: int,
    clip: int,
    low: float,
    high: float,
): ...


@wp.kernel
def sample_kernel(
    scale: wp.array3d(dtype=float),
    mean: wp.array3d(dtype=float),
    eps: wp.array4d(dtype=float),
    per_env_eps: int,
    clip: int,
    low: float,
    high: float,
    out: wp.array4d(dtype=float),
):
    """Thread (b, n): ``out[b, n] = clip(scale[b] * eps[b or 0, n] + mean[b])``, CPU only.

    ``scale``, ``mean`` (B, H, A): sqrt(cov) and the mean; ``eps`` (1, N, H, A), or
    (B, N, H, A) when ``per_env_eps``; ``out`` (B, N, H, A); any strides. The clip is
    torch's ``clamp(low, high)`` (NaN stays NaN), applied when ``clip``.
    """
    b, n = wp.tid()
    e = 0
    if per_env_eps != 0:
        e = b
    _sample_row(scale, mean, eps, out, b, n, e, clip, low, high)


class Sampler:
    """One recorded launch of :func:`sample_kernel` per layout, its arrays swapped per
    call (Warp's argument checks and packing cost more than a small launch's arithmetic).

    ``scale`` and ``mean`` are new tensors on every step: where contiguous they are copied
    into two tensors the launch stays bound to, since a copy of (B, H, A) floats costs a
    fraction of re-pointing a recorded launch at a new array (the bits are the same).
    """

    def __init__(self):
        self._launches: dict = {}
        # (perturbations, their version counter, a contiguous copy): a fixed sampler's
        # strided set is copied once, not on every call (the kernel's loop over
        # contiguous rows is the fast one)
        self._contiguous: tuple | None = None
        self._view: tuple | None = None  # (perturbations, their layout, their view)

    @staticmethod
    def fits(*tensors: torch.Tensor) -> bool:
        """Whether the kernel takes these CPU tensors: float32 all (any strides)."""
        return all(t.dtype == torch.float32 for t in tensors)

    def __call__(self, out, scale, mean, eps, bounds) -> torch.Tensor:
        """Write the samples into ``out`` (B, N, H, A): ``scale`` = sqrt(cov) and ``mean``
        (B, H, A), ``eps`` (N, H, A) or (B, N, H, A), ``bounds`` (low, high) floats with
        low <= high, or None (no clip); tensors as :meth:`fits` takes them."""
        if not eps.is_contiguous() and eps.is_inference():  # no version counter to check
            eps = eps.contiguous()
        elif not eps.is_contiguous():
            kept = self._contiguous
            if kept is None or kept[0] is not eps or kept[1] != eps._version:
                kept = self._contiguous = (eps, eps._version, eps.contiguous())
            eps = kept[2]
        per_env = eps.dim() == 4
        if not per_env:  # a fixed sampler's set: its (1, N, H, A) view made once
            view = self._view
            where = (eps.data_ptr(), eps.shape, eps.stride())
            if view is None or view[0] is not eps or view[1] != where:
                view = self._view = (eps, where, eps[None])
        arrays = [scale, mean, eps if per_env else view[2], out]
        key = (scale.shape, scale.stride(), mean.shape, mean.stride(), arrays[2].shape,
               arrays[2].stride(), out.shape, out.stride(), bounds)  # fmt: skip
        entry = self._launches.get(key)
        if entry is None:
            # the staged inputs: the launch reads these tensors, refilled on every call
            staged = [t.clone() if t.is_contiguous() else None for t in arrays[:2]]
            arrays[:2] = [t if copy is None else copy for t, copy in zip(arrays, staged)]
            low, high = bounds if bounds is not None else (0.0, 0.0)
            cmd = wp.launch(
                sample_kernel,
                dim=out.shape[:2],
                inputs=[*arrays[:3], int(per_env), int(bounds is not None), low, high],
                outputs=[arrays[3]],
                device="cpu",
                record_cmd=True,
            )
            entry = self._launches[key] = (cmd, [t.data_ptr() for t in arrays], staged)
        else:
            cmd, ptrs, staged = entry
            for i, copy in enumerate(staged):
                if copy is not None:
                    arrays[i] = copy.copy_(arrays[i])
            repoint(cmd, ptrs, (0, 1, 2, 7), arrays)
        cmd.launch()
        return out
