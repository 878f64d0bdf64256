"""The controller's rate with the viewer open and without it.

:func:`measure` alternates windows on a started :class:`~l2o.viz.app.Viewer`: "without"
(no page connected, drawing off: the control loop alone, the idle server aside) and "with"
(a headless Chromium showing the page, drawing on), so slow drifts of a shared machine's
load fall on both. Each window reports the control loop's steps per second, the frames
drawn per second and the render thread's CPU share.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from dataclasses import asdict, dataclass

from l2o.viz.browser import OpenPage, SocketPage

#: Page clients by name.
CLIENTS = {"chromium": OpenPage, "socket": SocketPage}

logger = logging.getLogger(__name__)


@dataclass
class Window:
    """One measured window."""

    viewer: bool
    """A page was open and drawing on."""
    seconds: float
    """Wall-clock length of the window, s."""
    loop_hz: float
    """Control loop iterations (one step of every runner) per second."""
    draw_hz: float
    """Frames drawn per second."""
    draw_cpu: float
    """The render thread's CPU seconds per second."""
    load1: float
    """The machine's one-minute load average at the window's end."""
    threads_cpu: dict[str, float]
    """CPU seconds per second of each of this process's threads (by Python thread name;
    viser's server threads and torch's included)."""
    client_cpu: float = 0.0
    """CPU seconds per second of the page client's processes (0 without the page)."""


def thread_cpu() -> dict[str, float]:
    """CPU seconds of each thread of this process so far, by thread name (Linux; empty
    elsewhere)."""
    names = {t.native_id: t.name for t in threading.enumerate()}
    out: dict[str, float] = {}
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return out
    for tid in tids:
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        name = names.get(int(tid), "other")
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick
    return out


def _counters(viewer):
    t, steps = time.perf_counter(), viewer.runners[0].steps_taken
    return t, steps, viewer.frames, viewer.render_cpu, thread_cpu()


def wait_for_page(viewer, timeout: float) -> None:
    """Until a client is connected and frames are being drawn for it."""
    end = time.monotonic() + timeout
    while not viewer.server.get_clients():
        if time.monotonic() > end:
            raise TimeoutError("the page never connected")
        time.sleep(0.2)
    start = viewer.frames
    while viewer.frames < start + 5:
        if time.monotonic() > end:
            raise TimeoutError("no frames drawn for the connected page")
        time.sleep(0.2)


def measure(
    viewer,
    windows: int = 4,
    seconds: float = 15.0,
    settle: float = 3.0,
    timeout: float = 120.0,
    page_nice: int = 0,
    client: str = "chromium",
    page_settle: float | None = None,
) -> list[Window]:
    """Alternate ``windows`` windows of ``seconds`` each, starting without the page.

    Args:
        viewer: a started :class:`~l2o.viz.app.Viewer` (its loop unthrottled for the
            controller's own rate).
        settle: seconds waited after each switch before counting.
        page_settle: seconds waited after the page connected and was drawn before
            counting (default ``settle``): a browser loading the page (its scripts, its
            shaders, compiled in software) takes a core for several seconds, which is
            opening the page, not keeping it open.
        timeout: seconds the page may take to connect.
        page_nice: the client's niceness once the page is drawn, over this process's (a browser's software
            WebGL is a GPU's work elsewhere).
        client: "chromium" (headless Chromium drawing the page) or "socket" (a process
            reading the page's messages without drawing them).
    """
    url = f"http://127.0.0.1:{viewer.port}"
    out = []
    for i in range(windows):
        with_page = i % 2 == 1
        # The page loads at the default priority and is reniced once drawn: at niceness 19
        # on a machine whose cores other jobs keep busy, a browser may not load the page
        # within minutes, and loading is opening the page, not keeping it open.
        page = CLIENTS[client](url) if with_page else None
        try:
            viewer.draw_enabled = with_page
            if page is not None:
                wait_for_page(viewer, timeout)
            time.sleep(settle if page is None or page_settle is None else page_settle)
            if page is not None and page_nice:
                page.renice(min(19, os.nice(0) + page_nice))
                time.sleep(settle)
            b0 = page.cpu_seconds() if page is not None else 0.0
            t0, s0, f0, c0, p0 = _counters(viewer)
            time.sleep(seconds)
            t1, s1, f1, c1, p1 = _counters(viewer)
            b1 = page.cpu_seconds() if page is not None else 0.0
        finally:
            if page is not None:
                page.close()
        dt = t1 - t0
        threads = {k: round((v - p0.get(k, 0.0)) / dt, 4) for k, v in p1.items()}
        load = os.getloadavg()[0]
        w = Window(
            with_page,
            dt,
            (s1 - s0) / dt,
            (f1 - f0) / dt,
            (c1 - c0) / dt,
            load,
            threads,
            round((b1 - b0) / dt, 4),
        )
        logger.info("window %d: %s", i, asdict(w))
        out.append(w)
    viewer.draw_enabled = True
    return out


def summary(windows: list[Window]) -> dict[str, float]:
    """Means over the windows: loop rate without and with the page, their ratio, the draw
    rate, the render thread's and the client's CPU shares with the page."""

    def mean(values):
        values = list(values)
        return sum(values) / len(values) if values else float("nan")

    without = mean(w.loop_hz for w in windows if not w.viewer)
    with_ = mean(w.loop_hz for w in windows if w.viewer)
    return {
        "loop_hz_without": without,
        "loop_hz_with": with_,
        "ratio": with_ / without if without else float("nan"),
        "draw_hz": mean(w.draw_hz for w in windows if w.viewer),
        "draw_cpu": mean(w.draw_cpu for w in windows if w.viewer),
        "client_cpu": mean(w.client_cpu for w in windows if w.viewer),
    }
