"""The viewer page: a viser server, the scene of one or two runners, GUI controls, and the
render thread that draws the control loop's latest snapshots at most at 30 Hz.

Threads: the :class:`~l2o.viz.runner.ControlLoop` steps the controllers; the render thread
here reads its buffer and draws (never waiting on the loop, which never waits on it), and a
readout thread refreshes the text readouts; both cap their CPU share; viser's own thread
delivers GUI events, which only post requests to the runners.
"""

from __future__ import annotations

import ipaddress
import logging
import threading
import time

from l2o.config import ConfigError
from l2o.viz.gui import add_config_controls, controller_controls
from l2o.viz.runner import ControlLoop, RateMeter, Runner
from l2o.viz.scene import FrankaView, make_view

logger = logging.getLogger(__name__)

#: Drawn frames per second, at most.
RENDER_HZ = 30.0
#: The render thread's CPU at most, as a share of the CPU the control thread is getting:
#: after a frame that took c seconds of its CPU it rests at least c * (1 / share - 1). On a
#: loaded machine every runnable thread gets a slice, so a fixed share of a whole CPU would
#: be a larger share of the controller's slice; relative to it, drawing takes at most this
#: much of the controller's rate. Thread CPU time, not wall-clock: a frame's wall-clock
#: includes waiting for a core, which would throttle drawing for nothing.
RENDER_SHARE = 0.03
#: Seconds between readout refreshes and between success judgements.
READOUT_PERIOD, JUDGE_PERIOD = 0.25, 1.0
#: The readout thread's CPU at most, as a share of the control thread's (a judgement of a
#: long episode is drawn out rather than taking the controller's CPU).
READOUT_SHARE = 0.01
#: The share of a CPU that each drawing thread may take while the control thread uses
#: less than this times ten (paused, or throttled to a slow rate).
MIN_SHARE = 0.01


class ThreadCpu:
    """CPU seconds per second of one thread (by its ``threading.Thread``), over the time
    since the previous reading that is at least ``window`` seconds old; 1.0 (a whole CPU)
    where thread clocks are not available or the thread has not started."""

    def __init__(self, window: float = 1.0):
        self.thread: threading.Thread | None = None
        self.window = window
        self._last: tuple[float, float] | None = None
        self._rate = 1.0
        self._lock = threading.Lock()

    def _clock(self) -> float | None:
        if self.thread is None or self.thread.ident is None or not self.thread.is_alive():
            return None
        try:
            return time.clock_gettime(time.pthread_getcpuclockid(self.thread.ident))
        except (AttributeError, OSError):
            return None

    def rate(self) -> float:
        with self._lock:
            cpu, now = self._clock(), time.perf_counter()
            if cpu is None:
                return 1.0
            if self._last is None:
                self._last = (now, cpu)
            elif now - self._last[0] >= self.window:
                self._rate = (cpu - self._last[1]) / (now - self._last[0])
                self._last = (now, cpu)
            return self._rate


def check_host(host: str) -> str:
    """``host`` if it is a loopback address (the page controls the process: it is never
    served beyond this machine; use an SSH tunnel to view it from elsewhere)."""
    if host == "localhost":
        return host
    try:
        if ipaddress.ip_address(host).is_loopback:
            return host
    except ValueError:
        pass
    raise ConfigError(f"--host: {host!r} is not a loopback address; use 127.0.0.1 or ::1")


def initial_camera(task, copies: int) -> tuple[tuple, tuple]:
    """(position, look-at) of the page's first camera: the copies side by side, close
    enough that the robot and its rollouts fill the view."""
    mid = 0.5 * split_offset(task, copies - 1)[1]
    if hasattr(task, "robot"):
        spread = 1.0 + 0.7 * (copies - 1)
        look = (0.35, mid, 0.35)
        return (look[0] + 1.0 * spread, mid - 0.9 * spread, 0.35 + 0.6 * spread), look
    spread = 1.0 + 0.6 * (copies - 1)
    return (2.5 * spread, mid - 2.0 * spread, 1.2 * spread), (0.0, mid, 0.4)


def split_offset(task, index: int) -> tuple[float, float, float]:
    """Where copy ``index`` of a scene sits: side by side along y."""
    gap = 1.6 if hasattr(task, "robot") else 1.0
    return (0.0, gap * index, 0.0)


