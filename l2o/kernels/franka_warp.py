"""Warp kernels of the Franka kinematic MPC model: fused horizon rollout, costs and FK.

One thread per (environment b, sample n) integrates the whole horizon (semi-implicit
Euler on joint accelerations), chains the 7 joint transforms at every step and accumulates
the cost terms, so one launch per MPC step replaces H x (FK + cost) torch ops and the
(B, N, H, S) states never touch memory unless asked for (``write_states``).

Conventions (shared with :mod:`l2o.robots.panda` and the torch reference):

* state (22,) = q (7), dq (7), ddq (7), t (1): ddq is the last (clamped) acceleration,
  t the model time, s;
* step h: ddq = clamp(u_h, a_low, a_high); dq += ddq dt_h; q += dq dt_h; t += dt_h;
* cost parameters ``w`` (:data:`NUM_PARAMS`,) at the slots named below; the cost at step h
  (after the step) is

  - goal:        W_GOAL |p_ee - g| (+ W_GOAL_TERMINAL |p_ee - g| at h = H - 1)
  - orientation: W_ROT (1 - <q_ee, q_g>^2) (+ W_ROT_TERMINAL at h = H - 1)
  - joint limits: W_QLIM sum_j relu(q_j - (q_max_j - m)) + relu((q_min_j + m) - q_j)
  - velocity limits: W_VLIM sum_j relu(|dq_j| - s v_max_j)
  - stop: W_STOP sum_j relu(|dq_j| - a_stop (t_end - t_h))^2  (able to brake by the horizon
    end; squared, so that it is smooth where the allowed speed reaches 0 at the end)
  - smoothness: W_SMOOTH |ddq_h - ddq_{h-1}|^2 (h >= 1) + W_EFFORT |ddq_h|^2.

Warp quaternions are (x, y, z, w); goal quaternions come in (w, x, y, z) like MuJoCo's.

:func:`rollout_cost_lanes_kernel` is the same rollout and costs (no orientation term, no
states) over ``LANES`` samples per thread in C++ vector types, for the CPU, where Warp runs
a launch's threads one after the other: same floats, one vector instruction for 8 samples.
"""

from __future__ import annotations

import warp as wp

from l2o._warp import init_warp
from l2o.kernels.franka_layout import (  # noqa: F401  (re-exported for callers)
    NUM_JOINTS,
    NUM_PARAMS,
    QLIM_MARGIN,
    STATE_DIM,
    STOP_DECEL,
    VLIM_SCALE,
    W_EFFORT,
    W_GOAL,
    W_GOAL_TERMINAL,
    W_QLIM,
    W_ROT,
    W_ROT_TERMINAL,
    W_SMOOTH,
    W_STOP,
    W_VLIM,
)

init_warp()  # one quiet initialisation, shared by every kernel module

vec7 = wp.types.vector(length=7, dtype=wp.float32)


@wp.func
def dh_link(rot: wp.mat33, pos: wp.vec3, offset: wp.vec3, cs_alpha: wp.vec2, angle: float):
    return dh_link_cs(rot, pos, offset, cs_alpha, wp.cos(angle), wp.sin(angle))


@wp.func
def rotate_cs(c: float, s: float, delta: float) -> wp.vec2:
    """(cos, sin) of angle + delta from those of angle: sin and cos are over half of the
    FK's time on a CPU, and along a rollout each joint moves by a small delta per step, so
    a short polynomial (|delta| < 0.25 rad: truncation < 1e-9) and one Newton step back to
    the unit circle replace them; larger steps call sin and cos."""
    if wp.abs(delta) > 0.25:
        return wp.vec2(0.0, 0.0)  # caller recomputes
    d2 = delta * delta
    sd = delta * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)))
    cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0))
    cn = c * cd - s * sd
    sn = s * cd + c * sd
    k = 1.5 - 0.5 * (cn * cn + sn * sn)
    return wp.vec2(cn * k, sn * k)


