"""Replay of an evaluated episode with a time slider, one or two methods side by side.

``l2o eval --record`` writes every episode's plant states (:mod:`l2o.viz.recorded`); the
replay shows those. The rollouts are not recorded (a step's candidates are N x H
actions), so the replay also re-runs the episode: the method's config at its sample count
is rebuilt exactly as the evaluation built it (the eval's config, its ``key=value``
overrides, the method's tuned file), and episode K of the recorded split's seed is run
alone. Episodes do not depend on batching (the plant draws episode K from its own
generator, and the default samplers are fixed sets), so this recomputes the recorded
episode; the page shows the recorded success flag beside the recomputed one, and the
largest difference between recorded and recomputed states, so any difference is visible.
Without a recording the recomputed states are shown.
"""

from __future__ import annotations

import json
import logging
import shlex
import threading
from dataclasses import replace
from pathlib import Path

import torch

from l2o.config import ConfigError
from l2o.viz.app import ViewerBase
from l2o.viz.recorded import read_states, row_key
from l2o.viz.runner import Runner, Snapshot

logger = logging.getLogger(__name__)


def eval_method_config(results: dict, method: str, num_samples: int) -> dict:
    """The config dict one row of an ``eval.json`` ran with.

    Args:
        results: the parsed ``eval.json`` (its ``config`` and ``command`` keys).
        method: the row's method.
        num_samples: the row's sample count.
    """
    from l2o.api import config_dir, experiment_config
    from l2o.eval.evaluate import method_config

    source = results.get("config")
    if not source:
        raise ConfigError("--replay: the eval file names no 'config'")
    words = shlex.split(results.get("command", ""))
    overrides = [w for w in words if "=" in w and not w.startswith("-")]
    config = experiment_config(source, overrides)
    methods = config.eval.get("methods", {"mppi": {}})
    if method not in methods:
        raise ConfigError(f"--method: {method!r} not in the eval's methods ({', '.join(methods)})")
    return method_config(config, methods[method] or {}, num_samples, config_dir(source))


def pick_rows(results: dict, methods: list[str] | None, num_samples: int | None) -> list[dict]:
    """The rows to show: ``methods`` (default: the first two at that count) at
    ``num_samples`` (default: the first row's count)."""
    rows = results.get("rows", [])
    have = ", ".join(f"{r['method']} N={r['num_samples']}" for r in rows)
    if num_samples is None:
        fitting = [r for r in rows if methods is None or r["method"] in methods]
        if not fitting:
            raise ConfigError(f"--method: no row for {methods}; the eval has {have}")
        num_samples = fitting[0]["num_samples"]
    at_n = [r for r in rows if r["num_samples"] == num_samples]
    if methods is None:
        picked = at_n[:2]
    else:
        picked = [r for m in methods for r in at_n if r["method"] == m]
    if not picked or (methods is not None and len(picked) < len(methods)):
        raise ConfigError(f"--replay: no row for method={methods} N={num_samples}; has {have}")
    return picked


