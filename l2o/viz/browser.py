"""Clients of the viewer's page: headless Chromium (a screenshot, or a page kept open, to
measure the viewer with a real browser drawing it; WebGL runs in software, SwiftShader, so
no GPU or display is needed), and a process that reads the page's messages as a browser
does without drawing them (what the server side costs, apart from any browser)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time

#: Flags that make headless Chromium draw WebGL in software.
FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
    "--no-first-run",
    "--disable-gpu-sandbox",
)


def chromium() -> str | None:
    """The Chromium executable on the PATH, or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


def _command(url: str, size: tuple[int, int], *extra: str) -> list[str]:
    exe = chromium()
    if exe is None:
        raise FileNotFoundError("chromium is not installed (apt-get install chromium)")
    return [exe, *FLAGS, f"--window-size={size[0]},{size[1]}", *extra, url]


def screenshot(url: str, path, seconds: float = 10.0, size=(1280, 800), timeout=180) -> None:
    """Write a PNG of ``url`` after ``seconds`` of (virtual) page time."""
    with tempfile.TemporaryDirectory() as profile:
        cmd = _command(
            url,
            size,
            f"--user-data-dir={profile}",
            f"--virtual-time-budget={int(seconds * 1000)}",
            f"--screenshot={os.fspath(path)}",
        )
        subprocess.run(
            cmd, check=True, timeout=timeout, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )


def group_cpu(pgid: int) -> float:
    """CPU seconds (user + system) of the live processes of process group ``pgid`` (Linux:
    read from /proc; 0.0 elsewhere)."""
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    total = 0
    try:
        pids = [p for p in os.listdir("/proc") if p.isdigit()]
    except OSError:
        return 0.0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        # fields[0] is the state (field 3 of stat): the group is field 5, times 14-15.
        if int(fields[2]) == pgid:
            total += int(fields[11]) + int(fields[12])
    return total / tick


def unprivileged() -> list[str]:
    """A command prefix that drops the right to raise priorities where this process runs
    as root: Chromium raises its GPU and browser processes to niceness -8 where it may,
    which a browser of an ordinary user cannot (and its software WebGL then outranks the
    control loop)."""
    if hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("setpriv"):
        return ["setpriv", "--bounding-set=-sys_nice", "--inh-caps=-sys_nice", "--"]
    return []


class OpenPage:
    """A headless Chromium showing ``url`` until :meth:`close` (a context manager).

    Args:
        nice: niceness of the browser's processes (0: as this process).
    """

    def __init__(self, url: str, size=(1280, 800), nice: int = 0):
        self._profile = tempfile.TemporaryDirectory()
        cmd = _command(url, size, f"--user-data-dir={self._profile.name}")
        cmd = [*unprivileged(), *cmd]
        # Started by setsid, as a browser started from a desktop is:
        # closing ends its helper processes with it, and its CPU is counted by process
        # group. A setsid group is its own scheduler autogroup (where the kernel groups
        # them), which shares the CPU with the others as a whole, so the niceness is the
        # autogroup's too.
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
        )
        if nice:
            self.renice(nice)

    def renice(self, nice: int) -> None:
        """Set the niceness of the browser's processes and of its autogroup (raising it
        only, as any user may)."""
        try:
            with open(f"/proc/{self.proc.pid}/autogroup", "w") as f:
                f.write(str(int(nice)))
        except OSError:
            pass
        try:
            os.setpriority(os.PRIO_PGRP, self.proc.pid, int(nice))
        except (OSError, AttributeError):
            pass

    def cpu_seconds(self) -> float:
        """CPU seconds the browser's processes (its process group) have used so far (Linux; 0.0
        elsewhere)."""
        return group_cpu(self.proc.pid)

    def close(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(20)
        self._profile.cleanup()

    def __enter__(self) -> OpenPage:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: A browser's first message (its camera): the server counts a client from then on.
CAMERA_MESSAGE = {
    "type": "ViewerCameraMessage",
    "wxyz": (1.0, 0.0, 0.0, 0.0),
    "position": (2.0, 2.0, 2.0),
    "fov": 1.0,
    "near": 0.01,
    "far": 100.0,
    "image_height": 800,
    "image_width": 1280,
    "look_at": (0.0, 0.0, 0.0),
    "up_direction": (0.0, 0.0, 1.0),
}


def read_messages(port: int, seconds: float) -> int:
    """Connect to the page's websocket as a browser does and read (not draw) every message
    for ``seconds``; returns the messages read."""
    import asyncio

    import msgspec
    import viser
    import websockets

    async def talk() -> int:
        url = f"ws://127.0.0.1:{port}"
        protocol = [f"viser-v{viser.__version__}"]
        async with websockets.connect(url, subprotocols=protocol, max_size=None) as ws:
            await ws.send(msgspec.msgpack.encode(CAMERA_MESSAGE))
            count, end = 0, time.monotonic() + seconds
            while time.monotonic() < end:
                try:
                    await asyncio.wait_for(ws.recv(), 1.0)
                    count += 1
                except asyncio.TimeoutError:
                    pass
            return count

    return asyncio.run(talk())


class SocketPage:
    """A process reading the page's messages (as :func:`read_messages`) until closed: a
    client that costs the server what a browser does, without drawing anything."""

    def __init__(self, url: str, nice: int = 0):
        import sys

        port = int(url.rsplit(":", 1)[1])
        cmd = [sys.executable, "-m", "l2o.viz.browser", str(port)]
        if nice:
            cmd = ["nice", "-n", str(int(nice)), *cmd]
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=os.setpgrp
        )

    def renice(self, nice: int) -> None:
        """Set the reader's niceness (raising it only, as any user may)."""
        try:
            os.setpriority(os.PRIO_PGRP, self.proc.pid, int(nice))
        except (OSError, AttributeError):
            pass

    def cpu_seconds(self) -> float:
        """CPU seconds the reader has used so far (Linux; 0.0 elsewhere)."""
        return group_cpu(self.proc.pid)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(20)

    def __enter__(self) -> SocketPage:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


if __name__ == "__main__":
    import sys

    read_messages(int(sys.argv[1]), float(sys.argv[2]) if len(sys.argv) > 2 else 3600.0)