@wp.func
def dh_link_cs(
    rot: wp.mat33, pos: wp.vec3, offset: wp.vec3, cs_alpha: wp.vec2, cq: float, sq: float
):
    """Link j+1 from link j's world pose (rot, pos): pos' = pos + rot offset,
    rot' = rot RotX(alpha) RotZ(angle). Exploits the modified-DH form (fixed rotations
    about x, joints about z) to use 24 instead of 63 multiplies per joint."""
    new_pos = pos + rot * offset
    ca = cs_alpha[0]
    sa = cs_alpha[1]
    # columns of rot RotX(alpha)
    c0 = wp.vec3(rot[0, 0], rot[1, 0], rot[2, 0])
    r1 = wp.vec3(rot[0, 1], rot[1, 1], rot[2, 1])
    r2 = wp.vec3(rot[0, 2], rot[1, 2], rot[2, 2])
    c1 = r1 * ca + r2 * sa
    c2 = r2 * ca - r1 * sa
    n0 = c0 * cq + c1 * sq
    n1 = c1 * cq - c0 * sq
    return wp.matrix_from_cols(n0, n1, c2), new_pos


@wp.func
def hinge(x: float) -> float:
    return wp.max(x, 0.0)


@wp.kernel
def fk_kernel(
    q: wp.array2d(dtype=float),
    offsets: wp.array(dtype=wp.vec3),
    alphas: wp.array(dtype=wp.vec2),
    ee: wp.array(dtype=wp.transform),
    sphere_start: wp.array(dtype=wp.int32),
    sphere_center: wp.array(dtype=wp.vec3),
    ee_out: wp.array(dtype=wp.transform),
    spheres_out: wp.array2d(dtype=wp.vec3),
):
    """q (M, 7) -> end-effector pose (M,) and sphere centres (M, K), world frame.

    ``offsets`` (7,), ``alphas`` (7,) (cos, sin): link j+1's origin and x-rotation in link
    j at q = 0; ``ee`` (1,): the end effector in link 7.
    """
    i = wp.tid()
    rot = wp.identity(n=3, dtype=float)
    pos = wp.vec3(0.0, 0.0, 0.0)
    for s in range(sphere_start[0], sphere_start[1]):
        spheres_out[i, s] = sphere_center[s]
    for j in range(NUM_JOINTS):
        rot, pos = dh_link(rot, pos, offsets[j], alphas[j], q[i, j])
        for s in range(sphere_start[j + 1], sphere_start[j + 2]):
            spheres_out[i, s] = pos + rot * sphere_center[s]
    x = wp.transform(pos, wp.quat_from_matrix(rot))
    ee_out[i] = wp.transform_multiply(x, ee[0])


