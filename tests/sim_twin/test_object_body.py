"""An object's body keeps every convex part, however many (PyBullet's shape arrays stop at 16)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from sim_twin.object_body import ObjectBodyFactory, capped_hull_vertices, hull_shrink_m

N_PARTS = 20
PITCH_M = 0.05
HALF_M = 0.01


@dataclass
class RowOfCubes:
    """Twenty 20 mm cubes in a row along x, 50 mm apart: an object with more than 16 parts."""

    name: str = "row_of_cubes"
    mass_kg: float = 0.2
    friction: float = 0.8
    center_of_mass_m: tuple[float, float, float] = ((N_PARTS - 1) * PITCH_M / 2, 0.0, 0.0)

    def __post_init__(self) -> None:
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        self.convex_parts = tuple(
            corners * HALF_M + [i * PITCH_M, 0.0, 0.0] for i in range(N_PARTS)
        )
        self.inertia_kg_m2 = np.diag([1e-5, 1e-3, 1e-3])


def test_every_part_collides_even_beyond_the_sixteenth():
    factory = ObjectBodyFactory(RowOfCubes())
    client = p.connect(p.DIRECT)
    try:
        body = factory.create(client)
        assert len(p.getCollisionShapeData(body, -1, physicsClientId=client)) == N_PARTS
        # A ball of 5 mm radius 20 mm above each cube's centre is 5 mm from the body (the
        # cube's top face at 10 mm, the ball's bottom at 15 mm), and one above the gap between
        # two cubes is farther.
        ball = p.createCollisionShape(p.GEOM_SPHERE, radius=0.005, physicsClientId=client)
        distances_m = []
        for x in [i * PITCH_M for i in range(N_PARTS)] + [PITCH_M / 2]:
            probe = p.createMultiBody(0, ball, basePosition=[x, 0, 0.02], physicsClientId=client)
            points = p.getClosestPoints(body, probe, 0.05, physicsClientId=client)
            distances_m.append(min((pt[8] for pt in points), default=np.inf))
            p.removeBody(probe, physicsClientId=client)
    finally:
        p.disconnect(client)
        factory.close()
    for i, distance_m in enumerate(distances_m[:N_PARTS]):
        assert abs(distance_m - 0.005) < 5e-4, f"cube {i} is missing from the body"
    assert distances_m[-1] > 0.007


def test_the_collision_surface_is_the_mesh_surface():
    """No collision margin: PyBullet's default 1 mm made every object 1 mm fatter than its mesh,
    so it started 1 mm deep in the trial's support and hand links met it 1 mm early."""
    factory = ObjectBodyFactory(RowOfCubes())
    client = p.connect(p.DIRECT)
    try:
        body = factory.create(client)  # cube bottoms at z = -10 mm
        floor = p.createMultiBody(
            0,
            p.createCollisionShape(p.GEOM_BOX, halfExtents=[2, 2, 0.01], physicsClientId=client),
            basePosition=[0, 0, -HALF_M - 0.01],
            physicsClientId=client,
        )
        gaps_m = [pt[8] for pt in p.getClosestPoints(body, floor, 0.01, physicsClientId=client)]
        capsule = p.createCollisionShape(
            p.GEOM_CAPSULE, radius=0.0085, height=0.02, physicsClientId=client
        )
        # A finger capsule (radius 8.5 mm, axis along z) whose lower end is 3 mm above a top face.
        tip = p.createMultiBody(
            0, capsule, basePosition=[0, 0, HALF_M + 0.003 + 0.0185], physicsClientId=client
        )
        tip_gap_m = min(pt[8] for pt in p.getClosestPoints(body, tip, 0.01, physicsClientId=client))
    finally:
        p.disconnect(client)
        factory.close()
    assert gaps_m and max(abs(g) for g in gaps_m) < 1e-4  # resting on it, not sunk into it
    assert abs(tip_gap_m - 0.003) < 1e-4


def test_a_vertex_cap_keeps_the_corners_of_a_box_and_drops_points_on_its_faces():
    """A 20 x 40 x 60 mm box given with 50 extra points on its faces: capped at 8 vertices,
    the hull is the box itself (its 8 corners), nothing lost; capped at 6, it lies inside."""
    rng = np.random.default_rng(3)
    half_m = np.array([0.01, 0.02, 0.03])
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    on_faces = rng.uniform(-1, 1, (50, 3))
    on_faces[np.arange(50), rng.integers(0, 3, 50)] = rng.choice([-1.0, 1.0], 50)
    points = np.vstack([on_faces, corners]) * half_m
    kept = capped_hull_vertices(points, 8)
    assert len(kept) == 8
    assert sorted(map(tuple, np.round(kept / half_m))) == sorted(map(tuple, corners))
    assert hull_shrink_m(points, kept) < 1e-12
    fewer = capped_hull_vertices(points, 6)
    assert len(fewer) == 6
    assert hull_shrink_m(points, fewer) > 0.005  # two corners cut off: mm, not nothing
    assert capped_hull_vertices(points[:5], 8).shape == (5, 3)  # fewer than the cap: as given


def test_a_capped_body_has_at_most_the_cap_of_vertices_per_part():
    """The body PyBullet builds from a capped factory's file has no part above the cap."""
    rng = np.random.default_rng(4)
    ball = rng.normal(size=(300, 3))
    ball = 0.03 * ball / np.linalg.norm(ball, axis=1, keepdims=True)  # 300 points on a sphere

    @dataclass
    class Ball(RowOfCubes):
        name: str = "ball"

        def __post_init__(self) -> None:
            self.convex_parts = (ball,)
            self.inertia_kg_m2 = np.eye(3) * 1e-5

    full = ObjectBodyFactory(Ball())
    capped = ObjectBodyFactory(Ball(), hull_vertex_cap=24)
    try:
        counts = {}
        for name, factory in (("full", full), ("capped", capped)):
            with open(factory.parts_file, encoding="utf-8") as f:
                counts[name] = sum(1 for line in f if line.startswith("v "))
    finally:
        full.close()
        capped.close()
    assert counts["full"] == 300
    assert counts["capped"] == 24
