"""Wheel slip kinematics shared by the contact module and the laws (DESIGN §3).

Wong's slip ratio, with ``V = r ω`` the circumferential speed and ``v`` the forward speed of the
wheel centre:

    driving (|rω| ≥ |v|):  s = (rω − v) / (rω)          skid (|rω| < |v|):  s = (rω − v) / v

i.e. ``s = (rω − v) / D`` with ``D`` the larger of the two in magnitude, signed, so that a locked
wheel dragged forwards or backwards gives s = −1 and a wheel spinning in place gives s = +1.  At
standstill both branches are 0/0 (seed 001 notes the resulting force discontinuity); we regularise
the denominator, ``s = (rω − v) D / (D² + ε²)``, which is continuous everywhere away from the
(inherent) sign-reversal branch and tends to 0 at rest.  ``s`` is clipped to [−1, 1].

Slip angle (Ishigami 2007): ``β = atan2(v_l, |v_t|)``, with the same ε regularising ``|v_t|``.
"""
from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from .numerics import SLIP_EPS  # m/s, speed below which the slip ratio is blended to 0


@njit(inline=True)
def slip_ratio_1(v, r_omega, eps):
    """The slip ratio of one wheel (the one implementation: the contact kernel calls it)."""
    D = r_omega if abs(r_omega) >= abs(v) else v
    s = (r_omega - v) * D / (D * D + eps * eps)
    if s > 1.0:
        return 1.0
    if s < -1.0:
        return -1.0
    return s  # NaN stays NaN


@njit(inline=True)
def slip_angle_1(v_t, v_l, eps):
    """The slip angle of one wheel, rad."""
    return math.atan2(v_l, math.sqrt(v_t * v_t + eps * eps))


@njit
def _slip_arrays(v, r_omega, v_l, eps, s, beta):
    for i in range(v.shape[0]):
        s[i] = slip_ratio_1(v[i], r_omega[i], eps)
        beta[i] = slip_angle_1(v[i], v_l[i], eps)


def _both(v, r_omega, v_l, eps):
    shape = np.broadcast_shapes(np.shape(v), np.shape(r_omega), np.shape(v_l))
    flat = [np.array(np.broadcast_to(np.asarray(a, dtype=float), shape)).ravel()
            for a in (v, r_omega, v_l)]
    s, beta = np.empty(flat[0].size), np.empty(flat[0].size)
    _slip_arrays(*flat, float(eps), s, beta)
    return s.reshape(shape), beta.reshape(shape)


def slip_ratio(v, r_omega, eps: float = SLIP_EPS) -> np.ndarray:
    """Wong's slip ratio (module docstring) for arrays: :func:`slip_ratio_1` element-wise."""
    return _both(v, r_omega, 0.0, eps)[0]


def slip_angle(v_t, v_l, eps: float = SLIP_EPS) -> np.ndarray:
    """The slip angle (module docstring) for arrays: :func:`slip_angle_1` element-wise."""
    return _both(v_t, 0.0, v_l, eps)[1]