@wp.kernel
def rollout_kernel(
    state: wp.array2d(dtype=float),
    actions: wp.array4d(dtype=float),
    dts: wp.array(dtype=float),
    offsets: wp.array(dtype=wp.vec3),
    alphas: wp.array(dtype=wp.vec2),
    ee: wp.array(dtype=wp.transform),
    limits: wp.array2d(dtype=float),
    goal: wp.array2d(dtype=float),
    goal_quat: wp.array2d(dtype=float),
    w: wp.array(dtype=float),
    compute_cost: int,
    use_rot: int,
    write_states: int,
    states_out: wp.array4d(dtype=float),
    cost_out: wp.array2d(dtype=float),
):
    """One thread per (b, n): roll out actions (B, N, H, 7) from state (B, 22).

    ``limits`` (5, 7): a_low, a_high, q_min, q_max, v_max. ``goal`` (B, 3), ``goal_quat``
    (B, 4) (w, x, y, z), read only when used. Writes ``cost_out`` (B, N) when
    ``compute_cost``, ``states_out`` (B, N, H, 22) when ``write_states``.
    """
    b, n = wp.tid()
    horizon = actions.shape[2]
    q = vec7()
    dq = vec7()
    ddq_prev = vec7()
    cq = vec7()
    sq = vec7()
    lo = vec7()
    hi = vec7()
    qlo = vec7()
    qhi = vec7()
    vmax = vec7()
    margin = w[QLIM_MARGIN]
    vscale = w[VLIM_SCALE]
    for j in range(NUM_JOINTS):
        q[j] = state[b, j]
        dq[j] = state[b, NUM_JOINTS + j]
        cq[j] = wp.cos(q[j])
        sq[j] = wp.sin(q[j])
        lo[j] = limits[0, j]
        hi[j] = limits[1, j]
        qlo[j] = limits[2, j] + margin
        qhi[j] = limits[3, j] - margin
        vmax[j] = vscale * limits[4, j]
    t = state[b, 3 * NUM_JOINTS]
    t_end = t
    for h in range(horizon):
        t_end += dts[h]
    g = wp.vec3(0.0, 0.0, 0.0)
    gq = wp.quat_identity()
    if compute_cost != 0:
        g = wp.vec3(goal[b, 0], goal[b, 1], goal[b, 2])
        if use_rot != 0:
            gq = wp.quat(goal_quat[b, 1], goal_quat[b, 2], goal_quat[b, 3], goal_quat[b, 0])
    ee_x = ee[0]
    ee_p = wp.transform_get_translation(ee_x)
    w_goal = w[W_GOAL]
    w_qlim = w[W_QLIM]
    w_vlim = w[W_VLIM]
    w_stop = w[W_STOP]
    a_stop = w[STOP_DECEL]
    w_smooth = w[W_SMOOTH]
    w_effort = w[W_EFFORT]
    total = float(0.0)  # noqa: UP018  (warp: a dynamic variable, not a constant)
    for h in range(horizon):
        dt = dts[h]
        t += dt
        t_left = t_end - t
        c = float(0.0)  # noqa: UP018
        for j in range(NUM_JOINTS):
            a = wp.clamp(actions[b, n, h, j], lo[j], hi[j])
            v = dq[j] + a * dt
            p = q[j] + v * dt
            dq[j] = v
            q[j] = p
            if compute_cost != 0:
                cs = rotate_cs(cq[j], sq[j], v * dt)
                if cs[0] == 0.0 and cs[1] == 0.0:
                    cs = wp.vec2(wp.cos(p), wp.sin(p))
                cq[j] = cs[0]
                sq[j] = cs[1]
                c += w_qlim * (hinge(p - qhi[j]) + hinge(qlo[j] - p))
                av = wp.abs(v)
                c += w_vlim * hinge(av - vmax[j])
                over = hinge(av - a_stop * t_left)
                c += w_stop * over * over
                c += w_effort * a * a
                if h > 0:
                    da = a - ddq_prev[j]
                    c += w_smooth * da * da
            if write_states != 0:
                states_out[b, n, h, j] = p
                states_out[b, n, h, NUM_JOINTS + j] = v
                states_out[b, n, h, 2 * NUM_JOINTS + j] = a
            ddq_prev[j] = a
        if write_states != 0:
            states_out[b, n, h, 3 * NUM_JOINTS] = t
        if compute_cost != 0:
            rot = wp.identity(n=3, dtype=float)
            pos = wp.vec3(0.0, 0.0, 0.0)
            for j in range(NUM_JOINTS):
                rot, pos = dh_link_cs(rot, pos, offsets[j], alphas[j], cq[j], sq[j])
            ee_pos = pos + rot * ee_p
            dist = wp.length(ee_pos - g)
            wg = w_goal
            wr = w[W_ROT]
            if h == horizon - 1:
                wg += w[W_GOAL_TERMINAL]
                wr += w[W_ROT_TERMINAL]
            c += wg * dist
            if use_rot != 0:
                qee = wp.quat_from_matrix(rot) * wp.transform_get_rotation(ee_x)
                d = wp.dot(qee, gq)
                c += wr * (1.0 - d * d)
            total += c
    if compute_cost != 0:
        cost_out[b, n] = total


