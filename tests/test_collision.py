"""World geometry, signed distances, the sphere collision cost and the FCL oracle.

Truths each test checks against, none of them the code under test:

* primitive SDFs: closed forms written independently in the world frame (point-segment
  distance, projection onto a box) with scipy's rotations, and the exact distance to the
  box's own triangle mesh; Warp against the torch reference;
* the mesh SDF grid: trimesh's closest points on every triangle (brute force) with the sign
  from an independent numpy winding number;
* the Warp sphere-set verdict: python-fcl on the MJCF's capsules, on random configurations
  within the joint limits, outside the 1 cm band |d_FCL| < 0.01 m (d_FCL: FCL's minimum
  signed distance over capsule-obstacle pairs, negative when penetrating);
* obstacle sampling: its documented uniform ranges (bounds, Kolmogorov-Smirnov) and seeds.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

pytest.importorskip("warp")
fcl = pytest.importorskip("fcl")
trimesh = pytest.importorskip("trimesh")
from scipy.spatial.transform import Rotation  # noqa: E402
from scipy.stats import kstest  # noqa: E402

from l2o import registry  # noqa: E402
from l2o.config import ConfigError  # noqa: E402
from l2o.costs.collision import SphereCollisionConfig, SphereCollisionCost, SphereFK  # noqa: E402
from l2o.geometry.fcl_check import (  # noqa: E402
    FclChecker,
    capsule_segments,
    mesh_signed_distance,
)
from l2o.geometry.sdf import bake_sdf_grid, sphere_collision, world_sdf  # noqa: E402
from l2o.geometry.world import (  # noqa: E402
    Box,
    Capsule,
    Mesh,
    Sphere,
    SphereWorldConfig,
    World,
    obstacle_from_spec,
    pack_worlds,
    sample_sphere_world,
)
from l2o.robots.panda import load_panda  # noqa: E402

logger = logging.getLogger(__name__)

BAND = 0.01  # m: configurations with |d_FCL| < BAND are excluded from the agreement


def _rot(quat_wxyz) -> np.ndarray:
    """scipy's rotation of a (w, x, y, z) quaternion (independent of our quat_to_rot)."""
    w, x, y, z = quat_wxyz
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def _random_quat(rng) -> list[float]:
    q = rng.normal(size=4)
    return list(q / np.linalg.norm(q))


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=-1)


def _box_dist(p: np.ndarray, center, extents, quat) -> np.ndarray:
    """Projection onto the box outside, depth to the nearest face inside (world frame in,
    box frame by scipy's rotation)."""
    local = (p - np.asarray(center)) @ _rot(quat)
    half = 0.5 * np.asarray(extents)
    outside = np.linalg.norm(local - np.clip(local, -half, half), axis=-1)
    inside = np.all(np.abs(local) <= half, axis=-1)
    depth = np.min(half - np.abs(local), axis=-1)
    return np.where(inside, -depth, outside)


@pytest.fixture(scope="module")
def mesh_files(tmp_path_factory):
    """A convex mesh (icosphere), a box mesh (sharp edges) and a torus (non-convex)."""
    root = tmp_path_factory.mktemp("meshes")
    paths = {}
    for name, mesh in {
        "ico": trimesh.creation.icosphere(subdivisions=2, radius=0.1),
        "box": trimesh.creation.box(extents=[0.3, 0.12, 0.2]),
        "torus": trimesh.creation.torus(
            major_radius=0.12, minor_radius=0.04, major_sections=32, minor_sections=12
        ),
    }.items():
        path = root / f"{name}.stl"
        mesh.export(path)
        paths[name] = str(path)
    return paths


