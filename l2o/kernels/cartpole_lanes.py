"""The cart-pole rollout and swing-up cost over ``LANES`` samples per Warp thread, for the CPU.

Warp's CPU backend runs a launch's threads one after the other in scalar code, so the
fused kernel of :mod:`l2o.dynamics.cartpole_warp` costs one scalar RK4 step per sample
and step. :func:`rollout_cost_lanes_kernel` is the same rollout and cost in the compiler's
8-wide C++ vector types (``wp.func_native``), one vector instruction for 8 samples. Every
operation is the scalar kernel's, in its order and rounding (no contraction into fused
multiply-adds; clamp and abs with Warp's scalar semantics), and sin and cos, which the
scalar kernel takes from the C library (``sinf``, ``cosf``), are that library's algorithm
in vector form where it is glibc's (:func:`vector_trig_matches`), its calls lane by lane
elsewhere: costs and states are bit for bit the scalar kernel's.

Samples are grouped across environments: thread g rolls out the flattened samples
``LANES g .. LANES g + LANES - 1`` of the (B, N) grid (past the last one: the last, again),
so only the last group of the whole launch has idle lanes.
"""

from __future__ import annotations

import functools

import warp as wp

from l2o._warp import init_warp

init_warp()  # one quiet initialisation, shared by every kernel module

#: samples per thread of :func:`rollout_cost_lanes_kernel` (one AVX register of floats)
LANES = 8

# Shared by the kernels' C++ bodies: 8-wide vector types and Warp's scalar semantics.
_PRELUDE = r"""
#pragma clang fp contract(off)
    typedef float v8 __attribute__((ext_vector_type(8)));
    typedef int v8i __attribute__((ext_vector_type(8)));
    typedef double v8d __attribute__((ext_vector_type(8)));
    // lanes of x where the mask m is set, of y elsewhere
    #define L2O_SEL(m, x, y) ((v8)((((v8i)(x)) & (m)) | (((v8i)(y)) & ~(m))))
    // Warp's max/min on floats: (a >= b) ? a : ((b == b) ? b : a), lane by lane
    #define L2O_MAX(x, y) L2O_SEL((x) >= (y), x, L2O_SEL((y) == (y), y, x))
    #define L2O_MIN(x, y) L2O_SEL((x) <= (y), x, L2O_SEL((y) == (y), y, x))
    #define L2O_ABS(x) ((v8)(((v8i)(x)) & 0x7fffffff))
    #define L2O_FMA(a, b, c) __builtin_elementwise_fma(a, b, c)
"""
_UNDEF = "".join(f"    #undef L2O_{m}\n" for m in "SEL MAX MIN ABS FMA ACC SINCOS COST".split())

# sin and cos of 8 floats, each lane the bits of wp::sin and wp::cos, which call the C
# library's sinf and cosf: with ``vector_trig``, glibc's algorithm (as in glibc 2.36; its
# build for x86-64 CPUs with FMA and AVX2, which glibc selects on them) in vector form, the
# same double-precision operations and fused multiply-adds: a reduction by a multiple of pi/2
# for |y| < 120 (none for |y| < pi/4), one polynomial for sin, one for cos, rounded to
# float. Lanes outside that range (|y| >= 120, inf, NaN) call sinf and cosf. Without
# ``vector_trig`` (a C library this does not match: :func:`vector_trig_matches`), every
# lane calls them.
_SINCOS = r"""
    auto l2o_sincos = [&](const v8 y, v8& sin_out, v8& cos_out) {
        if (!vector_trig) {
            for (int k = 0; k < 8; ++k) { sin_out[k] = wp::sin(y[k]); cos_out[k] = wp::cos(y[k]); }
            return;
        }
        const v8i top = (((v8i)y) >> 20) & 0x7ff;
        const v8i big = top > 0x42e;
        const v8i small = top < 0x3f4;
        const v8i tiny = top < 0x398;
        const v8d yd = __builtin_convertvector(L2O_SEL(big, (v8)0.0f, y), v8d);
        const v8d q = yd * 0x1.45f306dc9c883p+23;
        v8i n = __builtin_convertvector(q, v8i);
        n = ((n + 0x800000) >> 24) & ~small;
        const v8d r = L2O_FMA(-__builtin_convertvector(n, v8d), (v8d)0x1.921fb54442d18p+0, yd);
        const v8d x2 = r * r;
        const v8d xs = r * __builtin_convertvector(1 - ((n + 1) & 2), v8d);
        const v8d x3 = x2 * xs;
        const v8d s1p = L2O_FMA(x2, (v8d)-0x1.994eb3774cf24p-13, (v8d)0x1.1107605230bc4p-7);
        const v8d x7 = x2 * x3;
        const v8d ss = L2O_FMA(x3, (v8d)-0x1.555545995a603p-3, xs);
        const v8d sv = L2O_FMA(x7, s1p, ss);
        const v8d x4 = x2 * x2;
        const v8d c1p = L2O_FMA(x2, (v8d)-0x1.ffffffd0c621cp-2, (v8d)0x1p0);
        const v8d c2p = L2O_FMA(x2, (v8d)0x1.99343027bf8c3p-16, (v8d)-0x1.6c087e89a359dp-10);
        const v8d x6 = x2 * x4;
        const v8d cc = L2O_FMA(x4, (v8d)0x1.55553e1068f19p-5, c1p);
        // glibc's second table (n & 2) negates the cos coefficients: the same value, negated
        const v8d cv = L2O_FMA(c2p, x6, cc) * __builtin_convertvector(1 - (n & 2), v8d);
        const v8 sf = __builtin_convertvector(sv, v8);
        const v8 cf = __builtin_convertvector(cv, v8);
        const v8i odd = (n & 1) != 0;
        v8 so = L2O_SEL(tiny, y, L2O_SEL(odd, cf, sf));
        v8 co = L2O_SEL(tiny, (v8)1.0f, L2O_SEL(odd, sf, cf));
        if (__builtin_reduce_or(big)) {
            for (int k = 0; k < 8; ++k) {
                if (big[k]) { so[k] = wp::sin(y[k]); co[k] = wp::cos(y[k]); }
            }
        }
        sin_out = so;
        cos_out = co;
    };
"""

