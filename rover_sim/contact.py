"""Wheel–terrain contact geometry: contact frames, A_w, u_c, sinkage and slip (DESIGN §3).

For wheel i with centre ``O`` (world position ``W_p_O``), spin axis ``a`` (world) and radius r:

    n   = terrain normal at the point under O                      (Terrain.normal(x_O, y_O))
    t   = unit(a × n)          l = n × t                            contact frame C = (t, l, n)
    W_p_C = W_p_O − r n                                            the rim point "below" O
    z   = max(0, (S − W_p_C)·n),  S = (x_O, y_O, H(x_O, y_O))       sinkage below the tangent plane

The contact Jacobian maps v to the spatial velocity of the wheel body's material point at C, in
C's axes.  With ``J_O = [J_v; J_ω]`` the world-aligned Jacobian of O,

    v_C = J_v v + ω × (W_p_C − W_p_O)   ⇒   J_C = J_v − [W_p_C − W_p_O]× J_ω
    A_w = blockdiag(R_Cᵀ, R_Cᵀ) [J_C; J_ω]   (6 rows per wheel),     u_c = A_w v

``u_c = [v_t, v_l, v_n, ω_t, ω_l, ω_n]``; ``ω_l`` is the wheel's spin about its axle and the
forward speed of the centre is ``v_x = v_t + r ω_l``, so pure rolling is ``v_t = 0``.  The slip
ratio and slip angle follow :mod:`contact_laws.kinematics`.  A wrench ``lam_w`` at C in C's axes
enters the dynamics as ``A_wᵀ lam_w``.

One implementation: the compiled kernel :func:`_fill` (Numba; with ``ROVER_SIM_JIT=0`` the same
function runs interpreted) loops over wheels and Jacobian columns with scalars.  Given q it
computes the wheel placements itself (:mod:`rover_sim._fk`) rather than read ``data.oMi``.  The
oracles in ``tests/test_contact.py`` check it against finite differences of the contact point's
motion and against Pinocchio's own frame Jacobians and placements.
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass

import numpy as np

from contact_laws._jit import njit
from contact_laws.base import SCALARS
from contact_laws.kinematics import SLIP_EPS, slip_angle_1, slip_ratio_1
from contact_laws.numerics import AXLE_NORMAL_TOL, Q_MATCH_TOL

from ._fk import (F_A, K_IV, K_KIND, N_FLOAT, N_INT, PRISMATIC, REVOLUTE, REVOLUTE_UNBOUNDED,
                  KinematicChain, UnsupportedJoint, fk_placements)
from .model import RoverData, RoverModel
from .terrain import Terrain


@dataclass
class ContactState:
    """Per-wheel contact quantities at one (q, v).

    :func:`_data_from_raw` builds it with positional arguments: keep the field order in step."""

    W_p_O: np.ndarray      # (nw, 3) wheel centres, world, m
    W_p_C: np.ndarray      # (nw, 3) contact-frame origins, world, m
    W_R_C: np.ndarray      # (nw, 3, 3) columns t, l, n in world
    depth: np.ndarray      # (nw,) signed penetration of C below the surface along n, m (< 0: clear)
    z: np.ndarray          # (nw,) sinkage max(depth, 0), m
    in_contact: np.ndarray  # (nw,) bool
    A_w: np.ndarray        # (6 nw, nv)
    u_c: np.ndarray        # (nw, 6)
    omega: np.ndarray      # (nw,) rad/s about the axle
    v_x: np.ndarray        # (nw,) m/s centre velocity along t
    v_y: np.ndarray        # (nw,) along l
    v_z: np.ndarray        # (nw,) along n
    slip: np.ndarray       # (nw,)
    slip_angle: np.ndarray  # (nw,) rad
    z_r: np.ndarray        # (nw,) m, depth of the surface ahead below the undisturbed one (deformable)
    z_u: np.ndarray        # (nw,) m, deepest earlier loading of the soil ahead (deformable)

    def copy(self) -> ContactState:
        """A :class:`ContactState` with arrays of its own (to keep values past the next
        ``compute`` into a :class:`ContactData`)."""
        return ContactState(*(getattr(self, f).copy() for f in FIELDS))


FIELDS = tuple(f.name for f in dataclasses.fields(ContactState))


class ContactData(ContactState):
    """A :class:`ContactState` whose fields are views of one buffer, filled in place by
    ``WheelContact.compute(data, v, q, out=cd)`` (Pinocchio's ``Data``: made once with
    :meth:`WheelContact.create_data`, overwritten by every ``compute`` into it).

    The views are made once, not per step: making the 14 NumPy arrays costs more than computing
    their contents (≈ 1.9 µs as views of one buffer, against ≈ 1.25 µs of arithmetic;
    benchmarks/README §6).  Copy what must outlive the next ``compute``
    (:meth:`ContactState.copy`).  Pickling and ``copy.deepcopy`` keep the fields views of the
    (copied) buffer."""

    _raw = None      # uint8 buffer: the float fields (layout above _fill), then in_contact

    def __reduce__(self):
        return _data_from_raw, (self._raw.copy(), self.W_p_O.shape[0], self.A_w.shape[1])


def _data_from_raw(raw: np.ndarray, nw: int, nv: int) -> ContactData:
    """The :class:`ContactData` whose fields are views of ``raw`` (layout above :func:`_fill`)."""
    o_u, o_R, o_O, o_C, o_S, n = _offsets(nw, nv)
    out = raw[:8 * n].view(np.float64)
    sc = out[o_S:].reshape(len(_SCALARS), nw)
    depth, z, omega, v_x, v_y, v_z, slip, slip_angle, z_r, z_u = sc  # the order of _SCALARS
    cd = ContactData(out[o_O:o_C].reshape(nw, 3), out[o_C:o_S].reshape(nw, 3),
                     out[o_R:o_O].reshape(nw, 3, 3), depth, z,
                     raw[8 * n:8 * n + nw].view(np.bool_), out[:o_u].reshape(6 * nw, nv),
                     out[o_u:o_R].reshape(nw, 6), omega, v_x, v_y, v_z, slip, slip_angle, z_r, z_u)
    cd._raw = raw
    return cd


class WheelContact:
    """Computes :class:`ContactState` for all wheels of a rover on a terrain.

    All wheels at once: Pinocchio's world-frame joint Jacobian ``data.J`` (filled by
    ``computeAllTerms``) gives, for any point p of a body, ``J_p = [J_v − [p]× J_ω; J_ω]`` on the
    columns that support the body; a (nw, nv) support mask selects them, so no per-wheel
    Jacobian call is needed.

    Speed (this runs every step): what does not change is prepared here (support masks, the
    normal of a terrain whose normal is constant: :class:`~rover_sim.terrain.Flat`,
    :class:`~rover_sim.terrain.Slope`, and the kernel's tables).  On a plane with q given, one
    kernel call fills a :class:`ContactData` made once (≈ 2 µs for the rocker–bogie's six wheels,
    benchmarks/bench_contact.py); other terrains are asked in Python for the height and normal
    under each wheel centre first.
    """

    def __init__(self, model: RoverModel, terrain: Terrain):
        self.model = model
        self.terrain = terrain
        self.r = np.array([w.radius for w in model.wheels])
        self.b = np.array([w.width for w in model.wheels])
        self._J_p_O = np.stack([w.J_p_O for w in model.wheels])
        self._J_axis = np.stack([w.J_axis for w in model.wheels])
        self._ids = [w.joint_id for w in model.wheels]
        pm = model.pin_model
        nw, nv = len(self._ids), model.nv
        self.support = np.zeros((nw, nv))  # 1 on the columns of v that move wheel i
        for i, jid in enumerate(self._ids):
            for j in pm.supports[jid]:
                if j > 0:
                    jm = pm.joints[j]
                    self.support[i, jm.idx_v:jm.idx_v + jm.nv] = 1.0
        self.support.flags.writeable = False
        self._n_const = None
        from .terrain import Flat, Slope

        if type(terrain) in (Flat, Slope):  # exact types: a subclass may override the surface
            n0 = terrain.normal(np.zeros(nw), np.zeros(nw))
            n0.flags.writeable = False
            self._n_const = n0
        self._nbytes = 8 * _offsets(nw, nv)[-1] + nw  # a ContactData's buffer
        self._prepare_tables(terrain)

    def _prepare_tables(self, terrain: Terrain) -> None:
        """Constant tables ``ti``, ``tf`` of the kernel (layout above :func:`_fill`)."""
        pm, nw, nv = self.model.pin_model, len(self._ids), self.model.nv
        try:
            self._chain = KinematicChain(pm, self._ids)
            ci, cf, slot = self._chain.ci, self._chain.cf, self._chain.slot
        except UnsupportedJoint as exc:  # placements from data.oMi instead; still compiled
            warnings.warn(f"{exc}; WheelContact reads data.oMi instead (slower)", stacklevel=3)
            self._chain = None
            ci, cf, slot = np.zeros((0, N_INT), np.int64), np.zeros((0, N_FLOAT)), np.arange(nw)
        nc = ci.shape[0]
        ti = np.zeros((1 + nc + nw, max(N_INT, WI_MASK + nv)), dtype=np.int64)
        tf = np.zeros((nc + nw + 1, max(N_FLOAT, WF_N)))
        ti[0, :2] = nc, nw
        ti[1:1 + nc, :N_INT] = ci
        tf[:nc, :N_FLOAT] = cf
        for i in range(nw):
            wi, wf = ti[1 + nc + i], tf[nc + i]
            wi[WI_SLOT] = slot[i]
            wi[WI_MASK:WI_MASK + nv] = self.support[i]
            wf[WF_PO:WF_PO + 3] = self._J_p_O[i]
            wf[WF_AX:WF_AX + 3] = self._J_axis[i]
            wf[WF_R] = self.r[i]
            if self._chain is not None:  # the wheel joint's own column of data.J checks q
                kind = ci[slot[i], K_KIND]
                wi[WI_CHECK] = (_CHECK_REVOLUTE if kind in (REVOLUTE, REVOLUTE_UNBOUNDED)
                                else _CHECK_PRISMATIC if kind == PRISMATIC else _CHECK_NONE)
                wi[WI_IV] = ci[slot[i], K_IV]
                wf[WF_E:WF_E + 3] = cf[slot[i], F_A:F_A + 3]
        self._plane = self._n_const is not None     # Flat or Slope (exact types, __init__)
        if self._plane:  # H = z0 + gx x + gy y, the arithmetic of Slope.height (Flat: gx = gy = 0)
            gx, gy = terrain.gradient(np.zeros(1), np.zeros(1))
            tf[nc + nw, WP_N0:WP_N0 + 3] = self._n_const[0]
            tf[nc + nw, WP_Z0:WP_GY + 1] = terrain.z0, gx[0], gy[0]
        # left writeable: Numba's dispatcher takes read-only arrays ~0.04 µs slower each
        self._ti, self._tf, self._slot = ti, tf, slot
        self._fk_plane = self._plane and self._chain is not None
        self._pd = self._Jw = None

    def _homogeneous(self, data: RoverData) -> np.ndarray:
        oMi = data.pin_data.oMi
        return np.array([oMi[jid].homogeneous for jid in self._ids])  # (nw, 4, 4), a new array

    def create_data(self) -> ContactData:
        """A new :class:`ContactData` for :meth:`compute`'s ``out`` (contents undefined)."""
        return _data_from_raw(np.empty(self._nbytes, np.uint8), len(self._ids), self.model.nv)

    @property
    def tables(self):
        """``(ti, tf)``: the kernel's constant tables (layout above :func:`_fill`), for the step."""
        return self._ti, self._tf

    @property
    def plane(self) -> bool:
        """True when the terrain is a plane the kernel evaluates itself (Flat, Slope)."""
        return self._plane

    @property
    def chain(self) -> bool:
        """True when the wheel placements come from q (the compiled chain of :mod:`rover_sim._fk`)."""
        return self._chain is not None

    def compute(self, data: RoverData, v: np.ndarray, q: np.ndarray | None = None,
                out: ContactData | None = None) -> ContactState:
        """The contact quantities at the (q, v) of the last ``data.compute(q, v)``.

        ``q``, optional, is that same configuration: the kernel then computes the wheel
        placements from it (:mod:`rover_sim._fk`) instead of reading ``data.oMi`` (≈ 4 µs of
        Python objects); a q that does not match ``data`` (checked on the wheel joints' columns of
        ``data.J``) raises ``ValueError``.

        ``out``, optional, a :class:`ContactData` of this ``WheelContact``
        (:meth:`create_data`), is filled in place and returned, its arrays reused (the run
        loop's way).  Without it every call returns new arrays (a caller may keep the result)."""
        if out is None:
            out = self.create_data()
        raw = getattr(out, "_raw", None)
        if raw is None or raw.shape[0] != self._nbytes:
            raise ValueError("WheelContact.compute: out is not a ContactData of this WheelContact "
                             "(make it with create_data())")
        pd = data.pin_data
        if pd is not self._pd:  # data.J is a view of Pinocchio's storage, fixed for one Data
            self._pd, self._Jw = pd, pd.J
        if q is not None and self._fk_plane:
            err = _contact_q_plane(q, v, self._Jw, self._ti, self._tf, raw)
        else:
            err = self._compute_placed(data, v, q, raw)
        if err > Q_MATCH_TOL:
            raise ValueError(f"WheelContact.compute: q is not the configuration of the last "
                             f"data.compute(q, v) (wheel joint columns of data.J off by {err:.1e})")
        return out

    def _compute_placed(self, data: RoverData, v: np.ndarray, q, raw) -> float:
        """The kernel from placements given to it: from ``_fk`` with q and a compiled chain,
        from ``data.oMi`` otherwise; the terrain asked in Python unless a plane."""
        by_slot = q is not None and self._chain is not None
        M = self._chain.all_placements(q) if by_slot else self._homogeneous(data)
        if self._plane:
            n_w, H_w = _NO_N, _NO_H
        else:
            M_w = M[self._slot] if by_slot else M
            W_p_O = M_w[:, :3, 3] + (M_w[:, :3, :3] @ self._J_p_O[:, :, None])[:, :, 0]
            x, y = W_p_O[:, 0], W_p_O[:, 1]
            n_w = np.ascontiguousarray(self.terrain.normal(x, y), dtype=float)
            H_w = np.ascontiguousarray(self.terrain.height(x, y), dtype=float)
        return _contact_placed(M, by_slot, n_w, H_w, self._plane, v, self._Jw, self._ti,
                               self._tf, raw)


# ------------------------------------------------------------------------------ the kernel
# The kernel computes the module docstring's quantities one wheel at a time in plain loops, into the uint8 buffer of a ContactData: float64 A_w (6 nw × nv), u_c (nw × 6), W_R_C (nw × 3 × 3),
# W_p_O, W_p_C (nw × 3), then the per-wheel scalars in the order of _SCALARS; then in_contact,
# nw bools.  The ContactData's fields are views of that buffer (_data_from_raw), made once.
#
# Constants travel in two tables (every argument of a compiled call costs dispatch time: 0.17 µs
# for one argument, 0.51 µs for seven, measured with no-op kernels):
# ``ti`` int64: row 0 = (nc, nw), rows 1 … nc the chain of rover_sim._fk (columns K_*), then one
# row per wheel (columns WI_*); ``tf`` float64: rows 0 … nc − 1 the chain (columns F_*), then one
# row per wheel (columns WF_*), then the plane (columns WP_*).
_SCALARS = SCALARS  # the order law kernels read (contact_laws.base: the step passes a view)
_N_SCALARS = len(_SCALARS)


def _offsets(nw, nv):
    """Where the float fields start in a :class:`ContactData` buffer (float64 entries): A_w at
    0, then u_c, W_R_C, W_p_O, W_p_C, the scalars; and the number of floats (``_offsets_jit``
    in the kernels)."""
    o_u = 6 * nw * nv
    o_R = o_u + 6 * nw
    o_O = o_R + 9 * nw
    o_C = o_O + 3 * nw
    o_S = o_C + 3 * nw
    return o_u, o_R, o_O, o_C, o_S, o_S + _N_SCALARS * nw


_offsets_jit = njit(_offsets)

# wheel rows of ti: chain row of the wheel joint, kind of q check, the wheel joint's column of v,
# then the support mask (1 on the columns of v that move the wheel)
WI_SLOT, WI_CHECK, WI_IV, WI_MASK = 0, 1, 2, 3
_CHECK_NONE, _CHECK_REVOLUTE, _CHECK_PRISMATIC = 0, 1, 2
# wheel rows of tf: J_p_O (m), J_axis, r (m), the joint axis e in the joint frame
WF_PO, WF_AX, WF_R, WF_E, WF_N = 0, 3, 6, 7, 10
# plane row of tf: normal n0, and H = z0 + gx x + gy y (m)
WP_N0, WP_Z0, WP_GX, WP_GY = 0, 3, 4, 5
_NO_N = np.zeros((0, 3))
_NO_H = np.zeros(0)


@njit
def _fill(M, by_slot, n_w, H_w, plane, ti, tf, v, J, out, inc):
    """The contact quantities of every wheel (module docstring); returns the q-check residual.

    ``M[k, :3, :4] = [R | p]``: joint placements, the chain's rows (``WI_SLOT``) if ``by_slot``,
    else one per wheel (``data.oMi`` homogeneous matrices); ``n_w, H_w``: normal and height
    under each wheel centre, unless ``plane`` (then the plane row of ``tf``); a deformable
    terrain's n_w has two more columns, the history z_r, z_u the laws read (rows SC_ZR, SC_ZU).  Per
    wheel: O = p + R J_p_O, a = R J_axis, t = unit(a × n) (e_x if ‖a × n‖ ≤ AXLE_NORMAL_TOL), l = n × t,
    C = O − r n, depth = (S − C)·n with S = (x_O, y_O, H); each supporting column c of
    J = [J_v; J_ω] gives A_w = [R_Cᵀ (J_v − C × J_ω); R_Cᵀ J_ω], the others 0; u_c = A_w v over
    the supporting columns, then v_x, v_y and the slips (:mod:`contact_laws.kinematics`).
    Plain indexing throughout: an array view in the loop costs a reference count update."""
    nc, nw, nv = ti[0, 0], ti[0, 1], J.shape[1]
    o_u, o_R, o_O, o_C, o_S, _ = _offsets_jit(nw, nv)
    pl = nc + nw
    err = 0.0
    for i in range(nw):
        wi, wf = 1 + nc + i, nc + i
        s = ti[wi, WI_SLOT] if by_slot else i
        R00, R01, R02, p0 = M[s, 0, 0], M[s, 0, 1], M[s, 0, 2], M[s, 0, 3]
        R10, R11, R12, p1 = M[s, 1, 0], M[s, 1, 1], M[s, 1, 2], M[s, 1, 3]
        R20, R21, R22, p2 = M[s, 2, 0], M[s, 2, 1], M[s, 2, 2], M[s, 2, 3]
        j0, j1, j2 = tf[wf, WF_PO], tf[wf, WF_PO + 1], tf[wf, WF_PO + 2]
        e0, e1, e2 = tf[wf, WF_AX], tf[wf, WF_AX + 1], tf[wf, WF_AX + 2]
        r = tf[wf, WF_R]
        Ox = p0 + (R00 * j0 + R01 * j1 + R02 * j2)
        Oy = p1 + (R10 * j0 + R11 * j1 + R12 * j2)
        Oz = p2 + (R20 * j0 + R21 * j1 + R22 * j2)
        ax = R00 * e0 + R01 * e1 + R02 * e2
        ay = R10 * e0 + R11 * e1 + R12 * e2
        az = R20 * e0 + R21 * e1 + R22 * e2
        if plane:
            nx, ny, nz = tf[pl, WP_N0], tf[pl, WP_N0 + 1], tf[pl, WP_N0 + 2]
            H = tf[pl, WP_Z0] + tf[pl, WP_GX] * Ox + tf[pl, WP_GY] * Oy
        else:
            nx, ny, nz = n_w[i, 0], n_w[i, 1], n_w[i, 2]
            H = H_w[i]
        # frame C = (t, l, n), the columns of W_R_C
        tx, ty, tz = ay * nz - az * ny, az * nx - ax * nz, ax * ny - ay * nx
        norm_t = math.sqrt(tx * tx + ty * ty + tz * tz)
        if norm_t > AXLE_NORMAL_TOL:
            tx, ty, tz = tx / norm_t, ty / norm_t, tz / norm_t
        else:  # an axle along the normal has no rolling direction; keep x
            tx, ty, tz = 1.0, 0.0, 0.0
        lx, ly, lz = ny * tz - nz * ty, nz * tx - nx * tz, nx * ty - ny * tx
        b = o_R + 9 * i
        out[b], out[b + 1], out[b + 2] = tx, lx, nx
        out[b + 3], out[b + 4], out[b + 5] = ty, ly, ny
        out[b + 6], out[b + 7], out[b + 8] = tz, lz, nz
        Cx, Cy, Cz = Ox - r * nx, Oy - r * ny, Oz - r * nz
        b = o_O + 3 * i
        out[b], out[b + 1], out[b + 2] = Ox, Oy, Oz
        b = o_C + 3 * i
        out[b], out[b + 1], out[b + 2] = Cx, Cy, Cz
        depth = (H - Cz) * nz - ((Cx - Ox) * nx + (Cy - Oy) * ny)
        # the wheel's six rows of A_w, and u_c = A_w v
        u0 = u1 = u2 = u3 = u4 = u5 = 0.0
        row = 6 * i * nv
        for c in range(nv):
            if ti[wi, WI_MASK + c] == 0:
                for k in range(6):
                    out[row + k * nv + c] = 0.0
                continue
            wx, wy, wz = J[3, c], J[4, c], J[5, c]
            Lx = J[0, c] - (Cy * wz - Cz * wy)     # J_v − C × J_ω: velocity of the point at C
            Ly = J[1, c] - (Cz * wx - Cx * wz)
            Lz = J[2, c] - (Cx * wy - Cy * wx)
            a0 = tx * Lx + ty * Ly + tz * Lz
            a1 = lx * Lx + ly * Ly + lz * Lz
            a2 = nx * Lx + ny * Ly + nz * Lz
            a3 = tx * wx + ty * wy + tz * wz
            a4 = lx * wx + ly * wy + lz * wz
            a5 = nx * wx + ny * wy + nz * wz
            out[row + c] = a0
            out[row + nv + c] = a1
            out[row + 2 * nv + c] = a2
            out[row + 3 * nv + c] = a3
            out[row + 4 * nv + c] = a4
            out[row + 5 * nv + c] = a5
            vc = v[c]
            u0 += a0 * vc
            u1 += a1 * vc
            u2 += a2 * vc
            u3 += a3 * vc
            u4 += a4 * vc
            u5 += a5 * vc
        b = o_u + 6 * i
        out[b], out[b + 1], out[b + 2], out[b + 3], out[b + 4], out[b + 5] = u0, u1, u2, u3, u4, u5
        # centre velocity in C (v_O = v_C + ω × r n) and the slips
        v_x = u0 + r * u4
        v_y = u1 - r * u3
        slip = slip_ratio_1(v_x, r * u4, SLIP_EPS)
        out[o_S + i] = depth
        out[o_S + nw + i] = 0.0 if depth <= 0.0 else depth  # max(depth, 0), NaN stays NaN
        out[o_S + 2 * nw + i] = u4
        out[o_S + 3 * nw + i] = v_x
        out[o_S + 4 * nw + i] = v_y
        out[o_S + 5 * nw + i] = u2
        out[o_S + 6 * nw + i] = slip
        out[o_S + 7 * nw + i] = slip_angle_1(v_x, v_y, SLIP_EPS)
        hist = not plane and n_w.shape[1] >= 5           # a deformable terrain's history columns
        out[o_S + 8 * nw + i] = n_w[i, 3] if hist else 0.0
        out[o_S + 9 * nw + i] = n_w[i, 4] if hist else 0.0
        inc[i] = depth > 0.0
        # q check: data.J's column of the wheel joint against [p × a; a] (revolute, a = R e) or
        # [a; 0] (prismatic) from the placement
        kind = ti[wi, WI_CHECK]
        if kind != _CHECK_NONE:
            c = ti[wi, WI_IV]
            e0, e1, e2 = tf[wf, WF_E], tf[wf, WF_E + 1], tf[wf, WF_E + 2]
            bx = R00 * e0 + R01 * e1 + R02 * e2
            by = R10 * e0 + R11 * e1 + R12 * e2
            bz = R20 * e0 + R21 * e1 + R22 * e2
            if kind == _CHECK_REVOLUTE:
                c0, c1, c2, c3, c4, c5 = p1 * bz - p2 * by, p2 * bx - p0 * bz, p0 * by - p1 * bx, bx, by, bz
            else:
                c0, c1, c2, c3, c4, c5 = bx, by, bz, 0.0, 0.0, 0.0
            e = max(abs(J[0, c] - c0), abs(J[1, c] - c1), abs(J[2, c] - c2),
                    abs(J[3, c] - c3), abs(J[4, c] - c4), abs(J[5, c] - c5))
            e /= 1.0 + max(abs(p0), abs(p1), abs(p2))
            if e > err:  # NaN (a NaN q) is no mismatch: the NaN fields tell, as in the NumPy path
                err = e
    return err


@njit(inline=True)
def _buffers(raw, nw, nv):
    """The float and bool parts of a :class:`ContactData` buffer (one argument to dispatch
    instead of two)."""
    n = _offsets_jit(nw, nv)[-1]
    return raw[:8 * n].view(np.float64), raw[8 * n:8 * n + nw].view(np.bool_)


@njit
def _contact_q_plane(q, v, J, ti, tf, raw):
    """Forward kinematics from q (:func:`rover_sim._fk.fk_placements`) and :func:`_fill` on a
    plane, into a :class:`ContactData` buffer, in one call."""
    nc = ti[0, 0]
    M = np.empty((nc, 3, 4))
    fk_placements(q, ti[1:1 + nc, :N_INT], tf[:nc, :N_FLOAT], M)
    out, inc = _buffers(raw, ti[0, 1], J.shape[1])
    return _fill(M, True, np.empty((0, 3)), np.empty(0), True, ti, tf, v, J, out, inc)


@njit
def _contact_placed(M, by_slot, n_w, H_w, plane, v, J, ti, tf, raw):
    """:func:`_fill` from placements computed outside (``data.oMi`` or the FK kernel)."""
    out, inc = _buffers(raw, ti[0, 1], J.shape[1])
    return _fill(M, by_slot, n_w, H_w, plane, ti, tf, v, J, out, inc)