# -- specs and packing -------------------------------------------------------------------------
def test_specs_parse_round_trip_and_name_bad_keys(mesh_files):
    specs = [
        {"type": "sphere", "center": [0.5, 0, 0.5], "radius": 0.1},
        {"type": "box", "center": [0, 0.5, 0.4], "extents": [0.2, 0.1, 0.3], "quat": [1, 0, 0, 0]},
        {"type": "capsule", "center": [0, -0.5, 0.4], "radius": 0.05, "length": 0.3},
        {"type": "mesh", "path": mesh_files["ico"], "center": [-0.5, 0, 0.5]},
    ]
    world = World.from_specs(specs)
    assert [type(o) for o in world.obstacles] == [Sphere, Box, Capsule, Mesh]
    assert World.from_specs(world.specs()) == world
    with pytest.raises(ConfigError, match=r"obstacles\[0\]\.type"):
        World.from_specs([{"type": "cone"}])
    with pytest.raises(ConfigError, match=r"unknown field.*'size'"):
        obstacle_from_spec({"type": "sphere", "center": [0, 0, 0], "radius": 1, "size": 2})
    with pytest.raises(ConfigError, match=r"needs \['radius'\]"):
        obstacle_from_spec({"type": "sphere", "center": [0, 0, 0]})
    with pytest.raises(ConfigError, match=r"obstacle\.radius: must be > 0"):
        obstacle_from_spec({"type": "sphere", "center": [0, 0, 0], "radius": -1})
    with pytest.raises(ConfigError, match=r"obstacle\.center"):
        obstacle_from_spec({"type": "sphere", "center": [0, 0], "radius": 1})
    with pytest.raises(ConfigError, match="no such file"):
        obstacle_from_spec({"type": "mesh", "path": "/nonexistent.stl"})


def test_packing_pads_to_the_largest_world():
    a = World.from_specs([{"type": "sphere", "center": [1, 0, 0], "radius": 0.1}] * 3)
    pack = pack_worlds([a, World()])
    assert pack.batch_size == torch.Size([2])
    assert pack["obstacle_int"].shape[:2] == (2, 3)
    assert pack["obstacle_int"][1, :, 0].eq(0).all()  # padding: type 0
    far = world_sdf(torch.zeros(2, 1, 3), pack)
    assert far[0, 0] == pytest.approx(0.9, abs=1e-6)
    assert far[1, 0] > 1e8  # an empty world is far from everything


# -- primitive SDFs ------------------------------------------------------------------------------
def test_primitive_sdfs_match_closed_forms_warp_and_torch():
    rng = np.random.default_rng(0)
    obstacles, truths = [], []
    pts = rng.uniform(-0.6, 0.6, size=(4000, 3))
    for _ in range(4):
        c = rng.uniform(-0.3, 0.3, 3)
        r = rng.uniform(0.05, 0.2)
        obstacles.append({"type": "sphere", "center": list(c), "radius": r})
        truths.append(np.linalg.norm(pts - c, axis=-1) - r)
        quat = _random_quat(rng)
        ext = rng.uniform(0.05, 0.4, 3)
        obstacles.append({"type": "box", "center": list(c), "extents": list(ext), "quat": quat})
        truths.append(_box_dist(pts, c, ext, quat))
        quat = _random_quat(rng)
        length = rng.uniform(0.05, 0.4)
        axis = _rot(quat)[:, 2] * 0.5 * length
        obstacles.append(
            {"type": "capsule", "center": list(c), "radius": r, "length": length, "quat": quat}
        )
        truths.append(_seg_dist(pts, c - axis, c + axis) - r)
    worlds = [World.from_specs([o]) for o in obstacles]
    pack = pack_worlds(worlds)
    points = torch.as_tensor(pts)[None].expand(len(worlds), -1, -1)
    truth = torch.as_tensor(np.stack(truths))
    ref = world_sdf(points, pack, backend="torch")  # float64
    fast = world_sdf(points.float(), pack)  # Warp, float32
    err_ref = (ref - truth).abs().max().item()
    err_fast = (fast.double() - truth).abs().max().item()
    logger.info("primitive SDF max error: torch %.2e m, warp %.2e m", err_ref, err_fast)
    assert err_ref < 1e-6  # float32 storage of the obstacles' parameters
    assert err_fast < 2e-6
    # a box is its own triangle mesh: exact distance to its faces
    box_rows = [i for i, o in enumerate(obstacles) if o["type"] == "box"]
    for i in box_rows[:2]:
        mesh = worlds[i].obstacles[0].to_trimesh()
        exact = mesh_signed_distance(mesh, pts[:500])
        assert np.abs(ref[i, :500].numpy() - exact).max() < 1e-6