#: samples per thread of :func:`rollout_cost_lanes_kernel` (one AVX register of floats)
LANES = 8

# The lanes kernel's body in C++ with the compiler's 8-wide vector types: the same loop in
# Warp's vec8 compiles to scalar instructions (Warp's vector operators work element by
# element and the optimiser splits the vectors into scalars it cannot regroup), these
# compile to one AVX instruction per operation. Every operation is the scalar kernel's in
# its order and IEEE per lane (no contraction into fused multiply-adds; max/min/clamp/abs
# as Warp's scalar ones), so the costs are bit for bit those of rollout_kernel.
_LANES_SNIPPET = r"""
#if !defined(__CUDA_ARCH__)
{
#pragma clang fp contract(off)
    typedef float v8 __attribute__((ext_vector_type(8)));
    typedef int v8i __attribute__((ext_vector_type(8)));
    // Warp's max/min on floats: (a >= b) ? a : ((b == b) ? b : a), lane by lane
    #define L2O_SEL(m, x, y) ((v8)((((v8i)(x)) & (m)) | (((v8i)(y)) & ~(m))))
    #define L2O_MAX(x, y) L2O_SEL((x) >= (y), x, L2O_SEL((y) == (y), y, x))
    #define L2O_MIN(x, y) L2O_SEL((x) <= (y), x, L2O_SEL((y) == (y), y, x))
    #define L2O_ABS(x) ((v8)(((v8i)(x)) & 0x7fffffff))
    const int horizon = actions.shape[2];
    const int last = actions.shape[1] - 1;
    const char* row[8];
    int idx[8];
    for (int k = 0; k < 8; ++k) {
        idx[k] = wp::min(8 * group + k, last);
        row[k] = (const char*)wp::address(actions, b, idx[k], 0, 0);
    }
    const int sh = actions.strides[2];
    const int sj = actions.strides[3];
    v8 q[7], dq[7], ddq_prev[7], cq[7], sq[7];
    const float margin = *wp::address(w, QLIM_MARGIN);
    const float vscale = *wp::address(w, VLIM_SCALE);
    for (int j = 0; j < 7; ++j) {
        const float q0 = *wp::address(state, b, j);
        q[j] = q0;
        dq[j] = *wp::address(state, b, 7 + j);
        cq[j] = wp::cos(q0);
        sq[j] = wp::sin(q0);
        ddq_prev[j] = 0.0f;
    }
    float t = *wp::address(state, b, 21);
    float t_end = t;
    for (int h = 0; h < horizon; ++h) t_end = t_end + *wp::address(dts, h);
    const float g0 = *wp::address(goal, b, 0);
    const float g1 = *wp::address(goal, b, 1);
    const float g2 = *wp::address(goal, b, 2);
    const wp::vec3 ee_p = wp::transform_get_translation(*wp::address(ee, 0));
    const float w_goal = *wp::address(w, W_GOAL);
    const float w_qlim = *wp::address(w, W_QLIM);
    const float w_vlim = *wp::address(w, W_VLIM);
    const float w_stop = *wp::address(w, W_STOP);
    const float a_stop = *wp::address(w, STOP_DECEL);
    const float w_smooth = *wp::address(w, W_SMOOTH);
    const float w_effort = *wp::address(w, W_EFFORT);
    const v8 one = 1.0f;
    const v8 zero = 0.0f;
    v8 total = 0.0f;
    for (int h = 0; h < horizon; ++h) {
        const float dt = *wp::address(dts, h);
        t = t + dt;
        const float t_left = t_end - t;
        v8 c = 0.0f;
        for (int j = 0; j < 7; ++j) {
            v8 a;
            for (int k = 0; k < 8; ++k) a[k] = *(const float*)(row[k] + h * sh + j * sj);
            const v8 lo = *wp::address(limits, 0, j);
            const v8 hi = *wp::address(limits, 1, j);
            a = L2O_MIN(L2O_MAX(lo, a), hi);
            v8 ad = a * dt;
            const v8 v = dq[j] + ad;
            v8 vd = v * dt;
            const v8 p = q[j] + vd;
            dq[j] = v;
            q[j] = p;
            const v8 delta = v * dt;
            const v8 d2 = delta * delta;
            v8 x = d2 / 42.0f; x = one - x;
            v8 y = d2 / 20.0f; y = y * x; y = one - y;
            v8 z = d2 / 6.0f; z = z * y; z = one - z;
            const v8 sd = delta * z;
            x = d2 / 30.0f; x = one - x;
            y = d2 / 12.0f; y = y * x; y = one - y;
            z = d2 / 2.0f; z = z * y;
            const v8 cd = one - z;
            v8 m1 = cq[j] * cd; v8 m2 = sq[j] * sd;
            v8 cn = m1 - m2;
            m1 = sq[j] * cd; m2 = cq[j] * sd;
            v8 sn = m1 + m2;
            m1 = cn * cn; m2 = sn * sn;
            v8 kk = m1 + m2; kk = 0.5f * kk; kk = 1.5f - kk;
            cn = cn * kk;
            sn = sn * kk;
            // rare (a large step): sin and cos for the lanes past the polynomial's range
            const v8i big = L2O_ABS(delta) > 0.25f;
            if (__builtin_reduce_or(big)) {
                for (int k = 0; k < 8; ++k) {
                    if (big[k]) {
                        cn[k] = wp::cos(p[k]);
                        sn[k] = wp::sin(p[k]);
                    }
                }
            }
            cq[j] = cn;
            sq[j] = sn;
            const v8 qhi = *wp::address(limits, 3, j) - margin;
            const v8 qlo = *wp::address(limits, 2, j) + margin;
            v8 e1 = p - qhi; e1 = L2O_MAX(e1, zero);
            v8 e2 = qlo - p; e2 = L2O_MAX(e2, zero);
            e1 = e1 + e2; e1 = w_qlim * e1; c = c + e1;
            const v8 av = L2O_ABS(v);
            const v8 vmax = vscale * *wp::address(limits, 4, j);
            e1 = av - vmax; e1 = L2O_MAX(e1, zero); e1 = w_vlim * e1; c = c + e1;
            const v8 allowed = a_stop * t_left;
            v8 over = av - allowed; over = L2O_MAX(over, zero);
            e1 = w_stop * over; e1 = e1 * over; c = c + e1;
            e1 = w_effort * a; e1 = e1 * a; c = c + e1;
            if (h > 0) {
                const v8 da = a - ddq_prev[j];
                e1 = w_smooth * da; e1 = e1 * da; c = c + e1;
            }
            ddq_prev[j] = a;
        }
        // dh_link_cs on 8 samples: rot (3x3, row-major) and pos
        v8 rot[9] = {one, zero, zero, zero, one, zero, zero, zero, one};
        v8 pos[3] = {zero, zero, zero};
        for (int j = 0; j < 7; ++j) {
            const wp::vec3 off = *wp::address(offsets, j);
            const wp::vec2 al = *wp::address(alphas, j);
            const float ca = al[0];
            const float sa = al[1];
            v8 out[9];
            for (int i = 0; i < 3; ++i) {
                v8 r = rot[3 * i] * off[0];
                v8 s = rot[3 * i + 1] * off[1]; r = r + s;
                s = rot[3 * i + 2] * off[2]; r = r + s;
                pos[i] = pos[i] + r;
            }
            for (int i = 0; i < 3; ++i) {
                const v8 c0 = rot[3 * i];
                const v8 r1 = rot[3 * i + 1];
                const v8 r2 = rot[3 * i + 2];
                v8 u = r1 * ca; v8 s = r2 * sa; const v8 c1 = u + s;
                u = r2 * ca; s = r1 * sa; const v8 c2 = u - s;
                u = c0 * cq[j]; s = c1 * sq[j]; out[3 * i] = u + s;
                u = c1 * cq[j]; s = c0 * sq[j]; out[3 * i + 1] = u - s;
                out[3 * i + 2] = c2;
            }
            for (int i = 0; i < 9; ++i) rot[i] = out[i];
        }
        float wg = w_goal;
        if (h == horizon - 1) wg = wg + *wp::address(w, W_GOAL_TERMINAL);
        v8 ex[3];
        for (int i = 0; i < 3; ++i) {
            v8 r = rot[3 * i] * ee_p[0];
            v8 s = rot[3 * i + 1] * ee_p[1]; r = r + s;
            s = rot[3 * i + 2] * ee_p[2]; r = r + s;
            ex[i] = pos[i] + r;
        }
        // wp.length's sum of squares, in its order
        const v8 dx = ex[0] - g0;
        const v8 dy = ex[1] - g1;
        const v8 dz = ex[2] - g2;
        v8 len = dx * dx;
        v8 s = dy * dy; len = len + s;
        s = dz * dz; len = len + s;
        for (int k = 0; k < 8; ++k) len[k] = wp::sqrt(len[k]);
        s = wg * len; s = c + s;
        total = total + s;
    }
    for (int k = 0; k < 8; ++k) *wp::address(cost_out, b, idx[k]) = total[k];
    #undef L2O_SEL
    #undef L2O_MAX
    #undef L2O_MIN
    #undef L2O_ABS
}
#endif
"""
# the cost parameters' slots, as numbers in the C++
for _name in "QLIM_MARGIN VLIM_SCALE W_GOAL W_GOAL_TERMINAL W_QLIM W_VLIM W_STOP".split() + [
    "STOP_DECEL",
    "W_SMOOTH",
    "W_EFFORT",
]:
    _LANES_SNIPPET = _LANES_SNIPPET.replace(f"(w, {_name})", f"(w, {globals()[_name]})")
