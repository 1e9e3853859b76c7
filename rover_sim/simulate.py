"""The run loop: step, check, record (Brax's "record first, render later").

:func:`simulate` advances a :class:`~rover_sim.integrator.Simulator` for a duration and returns
the trace channels of DESIGN §6 as arrays (``time, q, v, base_position, wheel_sinkage,
wheel_slip, wheel_slip_angle, wheel_force (t, l, n), wheel_torque``) plus the joint-row
multipliers and actuator efforts, sampled every ``record_every`` steps.  ``wheel_torque`` is
``r F_t − M_l`` of the applied wrench: the soil torque about the axle the motor has to supply.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pinocchio as pin

from .integrator import Simulator
from .model import RoverModel
from .terrain import Terrain


@dataclass
class Trace:
    channels: dict[str, np.ndarray]
    wheel_names: list[str]
    row_names: list[str]
    energy_J: float          # actuator work ∫ τ·v dt, positive part (energy drawn), J

    def __getitem__(self, key):
        return self.channels[key]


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


def simulate(sim: Simulator, q0: np.ndarray, v0: np.ndarray, duration: float,
             record_every: int = 10, progress: Callable[[int], None] | None = None,
             t0: float = 0.0) -> Trace:
    h = sim.h
    n_steps = int(round(duration / h))
    n_rec = n_steps // record_every + 1
    nw, nq, nv = sim.nw, sim.model.nq, sim.model.nv
    ch = {
        "time": np.empty(n_rec), "q": np.empty((n_rec, nq)), "v": np.empty((n_rec, nv)),
        "base_position": np.empty((n_rec, 3)), "wheel_sinkage": np.empty((n_rec, nw)),
        "wheel_slip": np.empty((n_rec, nw)), "wheel_slip_angle": np.empty((n_rec, nw)),
        "wheel_force": np.empty((n_rec, nw, 3)), "wheel_torque": np.empty((n_rec, nw)),
        "wheel_in_contact": np.empty((n_rec, nw), dtype=bool),
        "wheel_frame": np.empty((n_rec, nw, 3, 3)), "wheel_contact_point": np.empty((n_rec, nw, 3)),
        "joint_effort": np.empty((n_rec, nv)),
        "row_force": np.empty((n_rec, len(sim._row_names))),
    }
    r = sim.contact.r
    q, v, state, t = q0.copy(), v0.copy(), sim.initial_state(), t0
    energy = 0.0
    i_rec = 0
    for k in range(n_steps + 1):
        res = sim.step(q, v, t, state)
        sim.check(k, t, res.q, res.v, res.v_abs_max)
        if k % record_every == 0:
            cs, lam = res.contact, res.lam_applied
            ch["time"][i_rec] = t
            ch["q"][i_rec] = q
            ch["v"][i_rec] = v
            ch["base_position"][i_rec] = cs.W_p_O.mean(axis=0) if not sim.model.floating else q[:3]
            ch["wheel_sinkage"][i_rec] = cs.z
            ch["wheel_slip"][i_rec] = cs.slip
            ch["wheel_slip_angle"][i_rec] = cs.slip_angle
            ch["wheel_force"][i_rec] = lam[:, :3]
            ch["wheel_torque"][i_rec] = r * lam[:, 0] - lam[:, 4]
            ch["wheel_in_contact"][i_rec] = cs.in_contact
            ch["wheel_frame"][i_rec] = cs.W_R_C
            ch["wheel_contact_point"][i_rec] = cs.W_p_C
            ch["joint_effort"][i_rec] = res.tau
            ch["row_force"][i_rec] = res.lam_rows
            i_rec += 1
            if i_rec == n_rec:
                break
        power = res.power if res.power is not None else float(res.tau @ res.v)
        energy += h * max(power, 0.0)
        q, v, state, t = res.q, res.v, res.state, t0 + (k + 1) * h  # no accumulated round-off
        if progress is not None:
            progress(k)
    for key in ch:
        ch[key] = ch[key][:i_rec]
    return Trace(ch, [w.name for w in sim.model.wheels], list(sim._row_names), energy)
