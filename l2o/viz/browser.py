"""Headless Chromium on the viewer's page: a screenshot, or a page kept open (to measure
the viewer with a real browser drawing it). WebGL runs in software (SwiftShader), so no GPU
or display is needed."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile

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


class OpenPage:
    """A headless Chromium showing ``url`` until :meth:`close` (a context manager).

    Args:
        nice: niceness of the browser's processes (0: as this process).
    """

    def __init__(self, url: str, size=(1280, 800), nice: int = 0):
        self._profile = tempfile.TemporaryDirectory()
        cmd = _command(url, size, f"--user-data-dir={self._profile.name}")
        if nice:
            cmd = ["nice", "-n", str(int(nice)), *cmd]
        # Its own process group: closing ends the browser's helper processes with it.
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
        )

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
