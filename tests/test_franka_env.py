"""The MuJoCo plant and the Franka Reacher task."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("mujoco")
pytest.importorskip("warp")
from tensordict import TensorDict  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from l2o.registry import load  # noqa: E402


@pytest.fixture(scope="module")
def task():
    return load("tasks", "franka_reacher")()


def test_env_specs(task):
    env = task.make_env(3, seed=5)
    check_env_specs(env)


def test_episodes_do_not_depend_on_batching(task):
    alone = task.make_env(1, seed=7).reset()
    batch = task.make_env(4, seed=7).reset()
    torch.testing.assert_close(batch["goal"][0], alone["goal"][0])
    assert not torch.allclose(batch["goal"][0], batch["goal"][1])


def test_goal_distribution(task):
    goals = task.goals(task.seeds.validation, 200)
    c = task.config
    assert (goals[:, 2] >= c.min_height).all()
    assert (goals[:, :2].norm(dim=-1) >= c.min_radius).all()
    start, _ = task._fk64(task.start)
    assert ((goals.double() - start).norm(dim=-1) >= c.min_travel).all()
    assert goals.std(0).min() > 0.05  # spread out, not a point


def test_servo_holds_still_and_tracks(task):
    env = task.make_env(2, seed=0)
    td = env.reset()
    start = td["state"][:, :7].clone()
    for _ in range(50):  # zero acceleration: gravity compensation + servo hold the pose
        td = env.step(td.set("action", torch.zeros(2, 7)))["next"]
    assert (td["state"][:, :7] - start).abs().max() < 1e-3
    # constant acceleration on joint 1 for 0.4 s: the plant follows the integrated command
    a = torch.zeros(2, 7)
    a[:, 0] = 2.0
    for _ in range(20):
        td = env.step(td.set("action", a))["next"]
    expected = 0.5 * 2.0 * 0.4**2  # ~ semi-implicit Euler's 0.168 rad
    assert td["state"][:, 0] - start[:, 0] == pytest.approx(torch.full((2,), expected), abs=0.02)
    assert td["state"][:, 14] == pytest.approx(torch.full((2,), 2.0))


def test_reward_is_minus_distance(task):
    env = task.make_env(1, seed=0)
    td = env.reset()
    out = env.step(td.set("action", torch.zeros(1, 7)))["next"]
    dist = (out["ee_pos"] - out["goal"]).norm(dim=-1, keepdim=True)
    torch.testing.assert_close(out["reward"], -dist)


def test_success_and_metrics_from_a_record(task):
    b, t = 2, 3
    goals = task.goals(11, b)
    q_far = task.start.float()
    states = torch.zeros(b, t + 1, 22)
    states[:, :, :7] = q_far
    record = TensorDict({"state": states, "goal": goals[:, None].expand(b, t + 1, 3)}, [b, t + 1])
    episode = TensorDict({"state": states, "action": torch.zeros(b, t, 7), "record": record}, [b])
    assert not task.success(episode).any()
    # an episode that ends with the end effector at the goal succeeds
    from l2o.dynamics.franka import FrankaDynamics

    assert task.metrics(episode)["path_length"].abs().max() < 1e-9
    pose, _ = FrankaDynamics().forward_kinematics(q_far[None])
    record.set("goal", pose[:, None, :3].expand(b, t + 1, 3).clone())
    assert task.success(episode).all()
    # reaching the goal at one step is a success even if the arm moves on afterwards
    states[:, 2:, 0] += 0.5  # rotate the base joint away after step 1
    assert task.success(episode).all()
    assert (task.final_distance(episode) > 0.1).all()


def test_closed_loop_runs(task):
    from l2o.api import build_controller
    from l2o.eval.rollout import run_episodes

    short = load("tasks", "franka_reacher")(task.make_config({"episode_length": 5}))
    ctrl = build_controller({"task": {"name": "franka_reacher"}}, num_samples=8)
    episode, timing = run_episodes(ctrl, short, 2, seed=3)
    assert episode["state"].shape == (2, 6, 22)
    assert torch.isfinite(episode["state"]).all()
    assert short.success(episode).shape == (2,)
