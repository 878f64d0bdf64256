"""Render a Franka Reacher rollout (MPPI against the MuJoCo plant) to an animated GIF.

Needs an OpenGL backend for MuJoCo's renderer (``MUJOCO_GL=egl`` worked on the project's
VM). The arm is drawn from its collision capsules (the model ships no meshes), the goal as
a red sphere, the end-effector path as it is travelled.

Usage: ``MUJOCO_GL=egl python tools/render_franka_video.py --samples 64 --out franka.gif``
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from PIL import Image  # noqa: E402

from l2o.api import build_controller  # noqa: E402
from l2o.registry import load  # noqa: E402


def add_sphere(scene, pos, radius, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(
        scene.geoms[scene.ngeom],
        mujoco.mjtGeom.mjGEOM_SPHERE,
        np.array([radius, 0, 0]),
        np.asarray(pos, dtype=np.float64),
        np.eye(3).flatten(),
        np.asarray(rgba, dtype=np.float32),
    )
    scene.ngeom += 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--episode", type=int, default=0, help="test episode index")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--every", type=int, default=5, help="render every this many steps")
    p.add_argument("--out", default="franka_reacher.gif")
    args = p.parse_args(argv)
    task = load("tasks", "franka_reacher")()
    ctrl = build_controller("franka_reacher", num_samples=args.samples)
    env = task.make_env(args.episode + 1, task.seeds.test)
    td = env.reset()
    ctrl.reset(td)
    i = args.episode
    model, data = env.model, env.data[i]
    renderer = mujoco.Renderer(model, 360, 480)
    option = mujoco.MjvOption()
    option.geomgroup[3] = 1  # the collision capsules are the arm's only geometry
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (0.3, 0.0, 0.4)
    camera.distance, camera.azimuth, camera.elevation = 1.8, 135.0, -25.0
    goal = td["goal"][i].numpy()
    frames, path = [], []
    keys = (
        "action",
        "state",
        "goal",
        "goal_quat",
        "ee_pos",
        "step_count",
        "done",
        "terminated",
        "truncated",
    )
    with torch.no_grad():
        for k in range(args.steps):
            td = ctrl(td)
            mpc = td.get("mpc")
            td = env.step(td.select(*keys))["next"]
            td.set("mpc", mpc)
            path.append(td["ee_pos"][i].numpy().copy())
            if k % args.every == 0:
                renderer.update_scene(data, camera, scene_option=option)
                add_sphere(renderer.scene, goal, 0.025, (1, 0, 0, 0.8))
                for point in path[:: max(1, len(path) // 60)]:
                    add_sphere(renderer.scene, point, 0.006, (0.1, 0.4, 1, 1))
                frames.append(Image.fromarray(renderer.render()))
    frames[0].save(args.out, save_all=True, append_images=frames[1:], duration=100, loop=0)
    dist = float(np.linalg.norm(path[-1] - goal))
    print(f"wrote {args.out}: {len(frames)} frames, final distance {dist:.3f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
