"""An object's convex parts as one PyBullet body: shared by the grasp trial and the twin cell.

The parts are written once into one OBJ file, each hull its own ``o`` object (PyBullet reads
meshes from files and makes one convex hull per object of the file); every world that needs the
object then creates its body from it, with the object's mass, friction and inertia about its
centre of mass. One file rather than ``createCollisionShapeArray``: that call silently keeps only
the first 16 shapes of a body, and the presets have up to 45 parts (the cup's handle is among
parts 16 to 22). The hulls carry no collision margin, so the body's surface is the mesh's.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from typing import Protocol

import numpy as np
import pybullet as p
import trimesh
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

OBJECT_COLLISION_MARGIN_M = 0.0
"""Collision margin of the object's hulls. PyBullet gives mesh hulls 1 mm by default, which
inflates the object by 1 mm on every side: it started 1 mm deep in its support, and every hand
link met it 1 mm early (docs/twin.md, "Collision margin"). Zero makes the collision surface the
mesh's own."""


class ObjectLike(Protocol):
    """What a body needs of an object (``descriptions.objects.GraspObject`` provides it)."""

    name: str
    convex_parts: tuple[np.ndarray, ...]
    mass_kg: float
    friction: float
    center_of_mass_m: tuple[float, float, float]
    inertia_kg_m2: np.ndarray


def capped_hull_vertices(vertices: np.ndarray, cap: int) -> np.ndarray:
    """At most ``cap`` of a hull's vertices whose hull is closest to it (``cap`` >= 4).

    Quickhull stopped early: from a first tetrahedron of far-apart points, the vertex
    farthest outside the hull of those kept so far is added until ``cap`` are kept (of equally
    far ones, the farthest from the kept points' mean, so a box keeps its corners). The result
    lies inside the full hull; ``hull_shrink_m`` says by how much.
    """
    points = np.asarray(vertices, dtype=float)
    if len(points) <= cap:
        return points
    centre = points.mean(axis=0)
    keep = [int(np.linalg.norm(points - centre, axis=1).argmax())]
    keep.append(int(np.linalg.norm(points - points[keep[0]], axis=1).argmax()))
    axis = points[keep[1]] - points[keep[0]]
    axis /= np.linalg.norm(axis)
    off_line = points - points[keep[0]]
    off_line -= np.outer(off_line @ axis, axis)
    keep.append(int(np.linalg.norm(off_line, axis=1).argmax()))
    normal = np.cross(axis, points[keep[2]] - points[keep[0]])
    normal /= np.linalg.norm(normal)
    keep.append(int(np.abs((points - points[keep[0]]) @ normal).argmax()))
    tie_m = 1e-9 * float(np.ptp(points, axis=0).max())
    while len(keep) < cap:
        planes = ConvexHull(points[keep]).equations  # outward normal n, offset d: n.x + d
        outside = (points @ planes[:, :3].T + planes[:, 3]).max(axis=1)
        outside[keep] = -np.inf
        if outside.max() <= tie_m:
            break
        near_best = np.flatnonzero(outside >= outside.max() - tie_m)
        spread = np.linalg.norm(points[near_best] - points[keep].mean(axis=0), axis=1)
        keep.append(int(near_best[spread.argmax()]))
    return points[keep]


def hull_shrink_m(vertices: np.ndarray, kept: np.ndarray) -> float:
    """How far the hull of ``kept`` lies inside the hull of ``vertices`` at most (m)."""
    points = np.asarray(vertices, dtype=float)
    planes = ConvexHull(np.asarray(kept, dtype=float)).equations
    return float(max(0.0, (points @ planes[:, :3].T + planes[:, 3]).max()))


def write_parts_obj(
    parts: Sequence[np.ndarray], path: str, hull_vertex_cap: int | None = None
) -> None:
    """Writes the convex hull of every part (vertices in m) as its own object of one OBJ file.

    ``hull_vertex_cap``: each hull keeps at most that many of its vertices
    (``capped_hull_vertices``); None keeps them all.
    """
    lines: list[str] = []
    first_vertex = 1
    for i, vertices in enumerate(parts):
        hull = trimesh.convex.convex_hull(np.asarray(vertices, dtype=float))
        if hull_vertex_cap is not None and len(hull.vertices) > hull_vertex_cap:
            hull = trimesh.convex.convex_hull(capped_hull_vertices(hull.vertices, hull_vertex_cap))
        lines.append(f"o part{i}")
        lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in hull.vertices.tolist()]
        lines += [
            f"f {a + first_vertex} {b + first_vertex} {c + first_vertex}"
            for a, b, c in hull.faces.tolist()
        ]
        first_vertex += len(hull.vertices)
    with open(path, "w", encoding="utf-8") as out:
        out.write("\n".join(lines) + "\n")


class ObjectBodyFactory:
    """Writes an object's convex parts once and creates its body in any PyBullet world."""

    def __init__(self, obj: ObjectLike, hull_vertex_cap: int | None = None) -> None:
        """``hull_vertex_cap``: at most that many vertices per hull (None: all of them)."""
        if not obj.convex_parts:
            raise ValueError(f"object {obj.name!r} has no convex parts for the dynamics")
        self.obj = obj
        self._folder = tempfile.TemporaryDirectory(prefix="softhand-object-")
        self.parts_file = os.path.join(self._folder.name, "parts.obj")
        write_parts_obj(obj.convex_parts, self.parts_file, hull_vertex_cap)
        self.n_parts = len(obj.convex_parts)
        inertia = np.asarray(obj.inertia_kg_m2, dtype=float)
        principal, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
        if np.linalg.det(axes) < 0:
            axes[:, 0] = -axes[:, 0]
        self.principal_inertia = np.maximum(principal, 1e-9)
        self.inertia_quat = Rotation.from_matrix(axes).as_quat()
        self.min_z_m = min(float(np.asarray(v)[:, 2].min()) for v in obj.convex_parts)

    def create(
        self,
        client: int,
        position: Sequence[float] = (0.0, 0.0, 0.0),
        orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    ) -> int:
        """The object's body with its frame O at ``position``/``orientation`` (xyzw)."""
        shape = p.createCollisionShape(
            p.GEOM_MESH, fileName=self.parts_file, physicsClientId=client
        )
        body = p.createMultiBody(
            baseMass=self.obj.mass_kg,
            baseCollisionShapeIndex=shape,
            basePosition=list(position),
            baseOrientation=list(orientation),
            baseInertialFramePosition=list(self.obj.center_of_mass_m),
            baseInertialFrameOrientation=list(self.inertia_quat),
            physicsClientId=client,
        )
        p.changeDynamics(
            body,
            -1,
            lateralFriction=self.obj.friction,
            localInertiaDiagonal=list(self.principal_inertia),
            linearDamping=0.0,
            angularDamping=0.0,
            restitution=0.0,
            collisionMargin=OBJECT_COLLISION_MARGIN_M,
            physicsClientId=client,
        )
        return body

    def close(self) -> None:
        self._folder.cleanup()
