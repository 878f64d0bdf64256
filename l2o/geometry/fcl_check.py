"""Exact collision checking of the Panda against a world with python-fcl.

The robot is its MJCF's collision capsules (``capsule_*`` geoms, read by
:func:`l2o.robots.panda.load_panda`), posed by forward kinematics of a configuration q;
obstacles become ``fcl.Sphere``, ``fcl.Box``, ``fcl.Capsule`` or an ``fcl.BVHModel`` of the
mesh. A check returns whether any capsule touches any obstacle and the minimum signed
distance over all (capsule, obstacle) pairs (m; < 0: minus the penetration depth).

Signed distance when shapes overlap: FCL's GJK/EPA gives it for primitive pairs
(``enable_signed_distance``); for a mesh it only reports -1, so a colliding
(capsule, mesh) pair's depth is computed here as ``r - min_s sdf(a + s (b - a))`` over the
capsule's axis sampled every ``axis_step`` (default 1 mm), with the mesh's exact signed
distance from :func:`mesh_signed_distance` (closest points of all triangles, sign by the
generalised winding number, numpy only).

This is the plant's and evaluator's judge of collisions and the oracle that the Warp sphere
costs are tested against; at 3-6 us per pair query it is never in the rollout's loop.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from l2o.geometry.world import Box, Capsule, Mesh, Sphere, World, quat_to_rot
from l2o.robots.panda import PandaModel, load_panda

logger = logging.getLogger(__name__)

__all__ = [
    "CheckResult",
    "FclChecker",
    "capsule_frames",
    "mesh_signed_distance",
]


@dataclass(frozen=True)
class CheckResult:
    """One configuration's verdict.

    Attributes:
        collide: any robot capsule touches or penetrates any obstacle.
        distance: minimum signed distance over (capsule, obstacle) pairs, m (inf: no
            obstacles).
        pair: (capsule index, obstacle index) attaining it, or None.
    """

    collide: bool
    distance: float
    pair: tuple[int, int] | None


def _segment_frame(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Rotation (3, 3) taking +z onto a -> b, its midpoint (3,), and its length."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    if length < 1e-12:
        return np.eye(3), 0.5 * (a + b), 0.0
    z = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1), 0.5 * (a + b), length


def _local_frames(model: PandaModel) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """Per capsule: link, rotation (3, 3) and centre (3,) in the link's frame, length."""
    out = []
    for link, a, b, _ in model.capsules:
        rot, mid, length = _segment_frame(a, b)
        out.append((int(link), rot, mid, length))
    return out


def capsule_frames(model: PandaModel, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """World (rotation (3, 3), centre (3,)) of every collision capsule at configuration q (7,);
    each capsule's segment runs along its frame's z axis (as fcl.Capsule's)."""
    fk = model.fk(np.asarray(q, dtype=np.float64))
    return [
        (fk["link_rot"][link] @ rot, fk["link_pos"][link] + fk["link_rot"][link] @ mid)
        for link, rot, mid, _ in _local_frames(model)
    ]


def capsule_segments(
    model: PandaModel, q: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """World end points a (3,), b (3,) and radius of every collision capsule at q (7,)."""
    fk = model.fk(np.asarray(q, dtype=np.float64))
    out = []
    for link, a, b, r in model.capsules:
        rot_l, pos_l = fk["link_rot"][link], fk["link_pos"][link]
        out.append((pos_l + rot_l @ a, pos_l + rot_l @ b, float(r)))
    return out


# -- exact mesh signed distance (numpy) ----------------------------------------------------------
def _closest_on_triangles(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Squared distance (P, F) of points (P, 3) to triangles (F, 3, 3) (Ericson's regions)."""
    a, b, c = tri[None, :, 0], tri[None, :, 1], tri[None, :, 2]
    p = p[:, None]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = p - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        closest = a + ab * v[..., None] + ac * w[..., None]  # interior
        # edges (checked after the interior so that they override it where they apply)
        t_ab = np.clip(d1 / np.where(d1 - d3 != 0, d1 - d3, 1), 0, 1)
        t_ac = np.clip(d2 / np.where(d2 - d6 != 0, d2 - d6, 1), 0, 1)
        t_bc = np.clip(
            (d4 - d3) / np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) + (d5 - d6), 1), 0, 1
        )
    e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    e_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    closest = np.where(e_ab[..., None], a + ab * t_ab[..., None], closest)
    closest = np.where(e_ac[..., None], a + ac * t_ac[..., None], closest)
    closest = np.where(e_bc[..., None], b + (c - b) * t_bc[..., None], closest)
    # vertices
    closest = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, closest)
    closest = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, closest)
    closest = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, closest)
    return ((p - closest) ** 2).sum(-1)