# The cos of a state's angle serves its cost and the next step's first derivative alike:
# it is computed once per state (the scalar kernel computes it twice, to the same bits).
_BODY = r"""
    const int samples = forces.shape[1];
    const int horizon = forces.shape[2];
    const int last = forces.shape[0] * samples - 1;
    const int stride_t = forces.strides[2];
    const char* row[8];
    int bi[8], ni[8];
    v8 s0, s1, s2, s3;
    for (int k = 0; k < 8; ++k) {
        const int flat = wp::min(8 * group + k, last);
        bi[k] = flat / samples;
        ni[k] = flat - bi[k] * samples;
        row[k] = (const char*)wp::address(forces, bi[k], ni[k], 0);
        const wp::vec4 st = *wp::address(start, bi[k]);
        s0[k] = st[0];
        s1[k] = st[1];
        s2[k] = st[2];
        s3[k] = st[3];
    }
    const float cart_mass = *wp::address(phys, 0);
    const float pole_mass = *wp::address(phys, 1);
    const float half_length = *wp::address(phys, 2);
    const float gravity = *wp::address(phys, 3);
    const float max_force = *wp::address(phys, 4);
    const float cart_friction = *wp::address(phys, 5);
    const float pole_friction = *wp::address(phys, 6);
    const float total_mass = cart_mass + pole_mass;
    const float pm_l = pole_mass * half_length;
    const float four_thirds = 4.0f / 3.0f;
    const float w_angle = *wp::address(weights, 0);
    const float w_position = *wp::address(weights, 1);
    const float w_velocity = *wp::address(weights, 2);
    const float w_angular = *wp::address(weights, 3);
    const float w_force = *wp::address(weights, 4);
    const float w_terminal = *wp::address(weights, 5);
    const float rail_limit = *wp::address(weights, 6);
    const float rail_penalty = *wp::address(weights, 7);
    const float h = dt / (float)substeps;
    const float half_h = 0.5f * h;
    const float sixth_h = h / 6.0f;
    const v8 lo = -max_force;
    const v8 hi = max_force;
    const v8 one = 1.0f;
    v8 sn, cs;
    l2o_sincos(s2, sn, cs);
    // _derivative's accelerations of (x_dot, theta_dot) at an angle with sin a, cos c
    #define L2O_ACC(xd, td, a, c, xacc, tacc) { \
        v8 e = cart_friction * (xd); e = u - e; \
        v8 f = pm_l * (td); f = f * (td); f = f * (a); e = e + f; \
        const v8 temp = e / total_mass; \
        v8 pivot = pole_friction * (td); pivot = pivot / pm_l; \
        v8 num = gravity * (a); f = (c) * temp; num = num - f; num = num - pivot; \
        v8 den = pole_mass * (c); den = den * (c); den = den / total_mass; \
        den = four_thirds - den; den = half_length * den; \
        tacc = num / den; \
        f = pm_l * tacc; f = f * (c); f = f / total_mass; \
        xacc = temp - f; }
    #define L2O_SINCOS(x, a, c) l2o_sincos(x, a, c)
    // _state_cost of the state (s0, s1, s2, s3) whose cos(angle) is c
    #define L2O_COST(c, out) { \
        v8 sc = one - (c); sc = w_angle * sc; \
        v8 q = w_position * s0; q = q * s0; sc = sc + q; \
        q = w_velocity * s1; q = q * s1; sc = sc + q; \
        q = w_angular * s3; q = q * s3; sc = sc + q; \
        const v8i rail = L2O_ABS(s0) > rail_limit; \
        q = sc + rail_penalty; \
        out = L2O_SEL(rail, q, sc); }
    v8 total = 0.0f;
    for (int t = 0; t < horizon; ++t) {
        v8 u;
        for (int k = 0; k < 8; ++k) u[k] = *(const float*)(row[k] + t * stride_t);
        u = L2O_MIN(L2O_MAX(lo, u), hi);
        for (int sub = 0; sub < substeps; ++sub) {
            v8 xa1, ta1, xa2, ta2, xa3, ta3, xa4, ta4, a, c, m;
            L2O_ACC(s1, s3, sn, cs, xa1, ta1);
            // k2 at s + (h/2) k1 (the position's component is not read by _derivative)
            m = half_h * xa1; const v8 y1 = s1 + m;
            m = half_h * s3; const v8 y2 = s2 + m;
            m = half_h * ta1; const v8 y3 = s3 + m;
            L2O_SINCOS(y2, a, c);
            L2O_ACC(y1, y3, a, c, xa2, ta2);
            // k3 at s + (h/2) k2
            m = half_h * xa2; const v8 z1 = s1 + m;
            m = half_h * y3; const v8 z2 = s2 + m;
            m = half_h * ta2; const v8 z3 = s3 + m;
            L2O_SINCOS(z2, a, c);
            L2O_ACC(z1, z3, a, c, xa3, ta3);
            // k4 at s + h k3
            m = h * xa3; const v8 w1 = s1 + m;
            m = h * z3; const v8 w2 = s2 + m;
            m = h * ta3; const v8 w3 = s3 + m;
            L2O_SINCOS(w2, a, c);
            L2O_ACC(w1, w3, a, c, xa4, ta4);
            // s + (h/6) (k1 + 2 k2 + 2 k3 + k4), component by component
            m = 2.0f * y1; v8 r = s1 + m; m = 2.0f * z1; r = r + m; r = r + w1;
            r = sixth_h * r; const v8 n0 = s0 + r;
            m = 2.0f * xa2; r = xa1 + m; m = 2.0f * xa3; r = r + m; r = r + xa4;
            r = sixth_h * r; const v8 n1 = s1 + r;
            m = 2.0f * y3; r = s3 + m; m = 2.0f * z3; r = r + m; r = r + w3;
            r = sixth_h * r; const v8 n2 = s2 + r;
            m = 2.0f * ta2; r = ta1 + m; m = 2.0f * ta3; r = r + m; r = r + ta4;
            r = sixth_h * r; const v8 n3 = s3 + r;
            s0 = n0; s1 = n1; s2 = n2; s3 = n3;
            L2O_SINCOS(s2, sn, cs);
        }
        v8 g;
        L2O_COST(cs, g);
        total = total + g;
        v8 e = w_force * u; e = e * u;
        total = total + e;
        if (write_states != 0) {
            for (int k = 0; k < 8; ++k)
                *wp::address(states, bi[k], ni[k], t) = wp::vec4(s0[k], s1[k], s2[k], s3[k]);
        }
    }
    v8 g;
    L2O_COST(cs, g);
    g = w_terminal * g;
    total = total + g;
    for (int k = 0; k < 8; ++k) *wp::address(costs, bi[k], ni[k]) = total[k];
"""

