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
states) over ``LANES`` samples per thread, for the CPU, where Warp runs a launch's threads
one after the other: same floats, fewer instructions per sample.
"""

from __future__ import annotations

import warp as wp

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

wp.config.quiet = True
wp.init()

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
vec8 = wp.types.vector(length=LANES, dtype=wp.float32)
lanes7 = wp.types.matrix(shape=(NUM_JOINTS, LANES), dtype=wp.float32)
lanes9 = wp.types.matrix(shape=(9, LANES), dtype=wp.float32)
lanes3 = wp.types.matrix(shape=(3, LANES), dtype=wp.float32)
ivec8 = wp.types.vector(length=LANES, dtype=wp.int32)


@wp.func
def hinge8(x: vec8) -> vec8:
    return wp.max(x, vec8())


@wp.func
def fill8(x: float) -> vec8:
    return vec8(x, x, x, x, x, x, x, x)


@wp.func
def dh_link8(rot: lanes9, pos: lanes3, offset: wp.vec3, cs_alpha: wp.vec2, cq: vec8, sq: vec8):
    """:func:`dh_link_cs` on LANES samples at once, the same operations in the same order:
    ``rot`` (9, LANES) row-major entries, ``pos`` (3, LANES)."""
    new_pos = lanes3()
    for i in range(3):
        r = rot[3 * i] * offset[0]
        r = r + rot[3 * i + 1] * offset[1]
        r = r + rot[3 * i + 2] * offset[2]
        new_pos[i] = pos[i] + r
    ca = cs_alpha[0]
    sa = cs_alpha[1]
    out = lanes9()
    for i in range(3):
        c0 = rot[3 * i]
        r1 = rot[3 * i + 1]
        r2 = rot[3 * i + 2]
        c1 = r1 * ca + r2 * sa
        c2 = r2 * ca - r1 * sa
        out[3 * i] = wp.cw_mul(c0, cq) + wp.cw_mul(c1, sq)
        out[3 * i + 1] = wp.cw_mul(c1, cq) - wp.cw_mul(c0, sq)
        out[3 * i + 2] = c2
    return out, new_pos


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
    with LANES samples per thread: thread (b, g) rolls out samples LANES g .. LANES g +
    LANES - 1 (past the last one: the last, again) in vector form, every operation the
    scalar kernel's in the same order, so the costs are bit for bit the same.
    ``cost_out`` (B, N); the other arguments as for :func:`rollout_kernel`.
    """
    b, group = wp.tid()
    horizon = actions.shape[2]
    last = actions.shape[1] - 1
    idx = ivec8()
    for k in range(LANES):
        idx[k] = wp.min(LANES * group + k, last)
    q = lanes7()
    dq = lanes7()
    ddq_prev = lanes7()
    cq = lanes7()
    sq = lanes7()
    margin = w[QLIM_MARGIN]
    vscale = w[VLIM_SCALE]
    for j in range(NUM_JOINTS):
        q0 = state[b, j]
        q[j] = fill8(q0)
        dq[j] = fill8(state[b, NUM_JOINTS + j])
        cq[j] = fill8(wp.cos(q0))
        sq[j] = fill8(wp.sin(q0))
    t = state[b, 3 * NUM_JOINTS]
    t_end = t
    for h in range(horizon):
        t_end += dts[h]
    g = wp.vec3(goal[b, 0], goal[b, 1], goal[b, 2])
    ee_p = wp.transform_get_translation(ee[0])
    w_goal = w[W_GOAL]
    w_qlim = w[W_QLIM]
    w_vlim = w[W_VLIM]
    w_stop = w[W_STOP]
    a_stop = w[STOP_DECEL]
    w_smooth = w[W_SMOOTH]
    w_effort = w[W_EFFORT]
    one = fill8(1.0)
    total = vec8()
    for h in range(horizon):
        dt = dts[h]
        t += dt
        t_left = t_end - t
        c = vec8()
        for j in range(NUM_JOINTS):
            a = vec8()
            for k in range(LANES):
                a[k] = actions[b, idx[k], h, j]
            a = wp.min(wp.max(fill8(limits[0, j]), a), fill8(limits[1, j]))
            v = dq[j] + a * dt
            p = q[j] + v * dt
            dq[j] = v
            q[j] = p
            delta = v * dt
            d2 = wp.cw_mul(delta, delta)
            sd = wp.cw_mul(
                delta, one - wp.cw_mul(d2 / 6.0, one - wp.cw_mul(d2 / 20.0, one - d2 / 42.0))
            )
            cd = one - wp.cw_mul(d2 / 2.0, one - wp.cw_mul(d2 / 12.0, one - d2 / 30.0))
            cc = cq[j]
            ss = sq[j]
            cn = wp.cw_mul(cc, cd) - wp.cw_mul(ss, sd)
            sn = wp.cw_mul(ss, cd) + wp.cw_mul(cc, sd)
            kk = fill8(1.5) - 0.5 * (wp.cw_mul(cn, cn) + wp.cw_mul(sn, sn))
            cn = wp.cw_mul(cn, kk)
            sn = wp.cw_mul(sn, kk)
            # rare (a large step): sin and cos for the lanes past the polynomial's range
            if wp.max(wp.abs(delta)) > 0.25:
                for k in range(LANES):
                    if wp.abs(delta[k]) > 0.25:
                        cn[k] = wp.cos(p[k])
                        sn[k] = wp.sin(p[k])
            cq[j] = cn
            sq[j] = sn
            qhi = fill8(limits[3, j] - margin)
            qlo = fill8(limits[2, j] + margin)
            c = c + w_qlim * (hinge8(p - qhi) + hinge8(qlo - p))
            av = wp.abs(v)
            c = c + w_vlim * hinge8(av - fill8(vscale * limits[4, j]))
            over = hinge8(av - fill8(a_stop * t_left))
            c = c + wp.cw_mul(w_stop * over, over)
            c = c + wp.cw_mul(w_effort * a, a)
            if h > 0:
                da = a - ddq_prev[j]
                c = c + wp.cw_mul(w_smooth * da, da)
            ddq_prev[j] = a
        rot = lanes9()
        rot[0] = one
        rot[4] = one
        rot[8] = one
        pos = lanes3()
        for j in range(NUM_JOINTS):
            rot, pos = dh_link8(rot, pos, offsets[j], alphas[j], cq[j], sq[j])
        wg = w_goal
        if h == horizon - 1:
            wg += w[W_GOAL_TERMINAL]
        ex = lanes3()
        for i in range(3):
            r = rot[3 * i] * ee_p[0]
            r = r + rot[3 * i + 1] * ee_p[1]
            r = r + rot[3 * i + 2] * ee_p[2]
            ex[i] = pos[i] + r
        # wp.length's sum of squares, in its order
        dx = ex[0] - fill8(g[0])
        dy = ex[1] - fill8(g[1])
        dz = ex[2] - fill8(g[2])
        sq_len = wp.cw_mul(dx, dx)
        sq_len = sq_len + wp.cw_mul(dy, dy)
        sq_len = sq_len + wp.cw_mul(dz, dz)
        for k in range(LANES):
            total[k] = total[k] + (c[k] + wg * wp.sqrt(sq_len[k]))
    for k in range(LANES):
        cost_out[b, idx[k]] = total[k]
