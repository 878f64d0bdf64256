"""``l2o viz``: the served page's scene tree and controls, seen from a websocket client as a
browser sees them, and a headless Chromium screenshot of the page."""

from __future__ import annotations

import asyncio
import os
import socket
import subprocess
import sys
import time

import pytest

from l2o.viz.browser import chromium, screenshot

viser = pytest.importorskip("viser")
msgspec = pytest.importorskip("msgspec")
zstandard = pytest.importorskip("zstandard")
websockets = pytest.importorskip("websockets")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_viz(*args: str, port: int) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "l2o", "viz", *args, "--headless", "--port", str(port)]
    return subprocess.Popen(
        [*cmd, "--duration", "300"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


class PageClient:
    """Reads the server's messages as the page's JavaScript does; sends GUI updates."""

    def __init__(self, port: int):
        self.port = port
        self.names: set[str] = set()
        self.gui: dict[str, dict] = {}  # uuid -> props (updated by GuiUpdateMessage)

    async def _connect(self, timeout: float):
        end = time.monotonic() + timeout
        while True:
            try:
                return await websockets.connect(
                    f"ws://127.0.0.1:{self.port}",
                    subprotocols=[f"viser-v{viser.__version__}"],
                    max_size=None,
                )
            except OSError:
                if time.monotonic() > end:
                    raise
                await asyncio.sleep(0.5)

    def _read(self, raw: bytes) -> None:
        size, compressed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
        body = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + compressed], size)
        for m in msgspec.msgpack.decode(body)["messages"]:
            if "name" in m and m["type"] != "RemoveSceneNodeMessage":
                self.names.add(m["name"])
            if m["type"] == "GuiUpdateMessage":
                self.gui.setdefault(m["uuid"], {}).update(m["updates"])
            elif m["type"].startswith("Gui") and "props" in m:
                self.gui[m["uuid"]] = dict(m["props"])

    #: A browser's first message: its camera (the server counts a client as connected,
    #: and delivers its GUI events, from then on).
    CAMERA = {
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

    async def talk(self, until, send=None, timeout: float = 120.0):
        """Read messages until ``until(self)`` holds; ``send(self)`` may return messages
        (dicts) to send (once) when it has what it needs."""
        ws = await self._connect(timeout)
        await ws.send(msgspec.msgpack.encode(self.CAMERA))
        end = time.monotonic() + timeout
        sent = False
        try:
            while not until(self):
                if time.monotonic() > end:
                    raise TimeoutError(
                        f"page never satisfied the check; names {sorted(self.names)}"
                    )
                try:
                    self._read(await asyncio.wait_for(ws.recv(), 1.0))
                except asyncio.TimeoutError:
                    pass
                if send is not None and not sent:
                    messages = send(self)
                    if messages:
                        for m in messages:
                            await ws.send(msgspec.msgpack.encode(m))
                        sent = True
        finally:
            await ws.close()

    def uuid_of(self, label: str) -> str | None:
        return next((u for u, p in self.gui.items() if p.get("label") == label), None)

    def markdown(self) -> list[str]:
        return [str(p.get("_markdown", p.get("markdown", ""))) for p in self.gui.values()]


@pytest.fixture
def cartpole_page():
    port = free_port()
    proc = start_viz("cartpole", "controller.num_samples=16", port=port)
    yield port
    proc.terminate()
    proc.wait(30)


def test_cartpole_scene_and_slider(cartpole_page):
    client = PageClient(cartpole_page)

    def scene_complete(c):
        return {"/a/robot/cart", "/a/robot/pole", "/a/rollouts/samples", "/a/rollouts/plan"} <= (
            c.names
        ) and c.uuid_of("temperature") is not None

    asyncio.run(client.talk(scene_complete))
    # The readout states the controller's settings as built (MPCConfig and the rule's Config).
    assert any("num_samples=16" in text for text in client.markdown()), client.markdown()

    def set_temperature(c):
        if c.uuid_of("temperature") is None:  # not received yet on this connection
            return None
        return [
            {
                "type": "GuiUpdateMessage",
                "uuid": c.uuid_of("temperature"),
                "updates": {"value": 0.35},
            }
        ]

    asyncio.run(
        client.talk(
            lambda c: any("temperature=0.35" in t for t in c.markdown()), send=set_temperature
        )
    )


@pytest.mark.slow
def test_franka_obstacles_scene():
    port = free_port()
    proc = start_viz("franka_obstacles", "controller.num_samples=16", port=port)
    try:
        client = PageClient(port)
        wanted = {
            "/a/robot/links",
            "/a/robot/joints",
            "/a/goal",
            "/a/goal_control",
            "/a/obstacles/0",
            "/a/obstacles/1",
            "/a/rollouts/samples",
            "/a/rollouts/plan",
        }
        asyncio.run(client.talk(lambda c: wanted <= c.names, timeout=240))
    finally:
        proc.terminate()
        proc.wait(30)


@pytest.mark.skipif(chromium() is None, reason="chromium not installed")
def test_page_screenshot_not_blank(cartpole_page, tmp_path):
    import numpy as np
    from matplotlib.image import imread

    asyncio.run(PageClient(cartpole_page).talk(lambda c: "/a/rollouts/samples" in c.names))
    path = tmp_path / "page.png"
    screenshot(f"http://127.0.0.1:{cartpole_page}", path)
    image = imread(path)[..., :3]
    # A blank page is one colour; the scene (grid, cart, coloured rollouts) and the panel
    # give many, and the 3D view's left half holds more than the background.
    colours = np.unique((image * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 50
    left = image[:, : image.shape[1] // 2]
    assert left.std() > 0.02