_SNIPPET = "#if !defined(__CUDA_ARCH__)\n{\n" + _PRELUDE + _SINCOS + _BODY + _UNDEF + "}\n#endif\n"


@wp.func_native(_SNIPPET)
def _rollout_cost_lanes(
    start: wp.array(dtype=wp.vec4),
    forces: wp.array3d(dtype=float),
    phys: wp.array(dtype=float),
    weights: wp.array(dtype=float),
    dt: float,
    substeps: int,
    write_states: int,
    vector_trig: int,
    costs: wp.array2d(dtype=float),
    states: wp.array3d(dtype=wp.vec4),
    group: int,
): ...


@wp.kernel
def rollout_cost_lanes_kernel(
    start: wp.array(dtype=wp.vec4),
    forces: wp.array3d(dtype=float),
    phys: wp.array(dtype=float),
    weights: wp.array(dtype=float),
    dt: float,
    substeps: int,
    write_states: int,
    vector_trig: int,
    costs: wp.array2d(dtype=float),
    states: wp.array3d(dtype=wp.vec4),
):
    """The scalar rollout kernel's costs and states with LANES samples per thread, CPU
    only: thread g rolls out the flattened (B, N) samples LANES g .. LANES g + LANES - 1
    (past the last one: the last, again), every operation the scalar kernel's in the same
    order, so costs and states are bit for bit the same. Launch ``ceil(B N / LANES)``
    threads; the arguments as for the scalar kernel (``start`` (B,), ``forces``
    (B, N, H), ``costs`` (B, N), ``states`` (B, N, H) when ``write_states``)."""
    group = wp.tid()
    _rollout_cost_lanes(
        start,
        forces,
        phys,
        weights,
        dt,
        substeps,
        write_states,
        vector_trig,
        costs,
        states,
        group,
    )


