"""Initial placement on the terrain; :func:`simulate` is :func:`rover_sim.run.simulate` (the one
run loop lives in :mod:`rover_sim.run`)."""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from .model import RoverModel
from .run import Trace, simulate  # noqa: F401  (the names scripts import from here)
from .terrain import Terrain


def place_on_terrain(model: RoverModel, terrain: Terrain, x: float = 0.0, y: float = 0.0,
                     yaw: float = 0.0, q_joints: dict[str, float] | None = None,
                     sink: float = 0.0) -> np.ndarray:
    """A configuration with the base at (x, y), heading ``yaw`` rad, pitched and rolled to the
    terrain's normal at (x, y), and lowered until the lowest wheel is ``sink`` m into the surface.
    Fixed-base models only get their joint values."""
    q = model.neutral()
    for name, val in (q_joints or {}).items():
        q[model.iq(name)] = val
    if not model.floating:
        return q
    n = terrain.normal(np.array([x]), np.array([y]))[0]
    heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    ex = heading - (heading @ n) * n
    ex /= np.linalg.norm(ex)
    ey = np.cross(n, ex)
    R = np.stack([ex, ey, n], axis=1)
    q[3:7] = pin.Quaternion(R).coeffs()
    q[0:3] = [x, y, 0.0]
    lowest = np.inf
    for w, p_O in zip(model.wheels, model.wheel_centres(q)[0]):
        n_w = terrain.normal(np.array([p_O[0]]), np.array([p_O[1]]))[0]
        gap = (p_O - w.radius * n_w)[2] - float(terrain.height(np.array([p_O[0]]), np.array([p_O[1]]))[0])
        lowest = min(lowest, gap)
    q[2] = -lowest - sink
    return q
