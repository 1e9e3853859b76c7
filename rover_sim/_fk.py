"""Compiled forward kinematics of the joints that carry the wheels (for :mod:`rover_sim.contact`).

Reading ``data.oMi[j].homogeneous`` for six wheels costs more (≈ 3.5 µs of Python objects, and
≈ 1.7 µs to stack them) than the whole compiled contact kernel, so the kernel recomputes the
placements it needs from ``q`` along the kinematic chain (≈ 0.3 µs for the rocker–bogie's 15
joints), with the constants Pinocchio holds (``jointPlacements``, ``parents``, joint types and
axes), read once here.

For joint j with parent p(j), constant placement ``ᵖM_j = (R_j, p_j)`` and joint motion
``M_j(q) = (R_q, p_q)``, as Pinocchio's ``forwardKinematics``:

    ᵒM_j = ᵒM_p(j) · ᵖM_j · M_j(q),   ᵒM_0 = identity (the universe)
    R = R_o R_j R_q,                  p = R_o (R_j p_q + p_j) + p_o

Joint motions (``q_j``: the joint's slice of q; a the joint axis, unit, in the joint frame):

- free flyer: ``p_q = q_j[0:3]``, ``R_q = R(x, y, z, w = q_j[3:7])`` with Eigen's
  ``toRotationMatrix`` formula (no normalisation, like Pinocchio);
- revolute: ``R_q = Rot(a, cos q_j, sin q_j)``, ``p_q = 0``;
- unbounded revolute (URDF ``continuous``), ``q_j = (cos θ, sin θ)``: ``R_q = Rot(a, q_j[0], q_j[1])``
  (not normalised, like Pinocchio);
- prismatic: ``R_q = I``, ``p_q = q_j a``;
- planar, ``q_j = (x, y, cos θ, sin θ)``: ``p_q = (x, y, 0)``, ``R_q = Rot(e_z, cos θ, sin θ)``;

with ``Rot(a, c, s) = c I + s [a]× + (1 − c) a aᵀ``; an axis along e_k is applied as the 2 × 2
rotation of the other two columns (exact zeros and ones, fewer operations).  Any other joint type
raises :class:`UnsupportedJoint` (the caller then uses Pinocchio's placements).
"""
from __future__ import annotations

import math

import numpy as np

from contact_laws._jit import njit

# joint kinds (column K_KIND of the integer table)
FREE_FLYER, REVOLUTE, REVOLUTE_UNBOUNDED, PRISMATIC, PLANAR = 0, 1, 2, 3, 4
_KINDS = {
    "JointModelFreeFlyer": FREE_FLYER,
    "JointModelRX": REVOLUTE, "JointModelRY": REVOLUTE, "JointModelRZ": REVOLUTE,
    "JointModelRevoluteUnaligned": REVOLUTE,
    "JointModelRUBX": REVOLUTE_UNBOUNDED, "JointModelRUBY": REVOLUTE_UNBOUNDED,
    "JointModelRUBZ": REVOLUTE_UNBOUNDED, "JointModelRevoluteUnboundedUnaligned": REVOLUTE_UNBOUNDED,
    "JointModelPX": PRISMATIC, "JointModelPY": PRISMATIC, "JointModelPZ": PRISMATIC,
    "JointModelPrismaticUnaligned": PRISMATIC,
    "JointModelPlanar": PLANAR,
}

# integer table, one row per chain joint
K_KIND, K_PARENT, K_IQ, K_IV, K_AXIS, K_ROT_ID = 0, 1, 2, 3, 4, 5
N_INT = 6
# float table, one row per chain joint: R_j row-major, p_j, axis a
F_R, F_P, F_A = 0, 9, 12
N_FLOAT = 15
GENERAL_AXIS = 3  # K_AXIS value of an axis along no basis vector


class UnsupportedJoint(ValueError):
    """A joint type the compiled forward kinematics does not implement."""