def test_world_sdf_is_the_min_over_obstacles_and_warp_matches_torch_with_meshes(mesh_files):
    rng = np.random.default_rng(1)
    specs = [
        {"type": "sphere", "center": [0.3, 0, 0.2], "radius": 0.1},
        {"type": "box", "center": [-0.2, 0.2, 0.1], "extents": [0.2, 0.1, 0.3],
         "quat": _random_quat(rng)},
        {"type": "capsule", "center": [0, -0.3, 0.3], "radius": 0.05, "length": 0.2,
         "quat": _random_quat(rng)},
        {"type": "mesh", "path": mesh_files["torus"], "center": [0.1, 0.1, -0.2],
         "quat": _random_quat(rng)},
    ]  # fmt: skip
    pack = pack_worlds([World.from_specs(specs), World.from_specs(specs[:2])])
    singles = pack_worlds([World.from_specs([s]) for s in specs])
    pts = torch.as_tensor(rng.uniform(-0.6, 0.6, size=(3000, 3)), dtype=torch.float32)
    fast = world_sdf(pts[None].expand(2, -1, -1), pack)
    ref = world_sdf(pts[None].expand(2, -1, -1).double(), pack, backend="torch")
    assert (fast.double() - ref).abs().max().item() < 1e-5
    each = world_sdf(pts[None].expand(4, -1, -1), singles)
    assert torch.allclose(fast[0], each.amin(0), atol=1e-6)
    assert torch.allclose(fast[1], each[:2].amin(0), atol=1e-6)


# -- mesh SDF grid ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["ico", "box", "torus"])
def test_mesh_grid_matches_trimesh_distances(mesh_files, name):
    rng = np.random.default_rng(2)
    quat = _random_quat(rng)
    center = rng.uniform(-0.2, 0.2, 3)
    obstacle = obstacle_from_spec(
        {"type": "mesh", "path": mesh_files[name], "center": list(center), "quat": quat}
    )
    mesh = obstacle.to_trimesh()  # in the world frame
    lo, hi = mesh.bounds[0] - 0.08, mesh.bounds[1] + 0.08
    pts = rng.uniform(lo, hi, size=(1500, 3))
    # trimesh's own closest point on each triangle, every (point, triangle) pair
    tri = mesh.triangles
    pairs = trimesh.triangles.closest_point(
        np.repeat(tri[None], len(pts), 0).reshape(-1, 3, 3), np.repeat(pts, len(tri), 0)
    ).reshape(len(pts), len(tri), 3)
    unsigned = np.linalg.norm(pairs - pts[:, None], axis=-1).min(-1)
    truth = np.where(mesh_signed_distance(mesh, pts) < 0, -unsigned, unsigned)
    got = world_sdf(
        torch.as_tensor(pts, dtype=torch.float32)[None], pack_worlds([World((obstacle,))])
    )
    err = np.abs(got[0].numpy() - truth)
    near = np.abs(truth) < 0.05
    grid = obstacle.grid()
    local = (pts - center) @ _rot(quat)  # the points in the mesh's frame
    in_grid = np.all((local >= grid.lower) & (local <= grid.upper), axis=-1)
    logger.info(
        "mesh %s grid (cell %.3f m): max error %.2e m, near the surface (|d| < 5 cm) "
        "%.2e m, median inside the grid %.2e m",
        name, obstacle.cell, err.max(), err[near].max(), np.median(err[in_grid]),
    )  # fmt: skip
    # trilinear interpolation of a 1 cm grid: small where the distance is smooth, up to a
    # few mm across the kinks of the distance field (edges, the medial axis inside)
    assert near.sum() > 300 and in_grid.sum() > 300
    assert err[near].max() < 0.25 * obstacle.cell
    assert np.median(err[in_grid]) < 0.05 * obstacle.cell
    # beyond the grid the value over-estimates, never under-estimates, the distance
    assert np.all(got[0].numpy()[~in_grid] >= truth[~in_grid] - 1e-5)
    # the sign is right wherever the surface is more than a cell away
    far = np.abs(truth) > obstacle.cell
    assert np.all(np.sign(got[0].numpy()[far]) == np.sign(truth[far]))