class ViewerBase:
    """The server and scene shared by the live and the replay viewers.

    The render thread draws at most at :data:`RENDER_HZ` and takes at most
    :data:`RENDER_SHARE` of the CPU the control thread gets (a slow scene is drawn less
    often, never slower).

    Args:
        runners: one per copy of the scene (two for a split view).
        host, port: where to serve the page (loopback only).
        top_k: rollouts drawn per copy.
    """

    def __init__(
        self, runners: list[Runner], host: str = "127.0.0.1", port: int = 8080, top_k: int = 8
    ):
        import viser

        self.runners = runners
        self.server = viser.ViserServer(host=check_host(host), port=port, verbose=False)
        self.server.gui.configure_theme(control_width="large")
        self.server.scene.set_up_direction("+z")
        # No shadow maps: the default light's three shadow cascades redraw the scene three
        # more times per frame, work a software-rendering browser takes from the machine.
        self.server.scene.configure_default_lights(cast_shadow=False)
        self.server.scene.add_grid("/grid", width=4.0, height=4.0, cell_size=0.1)
        task = runners[0].task
        camera = self.server.initial_camera
        camera.position, camera.look_at = initial_camera(task, len(runners))
        self.views = [
            make_view(self.server, s, chr(ord("a") + i), split_offset(task, i), top_k)
            for i, s in enumerate(runners)
        ]
        self.render_meter = RateMeter()
        #: Frames drawn, and the render thread's CPU seconds, since the start.
        self.frames, self.render_cpu = 0, 0.0
        self.draw_enabled = True
        #: The control thread's CPU rate, which the drawing threads' CPU is capped by
        #: (subclasses set its ``thread``).
        self.control_cpu = ThreadCpu()
        self._stop = threading.Event()
        self._drawn, self._next_judge = 0, 0.0
        self._threads = [
            threading.Thread(
                target=self._paced,
                args=(self._draw_frame, 1.0 / RENDER_HZ, RENDER_SHARE),
                name="l2o-viz-render",
                daemon=True,
            ),
            # Readouts and success judgements (which grow with the episode) in a thread of
            # their own, so a slow judgement delays no frame.
            threading.Thread(
                target=self._paced,
                args=(self._refresh_readout, READOUT_PERIOD, READOUT_SHARE),
                name="l2o-viz-readout",
                daemon=True,
            ),
        ]
        self.readout = self.server.gui.add_markdown("starting")
        self._success = [False] * len(runners)

    @property
    def port(self) -> int:
        return self.server.get_port()

    def latest(self) -> tuple[int, list]:
        """(version, one snapshot per runner) to draw."""
        raise NotImplementedError

    def stats_text(self) -> str:
        return f"render {self.render_meter.rate:.1f} Hz"

    def _paced(self, work, period: float, share: float) -> None:
        """Run ``work()`` every ``period`` s at most, resting after each call of c CPU
        seconds at least c * (1 / s - 1), s = ``share`` times the control thread's CPU
        rate (at least :data:`MIN_SHARE`); returns when stopped. Any exception is logged
        (drawing must never take the page down)."""
        while not self._stop.is_set():
            start, cpu = time.perf_counter(), time.thread_time()
            try:
                work()
            except Exception:
                logger.exception("drawing failed")
            busy, cpu = time.perf_counter() - start, time.thread_time() - cpu
            allowed = max(share * self.control_cpu.rate(), MIN_SHARE)
            self._stop.wait(max(period - busy, cpu * (1.0 / allowed - 1.0)))

    def _draw_frame(self) -> None:
        cpu = time.thread_time()
        version, snaps = self.latest()
        if self.draw_enabled and version != self._drawn and snaps:
            with self.server.atomic():
                for view, snap in zip(self.views, snaps):
                    view.draw(snap)
            self._drawn = version
            self.frames += 1
            self.render_meter.tick()
        self.render_cpu += time.thread_time() - cpu

    def _refresh_readout(self) -> None:
        _, snaps = self.latest()
        now = time.perf_counter()
        if now >= self._next_judge:
            self._next_judge = now + JUDGE_PERIOD
            self._success = [s.success() for s in self.judged_runners()]
        if snaps:
            self.readout.content = self.readout_text(snaps)
            self.on_readout()

    def judged_runners(self) -> list[Runner]:
        return self.runners

    def on_readout(self) -> None:
        """Hook: refresh other GUI elements with the readouts."""

    def readout_text(self, snaps) -> str:
        lines = [f"**rates**: {self.stats_text()}", ""]
        for runner, snap, ok in zip(self.runners, snaps, self._success):
            best = float(snap.costs.min()) if snap.costs is not None else float("nan")
            lines.append(
                f"**{runner.label}** (episode {snap.episode}, step {snap.step}/"
                f"{runner.task.episode_length}): success **{'yes' if ok else 'no'}**, "
                f"best sample cost {best:.4g}, episode cost {snap.episode_cost:.4g}, "
                f"{snap.ms_per_step:.1f} ms/step"
            )
            lines.append("")
        return "\n".join(lines)

    def start(self):
        for thread in self._threads:
            thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(5.0)
        self.server.stop()


