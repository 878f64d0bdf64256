"""MPPI's weighted sum over the samples on the CPU in one pass, in torch's summation order.

``torch.where(w != 0, w * U, 0).sum(1)`` writes the (B, N, H, A) product (55 MB at B = 128,
N = 512, H = 30, A = 7) and reads it back; this kernel reads the candidates once and keeps
the partial sums in registers. Its floats are torch's: torch's CPU ``sum`` over a strided
dimension adds in a fixed order that depends only on the shape (ATen's ``cascade_sum``:
partial sums over blocks of 2^p rows carried up four levels; the last ``K mod 4v`` columns,
v the width of torch's float vector, as four interleaved partial sums, combined last), and
this kernel adds the same products in the same order, with the same operands in the same
places (which also decides which NaN comes out). That order is ATen's implementation, not
a documented contract, so :class:`WeightedSum` checks it against torch on a random probe of
each shape before first use and uses torch's own expression wherever they differ.
"""

from __future__ import annotations

import logging

import torch
import warp as wp

from l2o._warp import init_warp, repoint

init_warp()  # one quiet initialisation, shared by every kernel module

log = logging.getLogger(__name__)

#: The most columns (H A) the kernel's accumulators hold; wider rows use torch.
MAX_COLUMNS = 2048
#: The fewest candidate floats (B N H A) the kernel takes: below, torch's two passes stay in
#: the caches and cost less than a launch (at B = 1, N = 514, H A = 210 they are even).
MIN_FLOATS = 1 << 18

