"""Per-stage breakdown of one controller step (``l2o bench franka --profile``).

The step is run stage by stage exactly as :meth:`MPCController.forward` runs it (same
calls, same buffers), with a timer around each stage: ``episodes`` (restarting rows, reading
the warm start), ``sample`` (the sampler's perturbations), ``candidates`` (samples around
the mean, clipped, plus the extra candidates), ``rollout`` (the model's rollout and costs),
``update`` (the update rule), ``action`` (best candidate and applied action), ``shift``
(the next warm start) and ``write`` (the TensorDict outputs). ``host`` is the whole
``forward`` call's time less the stages' sum: Python and dispatch overhead between them.
Each figure is the median over the timed steps; on a CPU it is process CPU time (what a
stage costs when it is not descheduled: all threads together, so a rollout split over
cores costs as much as a single launch), on CUDA wall time after a synchronisation. The
``*_wall`` figures are wall time on both (on a CPU they show a split rollout's gain, and
include time the process was descheduled).
"""

from __future__ import annotations

import statistics
import time
from collections import defaultdict

import torch

STAGES = ("episodes", "sample", "candidates", "rollout", "update", "action", "shift", "write")


def _clock(device: torch.device):
    """A clock returning (stage time, wall time): (wall, wall) on CUDA after a
    synchronisation, (process CPU time, wall) on a CPU."""
    if device.type == "cuda":

        def now() -> tuple[float, float]:
            torch.cuda.synchronize(device)
            t = time.perf_counter()
            return t, t

        return now
    return lambda: (time.process_time(), time.perf_counter())


def profile_step(controller, td, reps: int, warmup: int) -> dict[str, float]:
    """Median seconds per stage of one step (:data:`STAGES`), plus ``forward`` (the whole
    call), ``host`` (forward less the stages), ``forward_wall`` and ``rollout_wall`` (wall
    time of the call and of its rollout) and ``aten_ops`` (ATen calls per step)."""
    from tensordict import TensorDict

    from l2o.mpc_step import Distribution, best_index, row_index

    k = controller.keys
    device = td.device or torch.device("cpu")
    now = _clock(torch.device(device))
    times: dict[str, list[float]] = defaultdict(list)

    def staged():
        marks = [now()]
        controller.begin_episodes(td)
        dist = Distribution.from_mpc(td.get(k.mpc))
        mean = dist.mean
        c = controller.step_constants(mean.device, mean.dtype)
        marks.append(now())
        eps = controller.perturbations(mean.shape[0], mean.device, mean.dtype)
        marks.append(now())
        work = controller._candidate_buffer
        controls = controller.propose(dist, eps, (c["low"], c["high"]), out=work)
        object.__setattr__(controller, "_candidate_buffer", controls)  # as forward sets it
        marks.append(now())
        costs = controller.evaluate(td.get(k.state), controls, controller.context(td))
        marks.append(now())
        rule = controller.update_rule
        result = rule.update(mean, dist.cov, costs, controls, dist.update_state)
        marks.append(now())
        idx = best_index(costs)
        action = controller.first_action(
            result.mean, result.cov, controls, idx, None, (c["low"], c["high"])
        )
        best_now = controls[row_index(controls), idx]
        marks.append(now())
        nxt = controller.advance(result.mean, result.cov, best_now, result.state, c)
        marks.append(now())
        out = {"mean": nxt.mean, "cov": nxt.cov, "best": nxt.best, "plan": result.mean,
               "costs": costs, "all_nonfinite": result.all_nonfinite}  # fmt: skip
        if nxt.update_state is not None:
            out["update_state"] = nxt.update_state
        td.set(k.mpc, TensorDict(out, batch_size=td.batch_size, device=td.device))
        td.set(k.action, action)
        marks.append(now())
        return marks

    with torch.no_grad():
        for _ in range(warmup):
            controller(td)
            staged()
        for _ in range(reps):
            start = now()
            controller(td)
            end = now()
            times["forward"].append(end[0] - start[0])
            times["forward_wall"].append(end[1] - start[1])
            marks = staged()
            for name, a, b in zip(STAGES, marks, marks[1:]):
                times[name].append(b[0] - a[0])
            times["rollout_wall"].append(marks[4][1] - marks[3][1])
        from torch.profiler import ProfilerActivity, profile

        with profile(activities=[ProfilerActivity.CPU]) as prof:
            controller(td)
    result = {name: statistics.median(v) for name, v in times.items()}
    result["host"] = max(0.0, result["forward"] - sum(result[s] for s in STAGES))
    result["aten_ops"] = sum(e.count for e in prof.key_averages() if e.key.startswith("aten::"))
    return result


def run_profile(args, device, samples, batches, make_controller, log) -> list[dict]:
    """The ``--profile`` table: one row per (B, N), stage times in ms and their shares."""
    head = " ".join(f"{s:>10}" for s in (*STAGES, "host"))
    log(
        f"{'B':>5} {'N':>5} {'step ms':>9} {head} {'non-rollout':>11} {'aten ops':>8} "
        f"{'wall ms':>9} {'rollout wall':>12} {'non-rollout wall':>16}"
    )
    rows = []
    for b in batches:
        for n in samples:
            controller, td = make_controller("franka", n, b, args.horizon, device)
            reps = max(3, args.reps if b * n <= 8192 else args.reps // 4)
            t = profile_step(controller, td, reps, args.warmup)
            row = {"B": b, "N": n, "H": args.horizon, "forward_ms": 1e3 * t["forward"]}
            row.update({f"{s}_ms": 1e3 * t[s] for s in (*STAGES, "host")})
            row["non_rollout_share"] = 1.0 - t["rollout"] / t["forward"]
            row["aten_ops"] = t["aten_ops"]
            row["forward_wall_ms"] = 1e3 * t["forward_wall"]
            row["rollout_wall_ms"] = 1e3 * t["rollout_wall"]
            row["non_rollout_share_wall"] = 1.0 - t["rollout_wall"] / t["forward_wall"]
            rows.append(row)
            cells = " ".join(f"{1e3 * t[s]:>10.3f}" for s in (*STAGES, "host"))
            log(
                f"{b:>5} {n:>5} {row['forward_ms']:>9.3f} {cells} "
                f"{100 * row['non_rollout_share']:>10.1f}% {row['aten_ops']:>8} "
                f"{row['forward_wall_ms']:>9.3f} {row['rollout_wall_ms']:>12.3f} "
                f"{100 * row['non_rollout_share_wall']:>15.1f}%"
            )
    return rows