del _name


@wp.func_native(_LANES_SNIPPET)
def _rollout_cost_lanes(
    state: wp.array2d(dtype=float),
    actions: wp.array4d(dtype=float),
    dts: wp.array(dtype=float),
    offsets: wp.array(dtype=wp.vec3),
    alphas: wp.array(dtype=wp.vec2),
    ee: wp.array(dtype=wp.transform),
    limits: wp.array2d(dtype=float),
    goal: wp.array2d(dtype=float),
    w: wp.array(dtype=float),
    cost_out: wp.array2d(dtype=float),
    b: int,
    group: int,
): ...


@wp.kernel
def rollout_cost_lanes_kernel(
    state: wp.array2d(dtype=float),
    actions: wp.array4d(dtype=float),
    dts: wp.array(dtype=float),
    offsets: wp.array(dtype=wp.vec3),
    alphas: wp.array(dtype=wp.vec2),
    ee: wp.array(dtype=wp.transform),
    limits: wp.array2d(dtype=float),
    goal: wp.array2d(dtype=float),
    w: wp.array(dtype=float),
    cost_out: wp.array2d(dtype=float),
):
    """:func:`rollout_kernel`'s costs (``compute_cost``, no orientation term, no states)
    with LANES samples per thread, CPU only: thread (b, g) rolls out samples LANES g ..
    LANES g + LANES - 1 (past the last one: the last, again) in vector form, every
    operation the scalar kernel's in the same order, so the costs are bit for bit the same.
    ``cost_out`` (B, N); the other arguments as for :func:`rollout_kernel`.
    """
    b, group = wp.tid()
    _rollout_cost_lanes(
        state, actions, dts, offsets, alphas, ee, limits, goal, w, cost_out, b, group
    )