def test_grid_bake_warp_agrees_with_independent_numpy_sign_and_distance(mesh_files):
    mesh = trimesh.load(mesh_files["torus"], force="mesh")
    grid = bake_sdf_grid(mesh, cell=0.02, padding=0.03)
    axes = [grid.lower[a] + grid.cell[a] * np.arange(grid.values.shape[a]) for a in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    pick = np.random.default_rng(9).choice(len(pts), 2000, replace=False)
    exact = mesh_signed_distance(mesh, pts[pick])
    assert np.abs(grid.values.reshape(-1)[pick] - exact).max() < 1e-5
    assert (exact < 0).sum() > 50  # inside points were checked too


# -- collision cost ---------------------------------------------------------------------------------
def test_collision_cost_is_the_hinge_of_clearances():
    rng = np.random.default_rng(3)
    world = World.from_specs(
        [
            {"type": "sphere", "center": [0.4, 0.0, 0.4], "radius": 0.12},
            {"type": "box", "center": [0.0, 0.4, 0.3], "extents": [0.3, 0.1, 0.6]},
        ]
    )
    pack = pack_worlds([world, world])
    centers = torch.as_tensor(rng.uniform(-0.1, 0.7, size=(2, 3, 4, 5, 3)), dtype=torch.float32)
    radii = torch.as_tensor(rng.uniform(0.02, 0.08, size=5), dtype=torch.float32)
    p = centers.double().numpy().reshape(-1, 3)
    sdf = np.minimum(
        np.linalg.norm(p - [0.4, 0.0, 0.4], axis=-1) - 0.12,
        _box_dist(p, [0.0, 0.4, 0.3], [0.3, 0.1, 0.6], [1, 0, 0, 0]),
    ).reshape(2, 3, 4, 5)
    clear = sdf - radii.double().numpy()
    for reduce in ("sum", "max"):
        cfg = SphereCollisionConfig(weight=7.0, activation_distance=0.05, reduce=reduce)
        for backend in ("warp", "torch"):
            cost = SphereCollisionCost(
                SphereCollisionConfig(**{**cfg.__dict__, "backend": backend})
            )
            got, got_clear = cost.evaluate(centers, radii, pack)
            hinge = np.maximum(0.0, 0.05 - clear)
            want = 7.0 * (hinge.sum(-1) if reduce == "sum" else hinge.max(-1))
            assert got.shape == (2, 3, 4)
            np.testing.assert_allclose(got.numpy(), want, atol=1e-4)
            np.testing.assert_allclose(got_clear.numpy(), clear.min(-1), atol=1e-6)
    assert (clear < 0).any() and (clear > 0.05).any()  # both sides of the hinge were seen


def test_collision_cost_from_states_uses_the_panda_spheres():
    model = load_panda()
    cost = registry.load("costs", "sphere_collision")()
    assert isinstance(cost, SphereCollisionCost)
    ctx = cost.example_context(2)
    gen = torch.Generator().manual_seed(4)
    lo, hi = torch.as_tensor(model.q_min), torch.as_tensor(model.q_max)
    q = lo + (hi - lo) * torch.rand(2, 6, 5, 7, generator=gen, dtype=torch.float64)
    states = torch.cat([q, torch.zeros(2, 6, 5, 15, dtype=torch.float64)], -1)
    run = cost.running(states, torch.zeros(2, 6, 5, 7), ctx)
    spheres = torch.as_tensor(model.fk(q.numpy())["spheres"])  # the model's numpy FK
    want = cost.from_spheres(spheres, torch.as_tensor(model.sphere_radius), ctx)
    assert run.shape == (2, 6, 5)
    torch.testing.assert_close(run, want, atol=1e-2, rtol=1e-5)
    fk = SphereFK(model, dtype=torch.float64)
    torch.testing.assert_close(fk(q), spheres, atol=1e-12, rtol=0)
    # the fused Warp kernel (FK inside) against the torch backend, both reductions
    for reduce in ("sum", "max"):
        warp = SphereCollisionCost(SphereCollisionConfig(reduce=reduce))
        ref = SphereCollisionCost(SphereCollisionConfig(reduce=reduce, backend="torch"))
        a, b = warp.running(states, None, ctx), ref.running(states, None, ctx)
        torch.testing.assert_close(a, b, atol=1e-2, rtol=1e-5)
        assert (b > 0).any() and (b == 0).any()  # colliding and free poses were both seen
    with pytest.raises(KeyError, match="packed world"):
        cost.running(states, None, None)


# -- the FCL oracle ----------------------------------------------------------------------------------
def test_fcl_distance_matches_closed_form_capsule_sphere_distances():
    """Our FCL set-up (capsule frames, signed distances) against point-segment distances."""
    model = load_panda()
    rng = np.random.default_rng(5)
    for _ in range(40):
        c = rng.uniform([-0.2, -0.6, 0.0], [0.7, 0.6, 1.0])
        r = rng.uniform(0.03, 0.15)
        checker = FclChecker(World((Sphere(tuple(c), r),)), model)
        q = rng.uniform(model.q_min, model.q_max)
        res = checker.check(q)
        exact = min(_seg_dist(c[None], a, b)[0] - rc - r for a, b, rc in capsule_segments(model, q))
        assert res.distance == pytest.approx(exact, abs=1e-5)  # GJK's tolerance
        assert res.collide == (exact < 0)


def test_sphere_set_lies_inside_the_capsules_and_covers_them_to_within_the_band():
    """Why the verdicts agree outside the band: every sphere is inside a capsule (so the
    spheres never report a collision the capsules do not have, up to float32), and each
    capsule's spheres run from end to end, so the capsule surface sticks out of them by at
    most r - sqrt(r^2 - (s/2)^2) (s: spacing of the centres), less than the band."""
    model = load_panda()
    worst = 0.0
    for link, a, b, r in model.capsules:
        axis = b - a
        on = []
        for k in np.flatnonzero(model.sphere_link == link):
            c, rs = model.sphere_center[k], model.sphere_radius[k]
            t = float(np.clip((c - a) @ axis / max(axis @ axis, 1e-12), 0, 1))
            if np.linalg.norm(c - (a + t * axis)) + rs <= r + 1e-9 and rs == pytest.approx(r):
                on.append(t)
        assert on, f"capsule on link {link} has no spheres"
        on = np.sort(on)
        assert on[0] == pytest.approx(0.0) and on[-1] == pytest.approx(1.0)
        gap = np.diff(on).max(initial=0.0) * np.linalg.norm(axis)
        worst = max(worst, r - np.sqrt(max(r * r - 0.25 * gap * gap, 0.0)))
    for k in range(model.num_spheres):  # no sphere outside every capsule of its link
        c, rs = model.sphere_center[k], model.sphere_radius[k]
        inside = [
            np.linalg.norm(
                c - (a + np.clip((c - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1) * (b - a))
            )
            + rs
            <= r + 1e-9
            for link, a, b, r in model.capsules
            if link == model.sphere_link[k]
        ]
        assert any(inside), model.sphere_names[k]
    logger.info("sphere set: worst coverage gap to the capsules %.2f mm", 1e3 * worst)
    assert worst < BAND


def _random_primitive_world(rng, count: int) -> World:
    """Obstacles in the arm's reach: centres 0.3-0.8 m from the base's axis, 0-1 m high."""
    obs = []
    for _ in range(count):
        rho, phi = rng.uniform(0.3, 0.8), rng.uniform(-np.pi, np.pi)
        c = (rho * np.cos(phi), rho * np.sin(phi), rng.uniform(0.0, 1.0))
        kind = rng.integers(3)
        if kind == 0:
            obs.append(Sphere(c, float(rng.uniform(0.04, 0.15))))
        elif kind == 1:
            obs.append(Box(c, tuple(rng.uniform(0.04, 0.3, 3)), tuple(_random_quat(rng))))
        else:
            obs.append(
                Capsule(c, float(rng.uniform(0.03, 0.1)), float(rng.uniform(0.05, 0.3)),
                        tuple(_random_quat(rng)))
            )  # fmt: skip
    return World(tuple(obs))


def _agreement(worlds: list[World], configs_per_world: int, rng) -> dict:
    """Warp sphere-set verdict (some clearance < 0) vs FCL's capsule verdict."""
    model = load_panda()
    fk = SphereFK(model, dtype=torch.float64)
    radii = torch.as_tensor(model.sphere_radius)
    qs = rng.uniform(model.q_min, model.q_max, size=(len(worlds), configs_per_world, 7))
    centers = fk(torch.as_tensor(qs)).float()  # (W, Q, K, 3)
    _, clear = sphere_collision(centers, radii, pack_worlds(worlds), activation=0.0)
    warp_hit = (clear < 0).numpy().reshape(-1)
    fcl_hit, fcl_d = [], []
    for w, world in enumerate(worlds):
        c, d = FclChecker(world, model).check_many(qs[w])
        fcl_hit.append(c)
        fcl_d.append(d)
    fcl_hit, fcl_d = np.concatenate(fcl_hit), np.concatenate(fcl_d)
    outside = np.abs(fcl_d) >= BAND
    agree = warp_hit[outside] == fcl_hit[outside]
    return {
        "cases": int(outside.sum()),
        "in_band": int((~outside).sum()),
        "agreement": float(agree.mean()),
        "collisions": float(fcl_hit[outside].mean()),
        "missed": int((fcl_hit[outside] & ~warp_hit[outside]).sum()),
        "false_alarms": int((~fcl_hit[outside] & warp_hit[outside]).sum()),
        "all_cases_agreement": float((warp_hit == fcl_hit).mean()),
    }


def test_warp_sphere_verdict_agrees_with_fcl_capsules_primitives():
    rng = np.random.default_rng(6)
    worlds = [_random_primitive_world(rng, 6) for _ in range(12)]
    stats = _agreement(worlds, 250, rng)
    logger.info("primitives: %s", stats)
    assert stats["cases"] >= 2500
    assert 0.1 < stats["collisions"] < 0.9  # both verdicts are well represented
    assert stats["agreement"] >= 0.999, stats


def test_warp_sphere_verdict_agrees_with_fcl_capsules_meshes(mesh_files):
    rng = np.random.default_rng(7)
    worlds = []
    for _ in range(3):
        obs = []
        for name in ("box", "ico"):
            rho, phi = rng.uniform(0.3, 0.6), rng.uniform(-np.pi, np.pi)
            center = [rho * np.cos(phi), rho * np.sin(phi), rng.uniform(0.2, 0.8)]
            spec = {"type": "mesh", "path": mesh_files[name], "center": center}
            obs.append(obstacle_from_spec({**spec, "quat": _random_quat(rng), "scale": 1.5}))
        worlds.append(World(tuple(obs)))
    stats = _agreement(worlds, 150, rng)
    logger.info("meshes: %s", stats)
    assert stats["cases"] >= 400
    assert stats["collisions"] > 0.1
    assert stats["agreement"] >= 0.999, stats


def test_fcl_path_check_stops_at_a_collision():
    model = load_panda()
    world = World.from_specs([{"type": "sphere", "center": [0.5, 0.0, 0.5], "radius": 0.1}])
    checker = FclChecker(world, model)
    rng = np.random.default_rng(8)
    qs = rng.uniform(model.q_min, model.q_max, size=(60, 7))
    hits, _ = checker.check_many(qs)
    assert checker.path_collides(qs) == bool(hits.any())
    assert not checker.path_collides(qs[~hits])


def test_fcl_path_check_agrees_with_the_pairwise_verdicts_on_every_primitive(mesh_files):
    """The broad-phase path check gives each configuration the pairwise checker's verdict,
    for spheres, boxes, capsules and meshes together."""
    model = load_panda()
    world = World.from_specs(
        [
            {"type": "sphere", "center": [0.45, 0.0, 0.5], "radius": 0.12},
            {
                "type": "box",
                "center": [0, 0.45, 0.4],
                "extents": [0.2, 0.1, 0.3],
                "quat": [1, 0, 0, 0],
            },
            {"type": "capsule", "center": [0, -0.45, 0.4], "radius": 0.05, "length": 0.3},
            {"type": "mesh", "path": mesh_files["ico"], "center": [-0.45, 0, 0.5]},
        ]
    )
    checker = FclChecker(world, model)
    qs = np.random.default_rng(11).uniform(model.q_min, model.q_max, size=(300, 7))
    hits, _ = checker.check_many(qs)
    assert 20 < hits.sum() < 280  # both verdicts occur
    assert [checker.path_collides(q[None]) for q in qs] == hits.tolist()


# -- random worlds ---------------------------------------------------------------------------------
def test_sphere_world_sampling_follows_its_distribution_and_seed():
    cfg = SphereWorldConfig()
    draws = [sample_sphere_world(cfg, torch.Generator().manual_seed(s)) for s in range(400)]
    centers = np.array([o.center for w in draws for o in w.obstacles])
    radii = np.array([o.radius for w in draws for o in w.obstacles])
    assert all(len(w) == cfg.count for w in draws)
    lo, hi = np.array(cfg.center_low), np.array(cfg.center_high)
    assert np.all(centers >= lo) and np.all(centers <= hi)
    assert np.all(radii >= cfg.radius_low) and np.all(radii <= cfg.radius_high)
    for a in range(3):
        assert kstest((centers[:, a] - lo[a]) / (hi[a] - lo[a]), "uniform").pvalue > 1e-3
    span = cfg.radius_high - cfg.radius_low
    assert kstest((radii - cfg.radius_low) / span, "uniform").pvalue > 1e-3
    same = sample_sphere_world(cfg, torch.Generator().manual_seed(3))
    assert same == draws[3]
    assert draws[3] != draws[4]
    assert len(sample_sphere_world(cfg, torch.Generator().manual_seed(3), count=3)) == 3
    with pytest.raises(ConfigError, match="radius_low"):
        SphereWorldConfig(radius_low=0.2, radius_high=0.1)


# -- CUDA (device machine) ---------------------------------------------------------------------------
@pytest.mark.gpu
def test_cuda_collision_kernels_match_cpu_and_fcl(mesh_files):
    """The Warp SDF and both sphere-collision kernels on CUDA against the same kernels on
    CPU (float32 agreement), and the CUDA verdict against FCL outside the 1 cm band."""
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device")
    _device_matches_cpu_and_fcl(torch.device("cuda"), mesh_files)


def _device_matches_cpu_and_fcl(cuda: torch.device, mesh_files) -> None:
    rng = np.random.default_rng(8)
    worlds = [_random_primitive_world(rng, 6) for _ in range(8)]
    mesh = {"type": "mesh", "path": mesh_files["ico"], "center": [0.4, 0.2, 0.5], "scale": 1.5}
    worlds.append(World((obstacle_from_spec(mesh), Sphere((-0.3, 0.4, 0.4), 0.1))))
    pack = pack_worlds(worlds)
    pack_cuda = pack.to(cuda)
    model = load_panda()
    radii = torch.as_tensor(model.sphere_radius)
    qs = rng.uniform(model.q_min, model.q_max, size=(len(worlds), 200, 7))
    centers = SphereFK(model, dtype=torch.float64)(torch.as_tensor(qs)).float()  # (W, Q, K, 3)

    points = centers.reshape(len(worlds), -1, 3)
    torch.testing.assert_close(
        world_sdf(points.to(cuda), pack_cuda).cpu(), world_sdf(points, pack), atol=1e-5, rtol=0
    )
    for reduce in ("sum", "max"):
        cpu_cost, cpu_clear = sphere_collision(centers, radii, pack, 0.05, 5.0, reduce)
        gpu_cost, gpu_clear = sphere_collision(
            centers.to(cuda), radii, pack_cuda, 0.05, 5.0, reduce
        )
        torch.testing.assert_close(gpu_cost.cpu(), cpu_cost, atol=1e-4, rtol=1e-5)
        torch.testing.assert_close(gpu_clear.cpu(), cpu_clear, atol=1e-5, rtol=0)

    # the fused kernel (forward kinematics inside) on CUDA
    states = torch.cat(
        [torch.as_tensor(qs), torch.zeros(*qs.shape[:2], 15, dtype=torch.float64)], -1
    )
    states = states[:, :, None].expand(-1, -1, 2, -1).float()  # (W, Q, 2, S): two steps each
    cost = SphereCollisionCost(SphereCollisionConfig())
    torch.testing.assert_close(
        cost.running(states.to(cuda), None, pack_cuda).cpu(),
        cost.running(states, None, pack),
        atol=1e-3,
        rtol=1e-5,
    )

    # the CUDA verdict against FCL
    _, clear = sphere_collision(centers.to(cuda), radii, pack_cuda, activation=0.0)
    warp_hit = (clear < 0).cpu().numpy().reshape(-1)
    fcl = [FclChecker(world, model).check_many(qs[w]) for w, world in enumerate(worlds)]
    fcl_hit = np.concatenate([c for c, _ in fcl])
    outside = np.abs(np.concatenate([d for _, d in fcl])) >= BAND
    assert outside.sum() >= 1500 and 0.1 < fcl_hit[outside].mean() < 0.9
    assert (warp_hit[outside] == fcl_hit[outside]).mean() >= 0.999
