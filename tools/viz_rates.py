"""Measure the controller's rate with the viewer open (headless Chromium) and without it.

For each scene, a viewer runs its control loop unthrottled (``--rate 0``) and
:func:`l2o.viz.measure.measure` alternates windows without the page and with it; the
figures go to ``results/viz/rates.json`` with the command, date and machine load, and
``--table`` prints the Markdown table of ``docs/viewer.md`` from that file.

The browser runs at each niceness of ``--browser-nice`` (default 0 and 19): at 19 it
gets only the CPU the control loop leaves, as a browser on another machine or one drawing
on a GPU would; at 0 it competes with the loop for the cores.

Usage: ``python tools/viz_rates.py [--seconds 15] [--windows 4] [--browser-nice 0,19]``;
``python tools/viz_rates.py --table``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import shlex
import sys
from dataclasses import asdict
from datetime import datetime, timezone
from pathlib import Path

#: (name, config, overrides) of each measured scene.
SCENES = (
    ("Cartpole, MPPI N = 32", "cartpole", ["controller.num_samples=32"]),
    ("Franka Obstacles, MPPI N = 64", "franka_obstacles", ["controller.num_samples=64"]),
)
OUT = Path("results/viz/rates.json")
#: The browser's window, px (OpenPage's default).
OPEN_PAGE_SIZE = (1280, 800)
CLIENT_NAMES = {"chromium": "headless Chromium", "socket": "message reader"}
#: The viewer's own threads (drawing, readouts, viser's server loop) besides the control
#: loop's; their CPU share is what drawing can take from the controller.
VIEWER_THREADS = ("l2o-viz-render", "l2o-viz-readout", "Thread-")


def measure_scene(name, config, overrides, client, nice, args) -> dict:
    import torch

    from l2o.api import experiment_config
    from l2o.config import to_dict
    from l2o.viz.app import Viewer
    from l2o.viz.measure import measure, summary
    from l2o.viz.runner import Runner

    torch.set_num_threads(1)
    base = to_dict(experiment_config(config, overrides))
    runner = Runner(base, label=base["update"]["name"])
    viewer = Viewer([runner], port=args.port, rate_hz=0.0).start()
    try:
        windows = measure(
            viewer,
            args.windows,
            args.seconds,
            args.settle,
            page_nice=nice,
            client=client,
            page_settle=args.page_settle,
        )
    finally:
        viewer.stop()
    with_page = [w for w in windows if w.viewer]
    viewer_cpu = sum(
        sum(v for k, v in w.threads_cpu.items() if k.startswith(VIEWER_THREADS)) for w in with_page
    ) / max(len(with_page), 1)
    return {
        "viewer_cpu": viewer_cpu,
        "scene": name,
        "client": client,
        # The client's niceness: this process's plus the increment ``nice`` (at most 19).
        "client_nice": min(19, os.nice(0) + nice),
        "config": config,
        "overrides": overrides,
        "windows": [asdict(w) for w in windows],
        **summary(windows),
    }


def step_cpu_ms(windows: list[dict], with_page: bool) -> float:
    """The control thread's mean CPU milliseconds per loop iteration over the windows."""
    values = [
        1e3 * w["threads_cpu"].get("l2o-viz-control", 0.0) / w["loop_hz"]
        for w in windows
        if w["viewer"] == with_page and w["loop_hz"] > 0
    ]
    return sum(values) / len(values)


def table(data: dict) -> str:
    """The docs' Markdown table of a rates file."""
    lines = [
        "| scene | page client | loop without the page | loop with the page | with / without "
        "| draw rate | viewer threads' CPU | client's CPU | control CPU per step without / with |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in data["scenes"]:
        cpu = [step_cpu_ms(s["windows"], w) for w in (False, True)]
        client = f"{CLIENT_NAMES[s['client']]}, nice {s.get('client_nice', 0)}"
        lines.append(
            f"| {s['scene']} | {client} | {s['loop_hz_without']:.1f} Hz | "
            f"{s['loop_hz_with']:.1f} Hz | {100 * s['ratio']:.1f} % | {s['draw_hz']:.1f} Hz | "
            f"{100 * s['viewer_cpu']:.1f} % | {100 * s.get('client_cpu', 0.0):.0f} % | "
            f"{cpu[0]:.2f} / {cpu[1]:.2f} ms |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=15.0, help="length of a window, s")
    p.add_argument("--windows", type=int, default=4, help="windows per scene (alternating)")
    p.add_argument("--settle", type=float, default=3.0, help="seconds after each switch")
    p.add_argument("--port", type=int, default=8093)
    p.add_argument(
        "--page-settle",
        type=float,
        default=10.0,
        help="seconds after the page connected before counting (its loading excluded)",
    )
    p.add_argument(
        "--browser-nice",
        default="0,19",
        help="increments of the browser's niceness over this process's, comma-separated: one "
        "run each (the message reader's is 0)",
    )
    p.add_argument(
        "--clients",
        default="chromium,socket",
        help="page clients, comma-separated: chromium (headless, drawing the page), socket "
        "(reading its messages without drawing)",
    )
    p.add_argument("--out", type=Path, default=OUT)
    p.add_argument("--table", action="store_true", help="print the docs table of --out")
    args = p.parse_args(argv)
    if args.table:
        print(table(json.loads(args.out.read_text())))
        return 0
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    started = datetime.now(timezone.utc)
    load_before = os.getloadavg()
    clients = [c.strip() for c in args.clients.split(",") if c.strip()]
    nices = [int(v) for v in args.browser_nice.split(",") if v.strip()]
    runs = [(k, v) for k in clients for v in (nices if k == "chromium" else [0])]
    scenes = [measure_scene(n, c, o, k, v, args) for n, c, o in SCENES for k, v in runs]
    data = {
        "command": shlex.join(["python", "tools/viz_rates.py", *(argv or sys.argv[1:])]),
        "date": started.isoformat(timespec="seconds"),
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "load_before": list(load_before),
            "load_after": list(os.getloadavg()),
            "torch_threads": 1,
            "nice": os.nice(0),
        },
        "loop": "unthrottled (--rate 0)",
        "clients": {
            "chromium": "headless Chromium, WebGL in software (SwiftShader), "
            f"{OPEN_PAGE_SIZE[0]}x{OPEN_PAGE_SIZE[1]}",
            "socket": "a process reading every websocket message, drawing nothing",
        },
        "scenes": scenes,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=2) + "\n")
    print(table(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