class KinematicChain:
    """Constant tables of the joints that support ``joint_ids`` (themselves included).

    ``ci`` (n, N_INT) int64 and ``cf`` (n, N_FLOAT) float64 hold one row per chain joint in
    Pinocchio's order (parents first); ``slot[k]`` is the row of ``joint_ids[k]``."""

    def __init__(self, pin_model, joint_ids):
        pm = pin_model
        needed = sorted({j for jid in joint_ids for j in pm.supports[jid] if j > 0})
        row = {j: k for k, j in enumerate(needed)}
        ci = np.zeros((len(needed), N_INT), dtype=np.int64)
        cf = np.zeros((len(needed), N_FLOAT))
        for k, j in enumerate(needed):
            jm = pm.joints[j]
            kind = _KINDS.get(jm.shortname())
            if kind is None:
                raise UnsupportedJoint(
                    f"joint '{pm.names[j]}' is a {jm.shortname()}: the compiled wheel kinematics "
                    f"handle {', '.join(sorted(_KINDS))}")
            parent = pm.parents[j]
            M = pm.jointPlacements[j]
            axis = _axis(jm, kind)
            k_axis = GENERAL_AXIS
            for e in range(3):
                if axis[e] == 1.0 and axis[(e + 1) % 3] == 0.0 and axis[(e + 2) % 3] == 0.0:
                    k_axis = e
            ci[k] = (kind, row[parent] if parent > 0 else -1, jm.idx_q, jm.idx_v, k_axis,
                     int(np.array_equal(M.rotation, np.eye(3))))
            cf[k, F_R:F_R + 9] = M.rotation.ravel()
            cf[k, F_P:F_P + 3] = M.translation
            cf[k, F_A:F_A + 3] = axis
        self.ci, self.cf = ci, cf
        self.slot = np.array([row[j] for j in joint_ids], dtype=np.int64)
        for a in (self.ci, self.cf, self.slot):
            a.flags.writeable = False

    def all_placements(self, q: np.ndarray) -> np.ndarray:
        """``[R | p]`` (n, 3, 4): world rotation and origin of every chain joint at q."""
        M = np.empty((self.ci.shape[0], 3, 4))
        fk_placements(np.ascontiguousarray(q, dtype=float), self.ci, self.cf, M)
        return M

    def placements(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (k, 3, 3) and origins (k, 3) of the ``joint_ids`` at q."""
        M = self.all_placements(q)[self.slot]
        return M[:, :, :3], M[:, :, 3]


def _axis(jm, kind: int) -> np.ndarray:
    """The joint axis in the joint frame, from Pinocchio's constant motion subspace S = [v; ω]."""
    if kind in (FREE_FLYER, PLANAR):
        return np.array([0.0, 0.0, 1.0])
    jd = jm.createData()
    q = np.zeros(jm.nq)
    if kind == REVOLUTE_UNBOUNDED:
        q[0] = 1.0
    jm.calc(jd, q)
    S = np.asarray(jd.S).ravel()
    return np.array(S[3:6] if kind != PRISMATIC else S[0:3], dtype=float)


@njit(inline=True)
def _mul33(A, B):
    """A B for 3 × 3 matrices as row-major 9-tuples."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6], A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
            A[3] * B[0] + A[4] * B[3] + A[5] * B[6], A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
            A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6], A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


@njit(inline=True)
def _rot(A, k_axis, ax, ay, az, c, s):
    """A · Rot(a, c, s), A a row-major 9-tuple; ``k_axis`` < 3: a = e_k, only the two other
    columns change (column i1 → c A_i1 + s A_i2, column i2 → c A_i2 − s A_i1)."""
    if k_axis == 0:
        return (A[0], c * A[1] + s * A[2], c * A[2] - s * A[1],
                A[3], c * A[4] + s * A[5], c * A[5] - s * A[4],
                A[6], c * A[7] + s * A[8], c * A[8] - s * A[7])
    if k_axis == 1:
        return (c * A[0] - s * A[2], A[1], c * A[2] + s * A[0],
                c * A[3] - s * A[5], A[4], c * A[5] + s * A[3],
                c * A[6] - s * A[8], A[7], c * A[8] + s * A[6])
    if k_axis == 2:
        return (c * A[0] + s * A[1], c * A[1] - s * A[0], A[2],
                c * A[3] + s * A[4], c * A[4] - s * A[3], A[5],
                c * A[6] + s * A[7], c * A[7] - s * A[6], A[8])
    c1 = 1.0 - c
    return _mul33(A, (c + ax * ax * c1, ax * ay * c1 - az * s, ax * az * c1 + ay * s,
                      ax * ay * c1 + az * s, c + ay * ay * c1, ay * az * c1 - ax * s,
                      ax * az * c1 - ay * s, ay * az * c1 + ax * s, c + az * az * c1))


@njit(inline=True)
def _quat(x, y, z, w):
    """R(x, y, z, w) as Eigen's ``toRotationMatrix`` (not normalised), a row-major 9-tuple."""
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    return (1.0 - (tyy + tzz), txy - twz, txz + twy,
            txy + twz, 1.0 - (txx + tzz), tyz - twx,
            txz - twy, tyz + twx, 1.0 - (txx + tyy))


@njit
def fk_placements(q, ci, cf, M_out):
    """World placements of every chain joint at q: ``M_out[k] = [R | p]`` (n, 3, 4).

    Mirrors Pinocchio's ``forwardKinematics`` (module docstring) for the joints in ``ci``.
    Scalars and tuples only: an array view inside the loop costs a reference count update."""
    for k in range(ci.shape[0]):
        kind, parent, iq = ci[k, K_KIND], ci[k, K_PARENT], ci[k, K_IQ]
        Rj = (cf[k, F_R], cf[k, F_R + 1], cf[k, F_R + 2], cf[k, F_R + 3], cf[k, F_R + 4],
              cf[k, F_R + 5], cf[k, F_R + 6], cf[k, F_R + 7], cf[k, F_R + 8])
        if parent < 0:
            P = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
            A = Rj
        else:
            P = (M_out[parent, 0, 0], M_out[parent, 0, 1], M_out[parent, 0, 2],
                 M_out[parent, 1, 0], M_out[parent, 1, 1], M_out[parent, 1, 2],
                 M_out[parent, 2, 0], M_out[parent, 2, 1], M_out[parent, 2, 2])
            A = P if ci[k, K_ROT_ID] else _mul33(P, Rj)     # R_o R_j
        ax, ay, az = cf[k, F_A], cf[k, F_A + 1], cf[k, F_A + 2]
        pq0 = pq1 = pq2 = 0.0                                # p_q, m
        if kind == FREE_FLYER:
            pq0, pq1, pq2 = q[iq], q[iq + 1], q[iq + 2]
            R = _mul33(A, _quat(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]))
        elif kind == REVOLUTE:
            R = _rot(A, ci[k, K_AXIS], ax, ay, az, math.cos(q[iq]), math.sin(q[iq]))
        elif kind == REVOLUTE_UNBOUNDED:
            R = _rot(A, ci[k, K_AXIS], ax, ay, az, q[iq], q[iq + 1])
        elif kind == PRISMATIC:
            pq0, pq1, pq2 = q[iq] * ax, q[iq] * ay, q[iq] * az
            R = A
        else:  # PLANAR
            pq0, pq1 = q[iq], q[iq + 1]
            R = _rot(A, 2, 0.0, 0.0, 1.0, q[iq + 2], q[iq + 3])
        # p_l = R_j p_q + p_j, then p = R_o p_l + p_o
        l0 = (Rj[0] * pq0 + Rj[1] * pq1 + Rj[2] * pq2) + cf[k, F_P]
        l1 = (Rj[3] * pq0 + Rj[4] * pq1 + Rj[5] * pq2) + cf[k, F_P + 1]
        l2 = (Rj[6] * pq0 + Rj[7] * pq1 + Rj[8] * pq2) + cf[k, F_P + 2]
        if parent >= 0:
            l0, l1, l2 = ((P[0] * l0 + P[1] * l1 + P[2] * l2) + M_out[parent, 0, 3],
                          (P[3] * l0 + P[4] * l1 + P[5] * l2) + M_out[parent, 1, 3],
                          (P[6] * l0 + P[7] * l1 + P[8] * l2) + M_out[parent, 2, 3])
        M_out[k, 0, 0], M_out[k, 0, 1], M_out[k, 0, 2], M_out[k, 0, 3] = R[0], R[1], R[2], l0
        M_out[k, 1, 0], M_out[k, 1, 1], M_out[k, 1, 2], M_out[k, 1, 3] = R[3], R[4], R[5], l1
        M_out[k, 2, 0], M_out[k, 2, 1], M_out[k, 2, 2], M_out[k, 2, 3] = R[6], R[7], R[8], l2