def _winding_number(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Generalised winding number (P,) of a closed triangle mesh (F, 3, 3) at points (P, 3)."""
    a, b, c = (tri[None, :, i] - p[:, None] for i in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    det = (a * np.cross(b, c)).sum(-1)
    div = la * lb * lc + (a * b).sum(-1) * lc + (a * c).sum(-1) * lb + (b * c).sum(-1) * la
    return (2.0 * np.arctan2(det, div)).sum(-1) / (4.0 * np.pi)


def mesh_signed_distance(mesh, points: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Exact signed distance (P,) of points (P, 3) to a watertight trimesh (< 0 inside):
    brute force over all triangles (for tests and the checker's rare deep cases)."""
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.empty(len(pts))
    for s in range(0, len(pts), chunk):
        p = pts[s : s + chunk]
        dist = np.sqrt(_closest_on_triangles(p, tri).min(-1))
        inside = _winding_number(p, tri) > 0.5
        out[s : s + chunk] = np.where(inside, -dist, dist)
    return out


# -- the checker -------------------------------------------------------------------------------
class FclChecker:
    """FCL collision checks of the Panda's capsules against one :class:`World`.

    Args:
        world: the obstacles.
        model: the robot (default: the packaged Panda).
        axis_step: sampling of a capsule's axis for a colliding mesh pair's depth, m (a
            coarse pass at 10 x this step, then this step within one coarse step of its
            minimum).
    """

    def __init__(self, world: World, model: PandaModel | None = None, axis_step: float = 0.001):
        import fcl

        self._fcl = fcl
        self.world = world
        self.model = model or load_panda()
        self.axis_step = float(axis_step)
        self._frames = _local_frames(self.model)
        self._radii = [float(r) for *_, r in self.model.capsules]
        self._capsules = [
            fcl.CollisionObject(fcl.Capsule(r, length))
            for r, (*_, length) in zip(self._radii, self._frames)
        ]
        self._obstacles = [self._fcl_object(o) for o in world.obstacles]
        self._meshes = {
            i: o.to_trimesh() for i, o in enumerate(world.obstacles) if isinstance(o, Mesh)
        }
        self._broadphase = None
        self._balls = None

    def _fcl_object(self, obs):
        fcl = self._fcl
        if isinstance(obs, Sphere):
            geom = fcl.Sphere(float(obs.radius))
        elif isinstance(obs, Box):
            geom = fcl.Box(*(float(v) for v in obs.extents))
        elif isinstance(obs, Capsule):
            geom = fcl.Capsule(float(obs.radius), float(obs.length))
        else:
            mesh = obs.local_mesh()
            geom = fcl.BVHModel()
            geom.beginModel(len(mesh.vertices), len(mesh.faces))
            geom.addSubModel(
                np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
            )
            geom.endModel()
        tf = fcl.Transform(quat_to_rot(obs.quat), np.asarray(obs.center, dtype=np.float64))
        return fcl.CollisionObject(geom, tf)

    def _poses(self, qs: np.ndarray):
        """Per configuration of qs (N, 7): per capsule (rotation, centre, half axis), world."""
        fk = self.model.fk(qs)
        link_rot, link_pos = fk["link_rot"], fk["link_pos"]  # (N, 8, 3, 3), (N, 8, 3)
        out = []
        for link, rot, mid, length in self._frames:
            r = link_rot[:, link] @ rot
            c = link_pos[:, link] + link_rot[:, link] @ mid
            out.append((r, c, 0.5 * length * r[..., 2]))
        return out

    def _mesh_depth(self, obs: int, center: np.ndarray, half: np.ndarray, radius: float) -> float:
        """Signed distance of a capsule (centre, half axis vector, radius) to mesh ``obs``."""
        mesh = self._meshes[obs]
        length = 2.0 * float(np.linalg.norm(half))
        coarse = 10.0 * self.axis_step
        s = np.linspace(-1.0, 1.0, max(2, int(np.ceil(length / coarse)) + 1))
        d = mesh_signed_distance(mesh, center + s[:, None] * half)
        # the sdf is 1-Lipschitz: near a minimum, refine within one coarse step of it
        ds = (s[1] - s[0]) if len(s) > 1 else 2.0
        s0 = s[int(np.argmin(d))]
        n = max(2, int(np.ceil(ds * length / self.axis_step)) + 1)
        fine = np.clip(np.linspace(s0 - ds, s0 + ds, n), -1.0, 1.0)
        d_fine = mesh_signed_distance(mesh, center + fine[:, None] * half)
        return float(min(d.min(), d_fine.min()) - radius)

    def _check_posed(self, poses, n: int) -> CheckResult:
        fcl = self._fcl
        for obj, (rot, c, _) in zip(self._capsules, poses):
            obj.setTransform(fcl.Transform(rot[n], c[n]))
        best, pair, collide = np.inf, None, False
        for i, cap in enumerate(self._capsules):
            for j, obs in enumerate(self._obstacles):
                req = fcl.DistanceRequest(enable_signed_distance=True)
                d = fcl.distance(cap, obs, req, fcl.DistanceResult())
                # FCL's distance is positive only for separated shapes (a mesh in contact
                # reports -1): ask collide only when it could be a contact
                hit = False
                if d <= 1e-6:
                    hit = fcl.collide(cap, obs, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
                if hit and j in self._meshes:
                    _, c, half = poses[i]
                    d = min(self._mesh_depth(j, c[n], half[n], self._radii[i]), 0.0)
                elif hit:
                    d = min(d, 0.0)
                collide |= hit
                if d < best:
                    best, pair = float(d), (i, j)
        return CheckResult(collide=collide, distance=best, pair=pair)

    def check(self, q) -> CheckResult:
        """The verdict at configuration q (7,)."""
        poses = self._poses(np.asarray(q, dtype=np.float64).reshape(1, 7))
        return self._check_posed(poses, 0)

    def check_many(self, qs) -> tuple[np.ndarray, np.ndarray]:
        """Verdicts of configurations (N, 7): collide (N,) bool, distance (N,) float64."""
        qs = np.asarray(qs, dtype=np.float64).reshape(-1, 7)
        poses = self._poses(qs)
        res = [self._check_posed(poses, n) for n in range(len(qs))]
        return np.array([r.collide for r in res], dtype=bool), np.array([r.distance for r in res])

    def path_collides(self, qs) -> bool:
        """Whether any configuration of a path (T, 7) collides (stops at the first).

        FCL sees only the configurations where some capsule reaches an obstacle's bounding
        ball (a necessary condition for contact, tested for the whole path at once), in one
        broad-phase query each (dynamic AABB trees of the capsules and of the obstacles):
        the pairwise checker's verdicts, at a fraction of its cost on the Obstacles task's
        paths, which are judged every episode of training and evaluation."""
        fcl = self._fcl
        qs = np.asarray(qs, dtype=np.float64).reshape(-1, 7)
        if not self._obstacles:
            return False
        poses = self._poses(qs)
        near = np.flatnonzero(self._may_touch(poses))
        if not len(near):
            return False
        robot, world = self._managers()
        for n in near:
            for obj, (rot, c, _) in zip(self._capsules, poses):
                obj.setTransform(fcl.Transform(rot[n], c[n]))
            robot.update()
            data = fcl.CollisionData()
            robot.collide(world, data, fcl.defaultCollisionCallback)
            if data.result.is_collision:
                return True
        return False

    def _may_touch(self, poses) -> np.ndarray:
        """(N,) bool: some capsule's segment lies within its radius plus an obstacle's
        bounding-ball radius of that ball's centre (no contact is possible elsewhere)."""
        centers, reach = self._bounding_balls()  # (O, 3), (O,)
        out = None
        for (_, c, half), radius in zip(poses, self._radii):
            a, ab = c - half, 2.0 * half  # segment start (N, 3) and direction (N, 3)
            ap = centers[None] - a[:, None]  # (N, O, 3)
            denom = np.maximum((ab * ab).sum(-1), 1e-18)[:, None]
            t = np.clip((ap * ab[:, None]).sum(-1) / denom, 0.0, 1.0)  # (N, O)
            gap = np.linalg.norm(ap - t[..., None] * ab[:, None], axis=-1)
            hit = (gap <= reach[None] + radius + 1e-6).any(-1)
            out = hit if out is None else out | hit
        return out

    def _bounding_balls(self) -> tuple[np.ndarray, np.ndarray]:
        """Each obstacle's bounding ball: centres (O, 3) and radii (O,), m."""
        if self._balls is None:
            centers, reach = [], []
            for obs in self.world.obstacles:
                center = np.asarray(obs.center, dtype=np.float64)
                if isinstance(obs, Sphere):
                    r = float(obs.radius)
                elif isinstance(obs, Box):
                    r = 0.5 * float(np.linalg.norm(obs.extents))
                elif isinstance(obs, Capsule):
                    r = 0.5 * float(obs.length) + float(obs.radius)
                else:  # a mesh lies in the convex hull of its vertices
                    vertices = np.asarray(obs.to_trimesh().vertices, dtype=np.float64)
                    r = float(np.linalg.norm(vertices - center, axis=-1).max())
                centers.append(center)
                reach.append(r)
            self._balls = (np.array(centers).reshape(-1, 3), np.array(reach))
        return self._balls

    def _managers(self):
        """The capsules' and the obstacles' broad-phase trees, built on first use."""
        if self._broadphase is None:
            fcl = self._fcl
            robot, world = (
                fcl.DynamicAABBTreeCollisionManager(),
                fcl.DynamicAABBTreeCollisionManager(),
            )
            robot.registerObjects(self._capsules)
            world.registerObjects(self._obstacles)
            robot.setup()
            world.setup()
            self._broadphase = (robot, world)
        return self._broadphase
