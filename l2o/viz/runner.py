"""The viewer's model side: controllers acting on one plant episode each, stepped by a control
thread that publishes its latest state to a buffer the drawing side reads.

Nothing here imports viser: a :class:`Runner` is a controller, its plant (one environment)
and the config it was built from; a :class:`ControlLoop` steps one or more runners in
lockstep in its own thread at its own rate and publishes a :class:`Snapshot` per runner
into a :class:`LatestBuffer` after every step. Readers never block the loop: the buffer
holds references to tensors the controller has already finished with (each step makes new
ones), so publishing is one assignment under a lock.
"""

from __future__ import annotations

import copy
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDict

from l2o.api import build_controller, experiment_config, make_task, merge
from l2o.config import ConfigError, to_dict

logger = logging.getLogger(__name__)


@dataclass
class Snapshot:
    """What the drawing side needs of one control step of one runner (batch of one).

    Attributes:
        step: control steps taken in this episode.
        episode: index of the episode within its split.
        state: (S,) the plant's state now.
        context: the cost's context now, key -> tensor without the batch dimension.
        plan_state: (S,) the state the plan below was made from (the previous ``state``).
        plan: (H, A) the update's solution (the mean before shifting), or None at step 0.
        samples: (N', H, A) the candidates that step evaluated, or None.
        costs: (N',) their total model costs, or None.
        ms_per_step: the controller's mean wall-clock per step over the last steps, ms.
        episode_cost: summed plant cost (minus reward) so far.
        done: the episode reached its length.
    """

    step: int
    episode: int
    state: torch.Tensor
    context: dict[str, torch.Tensor]
    plan_state: torch.Tensor
    plan: torch.Tensor | None = None
    samples: torch.Tensor | None = None
    costs: torch.Tensor | None = None
    ms_per_step: float = 0.0
    episode_cost: float = 0.0
    done: bool = False


