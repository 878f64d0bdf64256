"""The Panda model: the MJCF, its parser and the Warp FK against independent references
(the manufacturer's DH table typed here, MuJoCo's own kinematics, pytorch-kinematics)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("warp")

from l2o.robots.panda import load_panda, make_fk, rot_to_quat_torch  # noqa: E402

# REFERENCE.md section 5 (Franka's published modified-DH table), typed independently of
# tools/gen_panda_mjcf.py: (a, d, alpha) for joints 1-7, then the flange.
DH = [
    (0, 0.333, 0),
    (0, 0, -math.pi / 2),
    (0, 0.316, math.pi / 2),
    (0.0825, 0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0, 0, math.pi / 2),
    (0.088, 0, math.pi / 2),
]
FLANGE_D, TCP = 0.107, 0.1034


def dh_fk(q: np.ndarray) -> np.ndarray:
    """Fingertip position from the DH table with 4x4 matrices, q (7,) -> (3,)."""

    def rx(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def rz(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def tr(x, y, z):
        m = np.eye(4)
        m[:3, 3] = (x, y, z)
        return m

    t = np.eye(4)
    for (a, d, alpha), qi in zip(DH, q):
        t = t @ rx(alpha) @ tr(a, 0, 0) @ rz(qi) @ tr(0, 0, d)
    t = t @ tr(0, 0, FLANGE_D + TCP)  # the hand's yaw does not move the fingertip centre
    return t[:3, 3]


@pytest.fixture(scope="module")
def robot():
    return load_panda()


@pytest.fixture(scope="module")
def mj(robot):
    model = mujoco.MjModel.from_xml_path(str(robot.path))
    return model, mujoco.MjData(model)


@pytest.fixture(scope="module")
def configs(robot):
    rng = np.random.default_rng(1234)
    return rng.uniform(robot.q_min, robot.q_max, size=(1000, 7))


@pytest.fixture(scope="module")
def mujoco_fk(robot, mj, configs):
    """MuJoCo's own kinematics: ee position (M, 3), rotation (M, 3, 3), spheres (M, K, 3)."""
    model, data = mj
    site_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in robot.sphere_names]
    ee_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    ee, rot, spheres = [], [], []
    for q in configs:
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        ee.append(data.site_xpos[ee_id].copy())
        rot.append(data.site_xmat[ee_id].reshape(3, 3).copy())
        spheres.append(data.site_xpos[site_ids].copy())
    return np.stack(ee), np.stack(rot), np.stack(spheres)


@pytest.fixture(scope="module")
def warp_fk(configs):
    from l2o.dynamics.franka import FrankaDynamics

    pose, spheres = FrankaDynamics().forward_kinematics(torch.tensor(configs, dtype=torch.float32))
    return pose.double().numpy(), spheres.double().numpy()


def test_parser_matches_mujoco_compiled_model(robot, mj):
    model, _ = mj
    assert model.nq == 7 and model.nu == 7
    for j in range(7):
        body = model.body(f"link{j + 1}")
        np.testing.assert_allclose(body.pos, robot.joint_pos[j], atol=1e-12)
        np.testing.assert_allclose(body.quat, robot.joint_quat[j], atol=1e-12)
        np.testing.assert_allclose(model.jnt_range[j], [robot.q_min[j], robot.q_max[j]])
        np.testing.assert_allclose(model.jnt_axis[j], robot.joint_axis[j])
    np.testing.assert_allclose(model.numeric("velocity_limit").data, robot.v_max)
    np.testing.assert_allclose(model.jnt_actfrcrange[:, 1], robot.tau_max)
    assert robot.num_spheres == sum(n.startswith("sphere_") for n in
                                    [model.site(i).name for i in range(model.nsite)])  # fmt: skip


def test_limits_are_the_datasheet_values(robot):
    np.testing.assert_allclose(
        robot.q_min, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
    )
    np.testing.assert_allclose(
        robot.q_max, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
    )
    np.testing.assert_allclose(robot.v_max, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(robot.tau_max, [87] * 4 + [12] * 3)


def test_model_fk_matches_dh_table(robot, configs):
    fk = robot.fk(configs[:100])
    expected = np.stack([dh_fk(q) for q in configs[:100]])
    np.testing.assert_allclose(fk["ee_pos"], expected, atol=1e-12)


def test_warp_fk_matches_mujoco(warp_fk, mujoco_fk):
    pose, spheres = warp_fk
    ee, rot, mj_spheres = mujoco_fk
    assert np.abs(pose[:, :3] - ee).max() < 1e-5
    assert np.abs(spheres - mj_spheres).max() < 1e-5
    # orientation: quaternion (w, x, y, z) from MuJoCo's matrix, sign-invariant
    mj_quat = rot_to_quat_torch(torch.tensor(rot)).numpy()
    dots = np.abs((pose[:, 3:] * mj_quat).sum(-1))
    assert np.abs(1 - dots).max() < 1e-5


def test_warp_fk_matches_pytorch_kinematics(robot, configs, warp_fk):
    pytest.importorskip("pytorch_kinematics")
    pos, rot = make_fk(robot, "pk", dtype=torch.float64)(torch.tensor(configs))
    pose, _ = warp_fk
    assert np.abs(pose[:, :3] - pos.numpy()).max() < 1e-5
    dots = np.abs((pose[:, 3:] * rot_to_quat_torch(rot).numpy()).sum(-1))
    assert np.abs(1 - dots).max() < 1e-5


def test_torch_fk_matches_mujoco(robot, configs, mujoco_fk):
    pos, rot = make_fk(robot, "torch", dtype=torch.float64)(torch.tensor(configs))
    np.testing.assert_allclose(pos.numpy(), mujoco_fk[0], atol=1e-10)
    np.testing.assert_allclose(rot.numpy(), mujoco_fk[1], atol=1e-10)


def test_spheres_cover_the_capsules(robot):
    """Along every capsule's axis, the sphere union's cross-section radius is >= 85 % of
    the capsule's (spheres spaced at most one radius apart give sqrt(3)/2 ~ 87 %)."""
    for link, a, b, radius in robot.capsules:
        mine = robot.sphere_link == link
        centres, radii = robot.sphere_center[mine], robot.sphere_radius[mine]
        for t in np.linspace(0, 1, 50):
            p = a + t * (b - a)
            d2 = ((centres - p) ** 2).sum(1)
            section = np.sqrt(np.clip(radii**2 - d2, 0, None)).max()
            assert section >= 0.85 * radius


def test_ready_pose_end_effector(robot):
    # the ready pose puts the fingertip centre ahead of the base, pointing down
    fk = robot.fk(robot.ready)
    np.testing.assert_allclose(fk["ee_pos"], [0.307, 0.0, 0.487], atol=2e-3)
    assert fk["ee_rot"][2, 2] < -0.999