# One thread per environment row b. Columns [0, K4) are summed straight over the N rows
# (ATen's multi_row_sum, four levels), columns [K4, K) as four interleaved partial sums over
# the rows 4i + r (ATen's row_sum), the rows past the last group of four added to the first.
# A row of zero weight adds +0 (its controls may be NaN: 0 * NaN would be NaN).
_SNIPPET = r"""
#if !defined(__CUDA_ARCH__)
{
#pragma clang fp contract(off)
    const int n_rows = u.shape[1];
    const int n_cols = u.shape[2];
    const float* wb = (const float*)((const char*)w.data + b * w.strides[0]);
    const float* ub = (const float*)((const char*)u.data + b * u.strides[0]);
    float* ob = (float*)((char*)out.data + b * out.strides[0]);
    const int k4 = (n_cols / (4 * vec)) * (4 * vec);
    const int n_tail = n_cols - k4;
    // ATen's ceil_log2 (1 for x <= 2) and level_power = max(4, ceil_log2(size) / 4)
    int lg = 1;
    if (n_rows > 2) { lg = 0; while ((1 << lg) < n_rows) ++lg; }
    const int p = lg / 4 > 4 ? lg / 4 : 4;
    const int step = 1 << p;
    const int full = (n_rows / step) * step;
    const int s_rows = n_rows / 4;
    int lg2 = 1;
    if (s_rows > 2) { lg2 = 0; while ((1 << lg2) < s_rows) ++lg2; }
    const int p2 = lg2 / 4 > 4 ? lg2 / 4 : 4;
    const int step2 = 1 << p2;
    const int full2 = (s_rows / step2) * step2;
    float a0[2048], a1[2048], a2[2048], a3[2048];
    float c[4][4][64];  // [level][slot][tail column]
    for (int k = 0; k < k4; ++k) { a0[k] = 0.0f; a1[k] = 0.0f; a2[k] = 0.0f; a3[k] = 0.0f; }
    for (int j = 0; j < 4; ++j)
        for (int r = 0; r < 4; ++r)
            for (int k = 0; k < n_tail; ++k) c[j][r][k] = 0.0f;
    for (int n = 0; n < n_rows; ++n) {
        const float wn = wb[n];
        const bool used = wn != 0.0f;
        const float* un = ub + (long)n * n_cols;
        if (n + 8 < n_rows) {  // row n + 8's lines now: one stream alone reads at half speed
            const char* ahead = (const char*)(un + 8 * n_cols);
            for (int off = 0; off < n_cols * 4; off += 64) __builtin_prefetch(ahead + off);
        }
        if (used) {
            for (int k = 0; k < k4; ++k) a0[k] = a0[k] + wn * un[k];
        } else {  // + 0 still: it turns a sum of -0 into +0, as torch's does
            for (int k = 0; k < k4; ++k) a0[k] = a0[k] + 0.0f;
        }
        const int i = n + 1;
        if (i <= full && (i & (step - 1)) == 0) {
            for (int k = 0; k < k4; ++k) { a1[k] = a1[k] + a0[k]; a0[k] = 0.0f; }
            if ((i & ((step - 1) << p)) == 0) {
                for (int k = 0; k < k4; ++k) { a2[k] = a2[k] + a1[k]; a1[k] = 0.0f; }
                if ((i & ((step - 1) << (2 * p))) == 0) {
                    for (int k = 0; k < k4; ++k) { a3[k] = a3[k] + a2[k]; a2[k] = 0.0f; }
                }
            }
        }
        if (n_tail == 0) continue;
        if (n < 4 * s_rows) {
            const int r = n & 3;
            for (int k = 0; k < n_tail; ++k) {
                const float v = used ? wn * un[k4 + k] : 0.0f;
                c[0][r][k] = c[0][r][k] + v;
            }
            const int i2 = (n >> 2) + 1;
            if (r == 3 && i2 <= full2 && (i2 & (step2 - 1)) == 0) {
                for (int j = 1; j < 4; ++j) {
                    for (int s = 0; s < 4; ++s)
                        for (int k = 0; k < n_tail; ++k) {
                            c[j][s][k] = c[j][s][k] + c[j - 1][s][k];
                            c[j - 1][s][k] = 0.0f;
                        }
                    if ((i2 & ((step2 - 1) << (j * p2))) != 0) break;
                }
            }
            if (n == 4 * s_rows - 1) {  // the interleaved sums are complete: collapse them
                for (int s = 0; s < 4; ++s)
                    for (int k = 0; k < n_tail; ++k) {
                        c[0][s][k] = c[0][s][k] + c[1][s][k];
                        c[0][s][k] = c[0][s][k] + c[2][s][k];
                        c[0][s][k] = c[0][s][k] + c[3][s][k];
                    }
            }
        } else {
            for (int k = 0; k < n_tail; ++k) {
                const float v = used ? wn * un[k4 + k] : 0.0f;
                c[0][0][k] = c[0][0][k] + v;
            }
        }
    }
    for (int k = 0; k < k4; ++k) {
        float s = a0[k] + a1[k];
        s = s + a2[k];
        s = s + a3[k];
        ob[k] = 0.0f + s;
    }
    for (int k = 0; k < n_tail; ++k) {
        float s = c[0][0][k] + c[0][1][k];
        s = s + c[0][2][k];
        s = s + c[0][3][k];
        ob[k4 + k] = 0.0f + s;
    }
}
#endif
"""


@wp.func_native(_SNIPPET)
def _weighted_row(
    w: wp.array2d(dtype=float),
    u: wp.array3d(dtype=float),
    out: wp.array2d(dtype=float),
    b: int,
    vec: int,
): ...


@wp.kernel
def weighted_sum_kernel(
    w: wp.array2d(dtype=float),
    u: wp.array3d(dtype=float),
    vec: int,
    out: wp.array2d(dtype=float),
):
    """Thread b: ``out[b] = sum_n (w[b, n] * u[b, n] if w[b, n] != 0 else 0)`` in torch's
    order for float vectors of ``vec`` lanes, CPU only.

    ``w`` (B, N), ``u`` (B, N, K) and ``out`` (B, K), each row contiguous, 1 <= K <= 2048.
    """
    b = wp.tid()
    _weighted_row(w, u, out, b, vec)