class ReplayViewer(ViewerBase):
    """Shows one evaluated episode of one or two rows (side by side) with a time slider
    (and a play checkbox stepping it at ``play_hz``).

    The plant's states are the recorded ones where the eval was run with ``--record``;
    the rollouts (and, without a recording, the states too) come from re-running the
    episode in a background thread, and the readout states how far the re-run's states
    are from the recorded ones.

    Args:
        path: the ``eval.json``.
        episode: K, the episode's index in the eval's split.
        methods: the rows' methods (default: the first two at the sample count).
        num_samples: the rows' sample count (default: the first row's).
        start_step: the time step shown first (shown once recorded or recomputed).
        (others as :class:`~l2o.viz.app.ViewerBase`)
    """

    def __init__(
        self,
        path,
        episode: int,
        methods=None,
        num_samples=None,
        host="127.0.0.1",
        port=8080,
        top_k=8,
        play_hz: float = 20.0,
        start_step: int = 0,
    ):
        results = json.loads(Path(path).read_text())
        rows = pick_rows(results, methods, num_samples)
        recorded = read_states(path, results)
        split = results.get("split", "test")
        runners, self.recorded_success, self.recorded = [], [], []
        for row in rows:
            flags = row.get("success_per_episode", [])
            if not 0 <= episode < len(flags):
                raise ConfigError(f"--episode: {episode} not in [0, {len(flags)})")
            config = eval_method_config(results, row["method"], row["num_samples"])
            label = f"{row['method']} N={row['num_samples']}"
            task = runners[0].task if runners else None
            runners.append(Runner(config, label=label, split=split, episode=episode, task=task))
            self.recorded_success.append(bool(flags[episode]))
            states = recorded.get(row_key(row["method"], row["num_samples"]))
            self.recorded.append(None if states is None else states[episode])
        if runners[0].seed != results.get("seed", runners[0].seed):
            raise ConfigError(f"--replay: the eval's seed {results['seed']} is not the split's")
        super().__init__(runners, host, port, top_k)
        self.snapshots: list[list[Snapshot]] = [[r.snapshot] for r in runners]
        self._lock = threading.Lock()
        gui = self.server.gui
        length = runners[0].task.episode_length
        if not 0 <= start_step <= length:
            raise ConfigError(f"--step: {start_step} not in [0, {length}]")
        self.slider = gui.add_slider(
            "time step", min=0, max=length, step=1, initial_value=start_step
        )
        self.play = gui.add_checkbox("play", initial_value=False)
        self.play_hz = play_hz
        self._version = 0
        self.slider.on_update(lambda _: self._bump())
        self._worker = threading.Thread(target=self._compute, daemon=True, name="l2o-replay")
        self.control_cpu.thread = self._worker
        self._player = threading.Thread(target=self._play, daemon=True, name="l2o-play")

    def _bump(self) -> None:
        self._version += 1

    def _compute(self) -> None:
        while not self._stop.is_set() and not all(r.done for r in self.runners):
            for runner, snaps in zip(self.runners, self.snapshots):
                if not runner.done:
                    snap = runner.step()
                    with self._lock:
                        snaps.append(snap)
        logger.info("replay: episode recomputed (%d steps)", self.runners[0].t)

    def _play(self) -> None:
        while not self._stop.wait(1.0 / self.play_hz):
            if self.play.value and self.slider.value < self.available() - 1:
                self.slider.value = self.slider.value + 1
                self._bump()

    def available(self) -> int:
        """Time steps that can be shown (recorded, or recomputed so far)."""
        with self._lock:
            counts = [
                len(rec) if rec is not None else len(snaps)
                for rec, snaps in zip(self.recorded, self.snapshots)
            ]
        return min(counts)

    def snapshot_at(self, i: int, t: int) -> Snapshot:
        """Copy ``i``'s snapshot at time step ``t``: the recorded state (where recorded)
        with the recomputed step's rollouts (once recomputed)."""
        with self._lock:
            snaps = self.snapshots[i]
            recomputed = snaps[t] if t < len(snaps) else None
        rec = self.recorded[i]
        if rec is None:
            return recomputed if recomputed is not None else snaps[-1]
        t = min(t, len(rec) - 1)
        if recomputed is None:
            first = snaps[0]
            return Snapshot(t, first.episode, rec[t], first.context, rec[max(t - 1, 0)])
        return replace(recomputed, state=rec[t], plan_state=rec[max(t - 1, 0)])

    def latest(self):
        t = min(int(self.slider.value), self.available() - 1)
        return self._version * 100000 + t, [
            self.snapshot_at(i, t) for i in range(len(self.runners))
        ]

    def judged_runners(self):
        return []  # judged once the episode is complete (readout_text)

    def deviation(self, i: int) -> float | None:
        """Largest |recomputed - recorded| state entry so far (None without a recording)."""
        rec = self.recorded[i]
        if rec is None:
            return None
        with self._lock:
            states = [s.state for s in self.snapshots[i]]
        n = min(len(states), len(rec))
        return float((torch.stack(states[:n]) - rec[:n]).abs().max())

    def readout_text(self, snaps) -> str:
        lines = []
        for i, (runner, snap) in enumerate(zip(self.runners, snaps)):
            source = "recorded states" if self.recorded[i] is not None else "recomputed states"
            status = f"recomputed {runner.t}/{runner.task.episode_length} steps"
            if runner.done:
                status += f", recomputed success **{'yes' if runner.success() else 'no'}**"
            dev = self.deviation(i)
            if dev is not None:
                status += f", largest state difference to the recording {dev:.2g}"
            lines += [
                f"**{runner.label}**, episode {runner.episode} ({source}): recorded success "
                f"**{'yes' if self.recorded_success[i] else 'no'}**; {status}; step "
                f"{snap.step}, episode cost so far {snap.episode_cost:.4g}",
                "",
            ]
        return "\n".join(lines)

    def start(self):
        self._worker.start()
        self._player.start()
        return super().start()