#: float32 arguments (bit patterns; :func:`check_arguments` adds their negatives) where
#: glibc's sinf or cosf algorithm evaluated without fused multiply-adds (its build for CPUs
#: without FMA) gives other bits than with them: all 17 such arguments with 0 < y < 120
FMA_SENSITIVE = (
    0x418A3ADB, 0x418A3ADC, 0x418A3ADD, 0x418A3ADE, 0x41BC76D9, 0x4202EB4B, 0x4255B0A9,
    0x42687A55, 0x4280CE28, 0x42870E40, 0x42A35C07, 0x42A35D44, 0x42A97360, 0x42C55FAA,
    0x42CF5854, 0x42D8D23E, 0x42E87A55,
)  # fmt: skip


@wp.func_native(
    "#if !defined(__CUDA_ARCH__)\n{\n" + _PRELUDE + "    const int vector_trig = 1;\n" + _SINCOS
    + r"""
    v8 y, s, c;
    for (int k = 0; k < 8; ++k) y[k] = *wp::address(args, 8 * group + k);
    l2o_sincos(y, s, c);
    for (int k = 0; k < 8; ++k) {
        *wp::address(sin_out, 8 * group + k) = s[k];
        *wp::address(cos_out, 8 * group + k) = c[k];
    }
""" + _UNDEF + "}\n#endif\n"
)  # fmt: skip
def _sincos_lanes(
    args: wp.array(dtype=float),
    sin_out: wp.array(dtype=float),
    cos_out: wp.array(dtype=float),
    group: int,
): ...


@wp.kernel
def _sincos_lanes_kernel(
    args: wp.array(dtype=float), sin_out: wp.array(dtype=float), cos_out: wp.array(dtype=float)
):
    _sincos_lanes(args, sin_out, cos_out, wp.tid())


@wp.kernel
def _sincos_kernel(
    args: wp.array(dtype=float), sin_out: wp.array(dtype=float), cos_out: wp.array(dtype=float)
):
    i = wp.tid()
    sin_out[i] = wp.sin(args[i])
    cos_out[i] = wp.cos(args[i])


def check_arguments():
    """The (M,) float32 arguments, M a multiple of LANES, that :func:`vector_trig_matches`
    compares: :data:`FMA_SENSITIVE` and their negatives, then a spread over every branch
    (tiny, |y| < pi/4, the reduction, |y| >= 120, infinities, NaN)."""
    import torch

    bits = torch.tensor(FMA_SENSITIVE, dtype=torch.int32)
    sensitive = bits.view(torch.float32)
    spread = torch.cat(
        [
            torch.logspace(-45, 2.2, 4000, base=10.0, dtype=torch.float64).float(),
            torch.linspace(0.0, 125.0, 8000),
            torch.tensor([0.0, 7.0e-46, 2.0**-12, 0.78539816, 120.0, 1.0e30]),
            torch.tensor([float("inf"), float("nan")]),
        ]
    )
    values = torch.cat([sensitive, -sensitive, spread, -spread])
    pad = -len(values) % LANES
    return torch.cat([values, values[:pad]]).contiguous()


def vector_trig_matches() -> bool:
    """Whether the lanes' vector sin and cos give the C library's sinf and cosf bits (those
    of Warp's scalar wp.sin and wp.cos) on :func:`check_arguments`: True with glibc's
    FMA build (x86-64 CPUs with FMA and AVX2; glibc 2.36 on this project's machine, where
    they are equal over every float with |y| < 120), False where the library computes
    otherwise, and the lanes kernel then calls sinf and cosf lane by lane. Run once per
    process, on first use."""
    return _vector_trig_matches()


@functools.cache
def _vector_trig_matches() -> bool:
    import torch

    args = check_arguments()
    got = [torch.empty_like(args) for _ in range(2)]
    want = [torch.empty_like(args) for _ in range(2)]
    for kernel, dim, out in (
        (_sincos_lanes_kernel, len(args) // LANES, got),
        (_sincos_kernel, len(args), want),
    ):
        wp.launch(
            kernel,
            dim=dim,
            inputs=[wp.from_torch(args)] + [wp.from_torch(t) for t in out],
            device="cpu",
        )
    return all(
        torch.equal(g.view(torch.int32), w.view(torch.int32))
        for g, w in zip(got, want, strict=True)
    )