class Viewer(ViewerBase):
    """The live viewer: runners stepped by a control loop, with controls on the page.

    Args:
        runners: one per copy of the scene.
        methods: label -> whole config, the choices of each copy's rule dropdown besides
            the installed update rules (e.g. a learned checkpoint's config).
        rate_hz: control loop rate (0: as fast as the controllers go).
        paused: start paused.
        (others as :class:`ViewerBase`)
    """

    def __init__(
        self,
        runners,
        host="127.0.0.1",
        port=8080,
        top_k=8,
        methods=None,
        rate_hz=0.0,
        paused=False,
    ):
        super().__init__(runners, host, port, top_k)
        self.methods = dict(methods or {})
        self._undrawn_hz = 0.0  # the loop's rate last seen with drawing off (0: not yet)
        self.loop = ControlLoop(runners, rate_hz=rate_hz, paused=paused)
        self.control_cpu.thread = self.loop.thread
        self._build_gui()
        view = self.views[0]
        if isinstance(view, FrankaView) and "goal" in runners[0].task.context_keys:
            view.add_goal_control(self._move_goal)

    def _move_goal(self, position) -> None:
        for s in self.runners:
            s.set_goal(position)

    def latest(self):
        return self.loop.buffer.get()

    def stats_text(self) -> str:
        s = self.loop.stats
        ms = ", ".join(f"{m:.1f}" for m in s.ms_per_step)
        if not self.draw_enabled:  # the loop alone: what the rate with drawing compares to
            self._undrawn_hz = s.steps_per_s
        off = f"; with drawing off {self._undrawn_hz:.1f} Hz" if self._undrawn_hz else ""
        return f"control loop {s.steps_per_s:.1f} Hz ({ms} ms/step{off}), " + super().stats_text()

    # -- GUI ---------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        from l2o.registry import available

        gui = self.server.gui
        with gui.add_folder("Run"):
            self.pause_button = gui.add_button("Resume" if self.loop.paused else "Pause")
            self.pause_button.on_click(lambda _: self._toggle_pause())
            gui.add_button("Step").on_click(lambda _: self.loop.single_step())
            self.episode_input = gui.add_number("episode", initial_value=0, min=0, step=1)
            gui.add_button("Reset to episode").on_click(
                lambda _: self.loop.reset(int(self.episode_input.value))
            )
            self.draw_box = gui.add_checkbox("draw", initial_value=True)
            self.draw_box.on_update(lambda e: setattr(self, "draw_enabled", e.target.value))
        self.status = gui.add_markdown("")
        self.rules = sorted(available("updates"))
        self.settings = []
        self._rule_handles: list[list] = []
        self._rule_type: list[type | None] = []
        self._folders = []
        for i, runner in enumerate(self.runners):
            folder = gui.add_folder(f"{chr(ord('A') + i)}: {runner.label}")
            self._folders.append(folder)
            with folder:
                options = [*self.rules, *self.method_options]
                current = runner.config.update.get("name", "mppi")
                start = self.option_of(runner.label) if runner.label in self.methods else current
                dropdown = gui.add_dropdown("update rule", options, initial_value=start)
                dropdown.on_update(lambda e, s=runner: self._choose_rule(s, e.target.value))
                controller_controls(gui, runner.controller.config, self._requester(runner))
                self.settings.append(gui.add_markdown(self.settings_text(runner)))
            self._rule_handles.append([])
            self._rule_type.append(None)
            self._refresh_rule_controls(i)

    def _requester(self, runner: Runner):
        def request(overrides: dict) -> None:
            error = runner.request(overrides)
            self.status.content = f"config error: {error}" if error else ""

        return request

    def option_of(self, method: str) -> str:
        """The dropdown entry of ``method`` (suffixed where a rule has its name: a trained
        ``learned`` is not the untrained rule ``learned``)."""
        return f"{method} (trained)" if method in self.rules else method

    @property
    def method_options(self) -> dict[str, str]:
        """Dropdown entry -> method name, for the methods."""
        return {self.option_of(m): m for m in self.methods}

    def _choose_rule(self, runner: Runner, choice: str) -> None:
        if choice in self.method_options:
            error = runner.request(config=self.methods[self.method_options[choice]])
        else:
            error = runner.request({"update": {"name": choice}})
        self.status.content = f"config error: {error}" if error else ""

    def _refresh_rule_controls(self, i: int) -> None:
        """(Re)build copy ``i``'s update-rule sliders when its rule's type changed."""
        runner = self.runners[i]
        rule = runner.controller.update_rule
        if type(rule) is self._rule_type[i]:
            return
        for handle in self._rule_handles[i]:
            handle.remove()
        config = getattr(rule, "config", None)
        with self._folders[i]:
            self._rule_handles[i] = (
                add_config_controls(self.server.gui, config, "update", self._requester(runner))
                if config is not None and hasattr(config, "__dataclass_fields__")
                else []
            )
        self._rule_type[i] = type(rule)

    @staticmethod
    def settings_text(runner: Runner) -> str:
        d = runner.describe()
        c, u = d["controller"], dict(d["update"])
        ctrl = " ".join(f"{k}={c[k]}" for k in ("num_samples", "horizon", "noise_std"))
        rule = u.pop("name")
        params = " ".join(f"{k}={v}" for k, v in u.items() if isinstance(v, (int, float, str)))
        return f"`{ctrl}` · `{rule} {params}`"

    def on_readout(self) -> None:
        for i, runner in enumerate(self.runners):
            text = self.settings_text(runner)
            if self.settings[i].content != text:
                self.settings[i].content = text
            self._refresh_rule_controls(i)

    def _toggle_pause(self) -> None:
        if self.loop.paused:
            self.loop.resume()
            self.pause_button.label = "Pause"
        else:
            self.loop.pause()
            self.pause_button.label = "Resume"

    def start(self):
        self.loop.start()
        return super().start()

    def stop(self) -> None:
        self.loop.stop()
        super().stop()
