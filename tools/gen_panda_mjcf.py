"""Write ``l2o/assets/panda/panda.xml`` from the Panda's published parameters.

This is the only place where the Panda's numbers are typed: the manufacturer's modified-DH
table and limits (Franka Emika's "Robot and interface specifications", as quoted in
REFERENCE.md section 5), the inertial parameters of the links and collision capsules. The
generated MJCF is the single source of truth at run time (:mod:`l2o.robots.panda` parses it
for the Warp kernels and the torch reference, MuJoCo loads it as the plant); regenerate it
with ``python tools/gen_panda_mjcf.py`` after changing anything here.

Modified DH (Craig): frame i = frame i-1 * RotX(alpha) * TransX(a) * RotZ(q_i) * TransZ(d).
RotZ and TransZ commute, so body i sits at RotX(alpha) @ (a, 0, d) with orientation
RotX(alpha) in its parent and rotates about its own z axis.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

# (a, d, alpha) for joints 1..7, then the flange (fixed).
DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
]
FLANGE = (0.0, 0.107, 0.0)
HAND_YAW = -math.pi / 4  # the hand is mounted rotated -pi/4 about the flange's z axis
TCP_OFFSET = 0.1034  # flange -> fingertip centre along the hand's z axis, m
Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
DQ_MAX = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
DDQ_MAX = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
TAU_MAX = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]

# Inertials (mass kg; centre of mass in the link's DH frame, m; inertia about the centre of
# mass, kg m^2, as ixx iyy izz ixy ixz iyz). Links 1-7: Gaz, Cognetti, Oliva, Robuffo
# Giordano, De Luca, "Dynamic Identification of the Franka Emika Panda Robot With Retrieval
# of Feasible Parameters Using Penalty-Based Optimization", IEEE RA-L 4(4), 2019, in the
# form franka_description and MuJoCo Menagerie publish them. Link 0 (fixed, irrelevant to
# the dynamics) and the hand (not identified by Gaz et al.) are franka_description's values.
INERTIALS = {
    "link0": (
        0.629769,
        (-0.041018, -0.00014, 0.049974),
        (0.00315, 0.00388, 0.004285, 8.2904e-7, 0.00015, 8.2299e-6),
    ),
    "link1": (
        4.970684,
        (0.003875, 0.002081, -0.04762),
        (0.70337, 0.70661, 0.009117, -0.000139, 0.006772, 0.019169),
    ),
    "link2": (
        0.646926,
        (-0.003141, -0.02872, 0.003495),
        (0.007962, 0.02811, 0.025995, -0.003925, 0.010254, 0.000704),
    ),
    "link3": (
        3.228604,
        (0.027518, 0.039252, -0.066502),
        (0.037242, 0.036155, 0.01083, -0.004761, -0.011396, -0.012805),
    ),
    "link4": (
        3.587895,
        (-0.05317, 0.104419, 0.027454),
        (0.025853, 0.019552, 0.028323, 0.007796, -0.001332, 0.008641),
    ),
    "link5": (
        1.225946,
        (-0.011953, 0.041065, -0.038437),
        (0.035549, 0.029474, 0.008627, -0.002117, -0.004037, 0.000229),
    ),
    "link6": (
        1.666555,
        (0.060149, -0.014117, -0.010517),
        (0.001964, 0.004354, 0.005433, 0.000109, -0.001158, 0.000341),
    ),
    "link7": (
        0.735522,
        (0.010517, -0.004252, 0.061597),
        (0.012516, 0.010027, 0.004815, -0.000428, -0.001196, -0.000741),
    ),
    "hand": (0.73, (-0.01, 0.0, 0.03), (0.001, 0.0025, 0.0017, 0.0, 0.0, 0.0)),
}

# Collision capsules (endpoint a, endpoint b, radius) in each body's frame, after the
# cylinder-plus-two-spheres collision model of franka_description's arm (coarse: they
# enclose the links' meshes with a few cm to spare).
CAPSULES = {
    "link0": [((-0.06, 0.0, 0.06), (-0.09, 0.0, 0.06), 0.09)],
    "link1": [((0.0, 0.0, -0.333), (0.0, 0.0, -0.05), 0.06)],
    "link2": [((0.0, 0.0, -0.06), (0.0, 0.0, 0.06), 0.06)],
    "link3": [((0.0, 0.0, -0.22), (0.0, 0.0, -0.07), 0.06)],
    "link4": [((0.0, 0.0, -0.06), (0.0, 0.0, 0.06), 0.06)],
    "link5": [
        ((0.0, 0.0, -0.31), (0.0, 0.0, -0.21), 0.06),
        ((0.0, 0.08, -0.20), (0.0, 0.08, -0.06), 0.025),
    ],
    "link6": [((0.0, 0.0, -0.07), (0.0, 0.0, 0.01), 0.05)],
    "link7": [((0.0, 0.0, -0.06), (0.0, 0.0, 0.08), 0.04)],
    "hand": [
        ((0.0, -0.05, 0.04), (0.0, 0.05, 0.04), 0.04),
        ((0.0, -0.05, 0.1), (0.0, 0.05, 0.1), 0.02),
    ],
}

# Joint-space servo of the plant (position actuators with velocity feedback, implicit in
# MuJoCo's implicitfast integrator) and reflected rotor inertia. Not published by Franka:
# the gains are MuJoCo Menagerie's, the armature is Menagerie's 0.1 kg m^2.
KP = [4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0]
KV = [450.0, 450.0, 350.0, 350.0, 200.0, 200.0, 200.0]
ARMATURE = 0.1
# Franka's ready pose (the reacher's start; STORM's retract pose).
READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def f(x: float) -> str:
    """A number written so that float32 and float64 readers get it back exactly."""
    if abs(x) < 1e-15:
        return "0"
    return repr(float(x))


def vec(v) -> str:
    return " ".join(f(x) for x in v)


def rotx_quat(alpha: float) -> tuple[float, ...]:
    return (math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0)


def dh_pos(a: float, d: float, alpha: float) -> tuple[float, ...]:
    return (a, -math.sin(alpha) * d, math.cos(alpha) * d)


def spheres_of(a, b, r) -> list[tuple[tuple[float, ...], float]]:
    """Spheres of the capsule's radius, centres spaced at most r apart along its axis, so
    the union covers the capsule to within r (1 - sqrt(3)/2) ~ 0.13 r of its surface."""
    a, b = np.asarray(a), np.asarray(b)
    count = max(2, math.ceil(np.linalg.norm(b - a) / r) + 1)
    return [(tuple(a + (b - a) * t), r) for t in np.linspace(0.0, 1.0, count)]


def body_xml(name: str, indent: str) -> list[str]:
    mass, com, inertia = INERTIALS[name]
    lines = [f'{indent}<inertial pos="{vec(com)}" mass="{f(mass)}" fullinertia="{vec(inertia)}"/>']
    for k, (a, b, r) in enumerate(CAPSULES[name]):
        lines.append(
            f'{indent}<geom name="capsule_{name}_{k}" class="collision" '
            f'fromto="{vec(a)} {vec(b)}" size="{f(r)}"/>'
        )
    count = 0
    for a, b, r in CAPSULES[name]:
        for centre, radius in spheres_of(a, b, r):
            lines.append(
                f'{indent}<site name="sphere_{name}_{count}" class="sphere" pos="{vec(centre)}" '
                f'size="{f(radius)}"/>'
            )
            count += 1
    return lines


def generate() -> str:
    out = [
        "<!-- GENERATED by tools/gen_panda_mjcf.py: edit that file, not this one. -->",
        "<!--",
        "  Franka Emika Panda for l2o: kinematics from the manufacturer's modified-DH table",
        "  (joint i: a, d, alpha), limits from its datasheet, link inertials from Gaz et al.,",
        "  RA-L 2019 (as published in franka_description), hand inertial from franka_description.",
        "  Conventions read by l2o.robots.panda:",
        "   * bodies link1..link7 carry hinge joints joint1..joint7 (axis along the body's z);",
        "   * body 'hand' is fixed to link7 at the flange; site 'ee' is the fingertip centre (TCP);",
        "   * geoms 'capsule_<body>_<k>' (class collision) are the exact collision model;",
        "   * sites 'sphere_<body>_<k>' (class sphere, size = radius) are the fast sphere set",
        "     that the MPC costs use, generated to cover the capsules;",
        "   * custom numerics 'velocity_limit', 'acceleration_limit' (per joint), 'ready_pose';",
        "     joint ranges are the position limits, actuator forceranges the torque limits.",
        "  Plant: position servo (kp, kv) with gravity compensation (gravcomp=1 on the bodies),",
        "  implicitfast integrator; capsules do not collide in the plant (reacher has no",
        "  obstacles; exact checks query them explicitly).",
        "  DH table (a, d, alpha):",
    ]
    for i, (a, d, alpha) in enumerate(DH, 1):
        out.append(f"    joint {i}: {a}, {d}, {alpha:.6f}")
    out.append(
        f"    flange: {FLANGE[0]}, {FLANGE[1]}, {FLANGE[2]}; hand yaw {HAND_YAW:.6f}, TCP +{TCP_OFFSET} m"
    )
    out += [
        "-->",
        '<mujoco model="panda">',
        '  <compiler angle="radian" autolimits="true"/>',
        '  <option timestep="0.002" integrator="implicitfast"/>',
        "  <custom>",
        f'    <numeric name="velocity_limit" data="{vec(DQ_MAX)}"/>',
        f'    <numeric name="acceleration_limit" data="{vec(DDQ_MAX)}"/>',
        f'    <numeric name="ready_pose" data="{vec(READY)}"/>',
        "  </custom>",
        "  <default>",
        '    <default class="panda">',
        f'      <joint type="hinge" armature="{f(ARMATURE)}"/>',
        '      <default class="collision">',
        '        <geom type="capsule" contype="0" conaffinity="0" group="3" rgba="0.9 0.9 0.9 1"/>',
        "      </default>",
        '      <default class="sphere">',
        '        <site type="sphere" group="4" rgba="0.2 0.6 1 0.3"/>',
        "      </default>",
        "    </default>",
        "  </default>",
        "  <worldbody>",
        '    <light pos="0 0 3" dir="0 0 -1"/>',
        '    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.8 0.8 0.8 1" contype="0" conaffinity="0"/>',
        '    <body name="link0" childclass="panda">',
    ]
    indent = "      "
    out += body_xml("link0", indent)
    for i, (a, d, alpha) in enumerate(DH, 1):
        q = rotx_quat(alpha)
        out.append(
            f'{indent}<body name="link{i}" pos="{vec(dh_pos(a, d, alpha))}" quat="{vec(q)}" gravcomp="1">'
        )
        indent += "  "
        out.append(
            f'{indent}<joint name="joint{i}" axis="0 0 1" range="{f(Q_MIN[i - 1])} {f(Q_MAX[i - 1])}" '
            f'actuatorfrcrange="{f(-TAU_MAX[i - 1])} {f(TAU_MAX[i - 1])}"/>'
        )
        out += body_xml(f"link{i}", indent)
    a, d, alpha = FLANGE
    yaw = (math.cos(HAND_YAW / 2), 0.0, 0.0, math.sin(HAND_YAW / 2))
    out.append(
        f'{indent}<body name="hand" pos="{vec(dh_pos(a, d, alpha))}" quat="{vec(yaw)}" gravcomp="1">'
    )
    out += body_xml("hand", indent + "  ")
    out.append(f'{indent}  <site name="ee" pos="0 0 {f(TCP_OFFSET)}" size="0.01" rgba="1 0 0 1"/>')
    out.append(f"{indent}</body>")
    for _ in range(8):
        indent = indent[:-2]
        out.append(f"{indent}</body>")
    out.append("  </worldbody>")
    out.append("  <actuator>")
    for i in range(7):
        out.append(
            f'    <position name="servo{i + 1}" joint="joint{i + 1}" kp="{f(KP[i])}" kv="{f(KV[i])}" '
            f'ctrllimited="false"/>'
        )
    out.append("  </actuator>")
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    path = Path(__file__).resolve().parents[1] / "l2o" / "assets" / "panda" / "panda.xml"
    path.write_text(generate())
    print(f"wrote {path}")