def _vector_width() -> int | None:
    """Floats in one of torch's CPU vectors (``at::vec::Vectorized<float>::size()``)."""
    capability = torch.backends.cpu.get_cpu_capability()
    return {"AVX512": 16, "AVX2": 8}.get(capability)


class WeightedSum:
    """``torch.where(w != 0, w * U, 0).sum(1)`` for CPU float32 tensors by one kernel pass,
    bit for bit torch's (module docstring), where torch sums on one thread (a thread pool
    splits the sum differently); :meth:`fits` says where, else the caller runs torch."""

    def __init__(self):
        self._launches: dict = {}
        self._checked: dict[tuple[int, int], bool] = {}
        self._vec = _vector_width()

    def fits(self, w: torch.Tensor, samples: torch.Tensor) -> bool:
        """Whether the kernel computes this sum as torch would, and faster: ``w`` (B, N) or
        (B, N, 1, ...) and ``samples`` (B, N, ...) contiguous float32 CPU tensors of at least
        :data:`MIN_FLOATS` floats, no gradient, one torch thread, and a shape whose order
        matched torch's on a probe."""
        if samples.numel() < MIN_FLOATS or self._vec is None or samples.dim() < 3:
            return False
        if not (samples.is_cpu and w.is_cpu) or torch.get_num_threads() != 1:
            return False
        if samples.dtype != torch.float32 or w.dtype != torch.float32:
            return False
        if not (samples.is_contiguous() and w.is_contiguous()):
            return False
        if torch.is_grad_enabled() and (w.requires_grad or samples.requires_grad):
            return False
        n, k = samples.shape[1], samples[0, 0].numel()
        if not self._vec <= k <= MAX_COLUMNS or w.shape[:2] != samples.shape[:2]:
            return False
        if w.numel() != samples.shape[0] * n:  # (B, N) or (B, N, 1, ...)
            return False
        ok = self._checked.get((n, k))
        if ok is None:
            ok = self._checked[(n, k)] = self._probe(n, k)
        return ok

    def _probe(self, n: int, k: int) -> bool:
        """The kernel against torch on random data of this shape: rows of widely spread
        magnitudes (so that another order changes the last bits) and some zero weights."""
        g = torch.Generator().manual_seed(n * 4099 + k)
        u = torch.randn(2, n, k, generator=g) * torch.rand(2, n, 1, generator=g).mul(8).exp2()
        w = torch.rand(2, n, generator=g).where(torch.rand(2, n, generator=g) > 0.2, 0.0)
        expected = torch.where(w[..., None] != 0, w[..., None] * u, 0.0).sum(1)
        same = torch.equal(self._run(w, u).view(torch.int32), expected.view(torch.int32))
        if not same:
            log.debug("weighted sum: torch's order differs for N=%d, K=%d; torch runs it", n, k)
        return same

    def __call__(self, w: torch.Tensor, samples: torch.Tensor) -> torch.Tensor:
        """``sum_n where(w != 0, w U, 0)``: ``w`` (B, N) or (B, N, 1, ...), ``samples``
        (B, N, *rest), as :meth:`fits` takes them; returns (B, *rest)."""
        b, n = samples.shape[:2]
        out = self._run(w.view(b, n), samples.view(b, n, -1))
        return out.view(b, *samples.shape[2:])

    def _run(self, w: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        out = torch.empty(u.shape[0], u.shape[2], dtype=u.dtype)
        key = (w.shape, u.shape)
        entry = self._launches.get(key)
        arrays = (w, u, out)
        if entry is None:
            cmd = wp.launch(
                weighted_sum_kernel,
                dim=u.shape[0],
                inputs=[w, u, self._vec],
                outputs=[out],
                device="cpu",
                record_cmd=True,
            )
            self._launches[key] = (cmd, [t.data_ptr() for t in arrays])
        else:
            cmd, ptrs = entry
            repoint(cmd, ptrs, (0, 1, 3), arrays)
        cmd.launch()
        return out
