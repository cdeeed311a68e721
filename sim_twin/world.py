"""A headless PyBullet world with the settings every twin run shares."""

from __future__ import annotations

import pybullet as p

GRAVITY_MPS2 = 9.81


def new_world(time_step_s: float, gravity: bool = True, solver_iterations: int = 50) -> int:
    """Connect a fresh DIRECT (no GUI) PyBullet client; returns its client id.

    One client per worker process: PyBullet DIRECT is single-threaded and deterministic, so
    the same inputs give bit-identical results.
    """
    client = p.connect(p.DIRECT)
    p.setTimeStep(time_step_s, physicsClientId=client)
    p.setGravity(0.0, 0.0, -GRAVITY_MPS2 if gravity else 0.0, physicsClientId=client)
    p.setPhysicsEngineParameter(deterministicOverlappingPairs=1,
                                numSolverIterations=solver_iterations, physicsClientId=client)
    return client


def close_world(client: int) -> None:
    """Disconnect a client made by ``new_world`` (idempotent)."""
    if p.isConnected(physicsClientId=client):
        p.disconnect(physicsClientId=client)
