"""Take a screenshot of an ``l2o viz`` page in headless Chromium, for the docs.

Starts ``l2o viz VIZ_ARGS --headless --port P``, waits ``--wait`` seconds (the controller
runs meanwhile, so a live view shows the episode that far on), takes the screenshot and
writes it as a palette PNG (smaller than 300 KB for the docs' pictures).

Usage::

    python tools/viz_screenshot.py --out docs/img/viz_replay.png --wait 40 -- \\
        --replay results/viz/franka_obstacles_replay/eval.json --episode 1 --step 300
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_served(port: int, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.5)
    raise TimeoutError(f"l2o viz never served port {port}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--wait", type=float, default=30.0, help="seconds served before the shot")
    p.add_argument("--page-seconds", type=float, default=10.0, help="page time before the shot")
    p.add_argument("--size", default="1280x800")
    p.add_argument("--colors", type=int, default=192, help="palette size of the PNG")
    p.add_argument("viz_args", nargs=argparse.REMAINDER, help="after --: l2o viz's arguments")
    args = p.parse_args(argv)
    from PIL import Image

    from l2o.viz.browser import screenshot

    viz_args = [a for a in args.viz_args if a != "--"]
    port = free_port()
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "l2o", "--threads", "1", "viz", *viz_args]
    cmd += ["--headless", "--port", str(port), "--duration", str(args.wait + 600)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_served(port, 300)
        time.sleep(args.wait)
        width, height = (int(v) for v in args.size.split("x"))
        with tempfile.TemporaryDirectory() as tmp:
            raw = Path(tmp) / "shot.png"
            screenshot(f"http://127.0.0.1:{port}", raw, args.page_seconds, (width, height))
            image = Image.open(raw).convert("RGB")
            args.out.parent.mkdir(parents=True, exist_ok=True)
            image.quantize(args.colors, method=Image.Quantize.MEDIANCUT).save(
                args.out, optimize=True
            )
    finally:
        proc.terminate()
        proc.wait(60)
    print(f"wrote {args.out} ({args.out.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