class LatestBuffer:
    """One value, overwritten by a writer and read by any number of readers.

    ``version`` counts writes, so a reader can tell a new value from one it already drew.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._value: Any = None
        self._version = 0

    def put(self, value: Any) -> None:
        with self._lock:
            self._value = value
            self._version += 1

    def get(self) -> tuple[int, Any]:
        """(version, value); version 0 means nothing was written yet."""
        with self._lock:
            return self._version, self._value


class RateMeter:
    """Events per second over a sliding window of the last ``window`` events."""

    def __init__(self, window: int = 60):
        self._times: deque[float] = deque(maxlen=window)

    def tick(self) -> None:
        self._times.append(time.perf_counter())

    @property
    def rate(self) -> float:
        if len(self._times) < 2:
            return 0.0
        span = self._times[-1] - self._times[0]
        return (len(self._times) - 1) / span if span > 0 else 0.0


def method_from_learned(config: dict, learned: str, num_samples: int | None = None) -> dict:
    """The config of the learned rule that a trainer's ``learned.yaml`` names.

    Args:
        config: the base experiment config (dict).
        learned: path of a ``learned.yaml`` (per sample count overrides, ``l2o tune``'s
            format).
        num_samples: the count whose checkpoint to take (default: the config's, else the
            file's largest).
    """
    from l2o.config import load_yaml
    from l2o.eval.evaluate import tuned_overrides

    per_n = load_yaml(learned).get("samples", {})
    if not per_n:
        raise ConfigError(f"--learned: {learned} names no sample counts under 'samples'")
    n = num_samples if num_samples in per_n else max(per_n)
    return merge(merge(config, tuned_overrides(learned, n)), {"controller": {"num_samples": n}})


class Runner:
    """A controller acting on one environment of a task's split.

    Args:
        config: the experiment config (dict, as ``l2o.api.experiment_config`` takes it).
        label: shown on the page ("MPPI", "learned").
        split: "test" or "validation": which frozen seed episodes come from.
        episode: the episode to start with.
        task: an already built task of ``config`` (shared between runners).
    """

    def __init__(
        self,
        config: dict,
        label: str = "",
        split: str = "test",
        episode: int = 0,
        task=None,
    ):
        self.raw = copy.deepcopy(config)
        self.label = label
        self.config = experiment_config(self.raw)
        self.task = task or make_task(self.config)
        self.split = split
        self.seed = getattr(self.task.seeds, split)
        self.controller = self._build(self.config)
        self.goal: torch.Tensor | None = None  # (3,) a goal set by the user, or None
        self._pending: dict | None = None
        self._pending_reset: int | None = None
        self._lock = threading.Lock()
        self._step_ms: deque[float] = deque(maxlen=30)
        #: Controller steps and their summed wall-clock over the runner (for measuring).
        self.steps_taken, self.step_seconds = 0, 0.0
        self.reset(episode)

    def _build(self, config):
        return build_controller(config, task=self.task, record_samples=True)

    # -- requests from other threads (applied by the control thread between steps) --------
    def request(self, overrides: dict | None = None, config: dict | None = None) -> str | None:
        """Rebuild the controller at the next step, from ``config`` (a whole config) or
        with ``overrides`` merged into the current one. Returns the config error as one
        line (the controller is then unchanged), else None."""
        raw = copy.deepcopy(config) if config is not None else merge(self.raw, overrides or {})
        try:
            config = experiment_config(raw)
        except (ConfigError, KeyError, ValueError) as exc:
            return str(exc)
        with self._lock:
            self._pending = {"raw": raw, "config": config}
        return None

    def request_reset(self, episode: int) -> None:
        with self._lock:
            self._pending_reset = int(episode)

    def _apply_pending(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, None
            reset, self._pending_reset = self._pending_reset, None
        if pending is not None:
            try:
                controller = self._build(pending["config"])
            except (ConfigError, KeyError, ValueError, RuntimeError, FileNotFoundError) as exc:
                logger.warning("%s: keeping the controller: %s", self.label, exc)
            else:
                self.raw, self.config, self.controller = (
                    pending["raw"],
                    pending["config"],
                    controller,
                )
                # The distribution's shape may have changed: restart the warm start here.
                self.controller.reset(self.td)
        if reset is not None:
            self.reset(reset)

    # -- episodes ------------------------------------------------------------------------
    def reset(self, episode: int) -> None:
        """Start ``episode`` of the split (a fresh plant, advanced to that episode)."""
        if episode < 0:
            raise ConfigError(f"episode: must be >= 0, got {episode}")
        self.env = self.task.make_env(1, self.seed, "cpu")
        td = self.env.reset()
        for _ in range(episode):  # episode k of a seed is the k-th drawn, batched or not
            td = self.env.reset(TensorDict({"_reset": torch.ones(1, 1, dtype=torch.bool)}, [1]))
        self.episode = episode
        self.td = self.controller.reset(td)
        self.t = 0
        self.episode_cost = 0.0
        self.goal = None
        self.states = [self.td.get(self.task.state_key)[0].clone()]
        self.snapshot = Snapshot(0, episode, self.states[0], self._context(), self.states[0])
        self._step_ms.clear()

    def _context(self) -> dict[str, torch.Tensor]:
        return {k: self.td.get(k)[0] for k in self.task.context_keys if k in self.td.keys()}

    def set_goal(self, position) -> None:
        """Move the goal (tasks with a ``goal`` context) to ``position`` (3,), in the plant's
        base frame; the controller's cost reads it from the next step on."""
        self.goal = torch.as_tensor(position, dtype=torch.float32).reshape(3)

    @property
    def done(self) -> bool:
        return self.t >= self.task.episode_length

    def step(self) -> Snapshot:
        """One control step and plant step; returns (and keeps) the new snapshot."""
        self._apply_pending()
        if self.done:
            return self.snapshot
        td = self.td
        if self.goal is not None and "goal" in td.keys():
            td.set("goal", self.goal[None].to(td.get("goal")))
        plan_state = td.get(self.task.state_key)[0]
        start = time.perf_counter()
        with torch.no_grad():  # a learned rule's network needs no autograd history here
            td = self.controller(td)
        elapsed = time.perf_counter() - start
        self._step_ms.append(1e3 * elapsed)
        self.steps_taken += 1
        self.step_seconds += elapsed
        mpc = td.get("mpc")
        out = self.env.step(td.select("action", *td.keys() - {"next", "mpc"})).get("next")
        out.set("mpc", mpc)
        if self.goal is not None and "goal" in out.keys():
            out.set("goal", self.goal[None].to(out.get("goal")))
        self.td = out
        self.t += 1
        self.episode_cost -= float(out.get("reward")[0, 0])
        self.states.append(out.get(self.task.state_key)[0].clone())
        self.snapshot = Snapshot(
            step=self.t,
            episode=self.episode,
            state=self.states[-1],
            context=self._context(),
            plan_state=plan_state,
            plan=mpc.get("plan")[0],
            samples=mpc.get("samples")[0] if "samples" in mpc.keys() else None,
            costs=mpc.get("costs")[0],
            ms_per_step=sum(self._step_ms) / max(len(self._step_ms), 1),
            episode_cost=self.episode_cost,
            done=self.done,
        )
        return self.snapshot

    def success(self) -> bool:
        """The task's success criterion on the episode so far (judged as if it ended now)."""
        from l2o.tasks.base import episode_record

        states = torch.stack(list(self.states))[None]
        context = {k: v[None] for k, v in self.snapshot.context.items()}
        return bool(self.task.success(episode_record(states, context))[0])

    def describe(self) -> dict[str, Any]:
        """The controller's effective settings: ``controller`` (MPCConfig fields) and
        ``update`` (the rule's name and fields)."""
        update = {"name": self.config.update.get("name")}
        rule_config = getattr(self.controller.update_rule, "config", None)
        if rule_config is not None:
            update.update(to_dict(rule_config))
        return {"controller": to_dict(self.controller.config), "update": update}


@dataclass
class LoopStats:
    """The control loop's measured rates."""

    steps_per_s: float = 0.0
    """Loop iterations (one step of every runner) per second."""
    ms_per_step: list[float] = field(default_factory=list)
    """Per runner, the controller's mean wall-clock per step, ms."""


class ControlLoop:
    """Steps every runner in lockstep in a daemon thread and publishes their snapshots.

    Args:
        runners: stepped in order, once per iteration.
        rate_hz: iterations per second (0: as fast as the controllers go).
        paused: start paused (then :meth:`single_step` or :meth:`resume`).
        loop_episodes: start the same episode again when it ends.
    """

    def __init__(
        self,
        runners: list[Runner],
        rate_hz: float = 0.0,
        paused: bool = False,
        loop_episodes: bool = True,
    ):
        self.runners = runners
        self.rate_hz = rate_hz
        self.loop_episodes = loop_episodes
        self.buffer = LatestBuffer()
        self.meter = RateMeter()
        self._run = threading.Event()
        if not paused:
            self._run.set()
        self._single = threading.Event()
        self._apply_only = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, name="l2o-viz-control", daemon=True)
        self.buffer.put([s.snapshot for s in runners])

    @property
    def thread(self) -> threading.Thread:
        """The thread that steps the runners."""
        return self._thread

    def start(self) -> ControlLoop:
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self._run.set()
        self._thread.join(timeout)

    @property
    def paused(self) -> bool:
        return not self._run.is_set()

    def pause(self) -> None:
        self._run.clear()

    def resume(self) -> None:
        self._run.set()

    def single_step(self) -> None:
        """While paused: take exactly one step."""
        self._single.set()
        self._run.set()

    def reset(self, episode: int) -> None:
        """Every runner starts ``episode`` at its next step."""
        for s in self.runners:
            s.request_reset(episode)
        if self.paused:  # apply it now (without stepping), so the page shows the new episode
            self._apply_only.set()
            self._single.set()
            self._run.set()

    @property
    def stats(self) -> LoopStats:
        return LoopStats(self.meter.rate, [s.snapshot.ms_per_step for s in self.runners])

    def _main(self) -> None:
        period = 1.0 / self.rate_hz if self.rate_hz > 0 else 0.0
        next_time = time.perf_counter()
        while not self._stop.is_set():
            self._run.wait()
            if self._stop.is_set():
                break
            apply_only = self._apply_only.is_set()
            if self._single.is_set():
                self._single.clear()
                self._apply_only.clear()
                self._run.clear()
            try:
                if apply_only:
                    for s in self.runners:
                        s._apply_pending()
                    snaps = [s.snapshot for s in self.runners]
                else:
                    if self.loop_episodes and all(s.done for s in self.runners):
                        for s in self.runners:
                            s.request_reset(s.episode)
                    snaps = [s.step() for s in self.runners]
            except Exception:  # a failing step must not kill the page silently
                logger.exception("control step failed; pausing")
                self._run.clear()
                continue
            self.buffer.put(snaps)
            self.meter.tick()
            if period:
                next_time += period
                delay = next_time - time.perf_counter()
                if delay > 0:
                    self._stop.wait(delay)
                else:
                    next_time = time.perf_counter()
