"""Compiled kernels of the linearly implicit step (:mod:`rover_sim.integrator`, DESIGN §4).

They compute exactly what the NumPy path of :class:`~rover_sim.integrator.Simulator` computes,
with loops instead of a few dozen small-array NumPy calls (each 1–3 µs at n = 20):

    M̃ = M + h D − h Σ_i A_iᵀ G_i A_i                 (A_i: the 6 rows of wheel i in A_w)
    r = h (f − c + A_wᵀ λ_w)
    X = M̃⁻¹ [r, A_Jᵀ],   S = A_J X_A + ε I,   μ = S⁻¹ (b_J − A_J (v + X_r)),   Δv = X_r + X_A μ
    u_{k+1} = A_w (v + Δv),   λ_applied = λ_w + G (u_{k+1} − u_c),   τ = f − D Δv

and, for a law that asks for the step's dynamics, the Delassus operator
``W = A_w P`` with ``P = F A_wᵀ − F A_Jᵀ S⁻¹ A_J F A_wᵀ`` (``F = M̃⁻¹``) and ``u_free`` (computed
through the Cholesky factor, :func:`dyn_build`).  The step of such a law is then the plain step
with its λ_w: ``u_{k+1} = u_free + h W λ_w`` to round-off.

Structure used: ``A_i`` is zero outside the columns that support wheel i (``sup[i, :nsup[i]]``:
the floating base and the joints between it and the wheel), so ``A_iᵀ G_i A_i`` costs
6·6·n_s + 6·n_s² instead of 6·6·nv + 6·nv².  M̃ is factored once: Cholesky when it is symmetric
(G symmetric or absent) and positive definite, otherwise LU with partial pivoting (the
factorisations LAPACK's ``potrf``/``getrf`` compute, written out for n ≈ 20).  Pinocchio's CRBA
fills only the upper triangle of M, which is all these kernels read.

Status codes: 0 ok, 1 singular M̃ or Schur complement (the caller raises ``LinAlgError``),
4 (``STATUS_CONTRADICTORY``) constraint rows that cannot all hold: after the solve, an active row's
residual ``|â·v_{k+1} − b̂|`` exceeds ``CONSTRAINT_RESIDUAL_REL`` of its terms (plus
``CONSTRAINT_RESIDUAL_ABS``) (rank-deficient rows
whose targets disagree, e.g. ideal rolling on a rig that prescribes slip; redundant rows that agree
leave ~1e-10).
"""
from __future__ import annotations

import math

import numpy as np

from contact_laws._jit import njit, specialise
from contact_laws.base import N_SCALARS
from contact_laws.numerics import (CONSTRAINT_RESIDUAL_ABS, CONSTRAINT_RESIDUAL_REL, KKT_EPS_FLOOR,
                                   KKT_EPS_REL)

STATUS_CONTRADICTORY = 4
from contact_laws._linalg import (chol, chol_backward, chol_forward, copy1, copy2,  # noqa: F401
                                  dot, factor, fsolve, lu, lu_solve)

from ._fk import N_FLOAT, N_INT, _quat, fk_placements
from .actuation import actuate
from .contact import _buffers, _fill, _offsets_jit

# Dense factorisations and substitutions: contact_laws._linalg (shared with the coulomb law).


@njit(inline=True)
def _eps(S):
    """KKT_EPS_REL × the mean |diagonal| (≥ KKT_EPS_FLOOR): the regularisation of redundant rows
    (contact_laws.numerics)."""
    n = S.shape[0]
    d = 0.0
    for i in range(n):
        d += abs(S[i, i])
    return KKT_EPS_REL * max(d / n, KKT_EPS_FLOOR)


@njit
def small_solve(S, B):
    """In place B ← (S + ε I)⁻¹ B by LU (S is overwritten).  False if singular."""
    n = S.shape[0]
    e = _eps(S)
    for i in range(n):
        S[i, i] += e
    piv = np.empty(n, np.int64)
    if not lu(S, piv):
        return False
    lu_solve(S, piv, B)
    return True


@njit
def rows_times(A, X, c0, out):
    """out[a, :] = A[a] · X[:, c0:] for every row a of A (skipping A's zeros)."""
    m = out.shape[1]
    for a in range(A.shape[0]):
        for c in range(m):
            out[a, c] = 0.0
        for i in range(A.shape[1]):
            aai = A[a, i]
            if aai != 0.0:
                for c in range(m):
                    out[a, c] += aai * X[i, c0 + c]


# ------------------------------------------------------------------------------ step pieces


@njit
def assemble(M, nle, f, D, h, Mt, r0):
    """M̃ ← sym(M) + h diag(D) from M's upper triangle;  r0 ← h (f − c)."""
    n = M.shape[0]
    for i in range(n):
        for j in range(i, n):
            Mt[i, j] = M[i, j]
            Mt[j, i] = M[i, j]
        Mt[i, i] += h * D[i]
        r0[i] = h * (f[i] - nle[i])


@njit
def add_G(Mt, A_w, G, sup, h):
    """M̃ −= h Σ_i A_iᵀ G_i A_i on wheel i's support columns ``sup[i, 1:1 + sup[i, 0]]``.

    Returns whether every G_i is symmetric (then M̃ stays symmetric: Cholesky)."""
    nw = G.shape[0]
    sym = True
    GA = np.empty((6, A_w.shape[1]))
    for i in range(nw):
        ns = sup[i, 0]
        for a in range(6):
            for b in range(a + 1, 6):
                if G[i, a, b] != G[i, b, a]:
                    sym = False
        for a in range(6):                       # GA = G_i A_i on the support columns
            for c in range(ns):
                col = sup[i, 1 + c]
                s = 0.0
                for b in range(6):
                    s += G[i, a, b] * A_w[6 * i + b, col]
                GA[a, c] = s
        for c1 in range(ns):
            j1 = sup[i, 1 + c1]
            for c2 in range(ns):
                s = 0.0
                for a in range(6):
                    s += A_w[6 * i + a, j1] * GA[a, c2]
                Mt[j1, sup[i, 1 + c2]] -= h * s
    return sym


@njit
def add_AwT_lam(r, A_w, lam_w, h):
    """r += h A_wᵀ λ_w."""
    m, n = A_w.shape
    for k in range(m):
        lk = lam_w[k // 6, k % 6]
        if lk != 0.0:
            hl = h * lk
            for j in range(n):
                r[j] += A_w[k, j] * hl


@njit
def _schur_solve(X, A, b, v, S, g):
    """S = A X[:, 1:] and g = b − A v − A X[:, 0] for the rows of A (X = M̃⁻¹ [r, Aᵀ])."""
    rows_times(A, X, 1, S)
    for a in range(A.shape[0]):
        s = b[a]
        for i in range(A.shape[1]):
            aai = A[a, i]
            if aai != 0.0:
                s -= aai * v[i] + aai * X[i, 0]
        g[a, 0] = s


@njit
def joint_solve(Mt, kind, piv, r, A_J, b_J, v, dv, mu):
    """Δv and μ of the joint rows: X = M̃⁻¹ [r, A_Jᵀ], Schur complement, back-substitution."""
    n = Mt.shape[0]
    nJ = A_J.shape[0]
    X = np.empty((n, 1 + nJ))
    copy1(X[:, 0], r)
    copy2(X[:, 1:], A_J.T)
    fsolve(Mt, kind, piv, X)
    copy1(dv, X[:, 0])
    if nJ == 0:
        return True
    S = np.empty((nJ, nJ))
    g = np.empty((nJ, 1))
    _schur_solve(X, A_J, b_J, v, S, g)
    if not small_solve(S, g):
        return False
    for a in range(nJ):
        mu[a] = g[a, 0]
    for i in range(n):
        s = dv[i]
        for a in range(nJ):
            s += X[i, 1 + a] * g[a, 0]
        dv[i] = s
    return True


@njit
def finish(A_w, v, dv, u_c, lam_w, G, use_G, f, D, h, v_next, hv, u_next, lam_out, tau):
    """v_{k+1} = v + Δv (and h v_{k+1} for ``pin.integrate``);  u_{k+1} = A_w v_{k+1};
    λ_applied = λ_w + G (u_{k+1} − u_c);  τ = f − D Δv.

    Returns ``(max |v_{k+1}|, τ·v_{k+1})``: the divergence check and the actuator power of the
    run loop (the max is NaN when v_{k+1} is not finite)."""
    m, n = A_w.shape
    nw = m // 6
    vmax = 0.0
    power = 0.0
    for j in range(n):
        vj = v[j] + dv[j]
        v_next[j] = vj
        hv[j] = h * vj
        tau[j] = f[j] - D[j] * dv[j]
        power += tau[j] * vj
        if not abs(vj) <= vmax:          # also true for NaN: it propagates
            vmax = abs(vj) if vmax == vmax else vmax
    for k in range(m):
        u_next[k // 6, k % 6] = dot(A_w[k], v_next)
    for i in range(nw):
        for a in range(6):
            s = lam_w[i, a]
            if use_G:
                for b in range(6):
                    s += G[i, a, b] * (u_next[i, b] - u_c[i, b])
            lam_out[i, a] = s
    return vmax, power


@njit
def kkt_plain(M, nle, f, D, h, A_w, u_c, lam_w, G, use_G, sup, A_J, b_J, v, Lr,
              v_next, hv, mu, u_next, lam_out, tau):
    """The whole step without law rows (integrator ``_kkt``, ``rows is None``).
    Returns ``(status, max |v_{k+1}|, τ·v_{k+1})`` (:func:`finish`).

    ``Lr`` (n, n): the factor :func:`dyn_build` kept, reused when the law gave no G (then M̃ is
    the matrix it factored); a (0, 0) array otherwise."""
    n = M.shape[0]
    dv = np.empty(n)
    piv = np.empty(n, np.int64)
    r = np.empty(n)
    if Lr.shape[0] == n and not use_G:
        Mt = Lr
        kind = 3
        for i in range(n):
            r[i] = h * (f[i] - nle[i])
    else:
        Mt = np.empty((n, n))
        assemble(M, nle, f, D, h, Mt, r)
        sym = True
        if use_G:
            sym = add_G(Mt, A_w, G, sup, h)
        kind = factor(Mt, sym, piv)
        if kind == 0:
            return 1, 0.0, 0.0
    add_AwT_lam(r, A_w, lam_w, h)
    if not joint_solve(Mt, kind, piv, r, A_J, b_J, v, dv, mu):
        return 1, 0.0, 0.0
    vmax, power = finish(A_w, v, dv, u_c, lam_w, G, use_G, f, D, h, v_next, hv, u_next, lam_out, tau)
    return 0, vmax, power


@njit
def kkt_rows(M, nle, f, D, h, A_w, u_c, lam_w, G, use_G, sup, A_J, b_J, v,
             mask, target, unilateral, v_next, hv, mu, mu_w, u_next, lam_out, tau):
    """The step with a constraint law's rows (integrator ``_solve_rows``): the Schur complement
    of every candidate row (joint rows, then the masked rows of A_w in row order) is built once;
    a wheel whose unilateral row would pull is released with all its rows and the active rows
    solved again.  ``mu`` gets the joint-row impulses, ``mu_w`` (nw, 6) the law-row impulses;
    ``lam_out`` includes ``mu_w / h``.  Returns ``(status, max |v_{k+1}|, τ·v_{k+1})``."""
    n = M.shape[0]
    nw = mask.shape[0]
    nJ = A_J.shape[0]
    dv = np.empty(n)
    Mt = np.empty((n, n))
    r = np.empty(n)
    assemble(M, nle, f, D, h, Mt, r)
    sym = True
    if use_G:
        sym = add_G(Mt, A_w, G, sup, h)
    add_AwT_lam(r, A_w, lam_w, h)
    piv = np.empty(n, np.int64)
    kind = factor(Mt, sym, piv)
    if kind == 0:
        return 1, 0.0, 0.0
    cand = np.empty(6 * nw, np.int64)
    nc_w = 0
    for i in range(nw):
        for a in range(6):
            if mask[i, a]:
                cand[nc_w] = 6 * i + a
                nc_w += 1
    n_c = nJ + nc_w
    A_c = np.empty((n_c, n))               # candidate rows
    b_c = np.empty(n_c)
    copy2(A_c[:nJ], A_J)
    copy1(b_c[:nJ], b_J)
    for k in range(nc_w):
        copy1(A_c[nJ + k], A_w[cand[k]])
        b_c[nJ + k] = target[cand[k] // 6, cand[k] % 6]
    X = np.empty((n, 1 + n_c))             # M̃⁻¹ [r, A_cᵀ]
    copy1(X[:, 0], r)
    copy2(X[:, 1:], A_c.T)
    fsolve(Mt, kind, piv, X)
    S_c = np.empty((n_c, n_c))
    g_c = np.empty((n_c, 1))
    _schur_solve(X, A_c, b_c, v, S_c, g_c)
    wheel_on = np.ones(nw, np.bool_)
    idx = np.empty(n_c, np.int64)
    for _ in range(nw + 1):
        n_s = 0
        for k in range(n_c):
            if k < nJ or wheel_on[cand[k - nJ] // 6]:
                idx[n_s] = k
                n_s += 1
        copy1(dv, X[:, 0])
        mu_w[:, :] = 0.0
        if n_s:
            S = np.empty((n_s, n_s))
            g = np.empty((n_s, 1))
            for a in range(n_s):
                g[a, 0] = g_c[idx[a], 0]
                for b in range(n_s):
                    S[a, b] = S_c[idx[a], idx[b]]
            if not small_solve(S, g):
                return 1, 0.0, 0.0
            for i in range(n):
                s = dv[i]
                for a in range(n_s):
                    s += X[i, 1 + idx[a]] * g[a, 0]
                dv[i] = s
            for a in range(n_s):
                k = idx[a]
                if k < nJ:
                    mu[k] = g[a, 0]
                else:
                    c = cand[k - nJ]
                    mu_w[c // 6, c % 6] = g[a, 0]
        pulls = False
        for i in range(nw):
            if wheel_on[i]:
                for a in range(6):
                    if unilateral[i, a] and mask[i, a] and mu_w[i, a] < 0.0:
                        wheel_on[i] = False
                        pulls = True
                        break
        if not pulls:
            break
    vmax, power = finish(A_w, v, dv, u_c, lam_w, G, use_G, f, D, h, v_next, hv, u_next, lam_out, tau)
    for i in range(nw):
        for a in range(6):
            lam_out[i, a] += mu_w[i, a] / h
    # the rank check: redundant rows that agree are solved exactly (to the regularisation);
    # rows that cannot all hold (ideal rolling against a prescribed slip) leave a residual
    res, scale = 0.0, 0.0
    for k in range(n_c):
        if k < nJ or wheel_on[cand[k - nJ] // 6]:
            s, a_v = -b_c[k], abs(b_c[k])
            for i in range(n):
                t_ = A_c[k, i] * v_next[i]
                s += t_
                a_v += abs(t_)
            res = max(res, abs(s))
            scale = max(scale, a_v)
    if res > CONSTRAINT_RESIDUAL_REL * scale + CONSTRAINT_RESIDUAL_ABS:
        return STATUS_CONTRADICTORY, vmax, power
    return 0, vmax, power


@njit
def dyn_build(M, nle, f, D, h, A_w, sel, A_J, b_J, v, W, u_free, Lr):
    """The step's Delassus operator and free contact velocity (integrator ``_Dynamics``).

    With Π M̃ Πᵀ = L Lᵀ (M̃ = M + h D is symmetric positive definite; Π reverses the joint
    order) and Y = L⁻¹ Π [A_wᵀ, A_Jᵀ, r]:
    ``A_w M̃⁻¹ A_wᵀ = Y_wᵀ Y_w``, and holding the joint rows subtracts ``Cᵀ S⁻¹ C`` with
    ``C = Y_Jᵀ Y_w``, ``S = Y_Jᵀ Y_J + ε I``.  ``u_free = A_w (v + Δv_free)``.
    W is computed for the rows ``sel`` of A_w only (coulomb uses the 3 force rows of 6: a
    quarter of the Gram products).  ``Lr`` (n, n) receives the factor L.  Returns False if M̃ or
    S is singular."""
    n = M.shape[0]
    nw6 = sel.shape[0]
    nJ = A_J.shape[0]
    Mt = np.empty((n, n))
    r = np.empty(n)
    assemble(M, nle, f, D, h, Mt, r)
    # factor in reversed joint order (leaves before their parents: a kinematic tree's M̃ then
    # factors with no fill-in, and L⁻¹ keeps each wheel's column on its own chain)
    Mr = Lr                                # kept: the final solve of the step reuses it
    copy2(Mr, Mt[::-1, ::-1])
    if not chol(Mr):
        return False
    m = nw6 + nJ + 1
    Y = np.empty((n, m))                   # columns: A_wᵀ, A_Jᵀ, r, rows reversed
    for k in range(nw6):
        copy1(Y[:, k], A_w[sel[k], ::-1])
    copy2(Y[:, nw6:nw6 + nJ], A_J.T[::-1])
    copy1(Y[:, m - 1], r[::-1])
    chol_forward(Mr, Y)
    YtY = np.zeros((m, m))                 # Yᵀ Y, upper triangle, by rank-one row updates
    for i in range(n):
        for a in range(m):
            ya = Y[i, a]
            if ya != 0.0:
                for b in range(a, m):
                    YtY[a, b] += ya * Y[i, b]
    for a in range(m):
        for b in range(a):
            YtY[a, b] = YtY[b, a]
    copy2(W, YtY[:nw6, :nw6])
    dv_free = np.empty((n, 1))
    copy1(dv_free[:, 0], Y[:, m - 1])
    if nJ:
        S = YtY[nw6:nw6 + nJ, nw6:nw6 + nJ].copy()
        C = np.empty((nJ, 1 + nw6))            # columns: the free rhs, then each wheel row
        for a in range(nJ):
            # joint-row rhs of the free step: b_J − A_J v − A_J M̃⁻¹ r
            C[a, 0] = b_J[a] - dot(A_J[a], v) - YtY[nw6 + a, m - 1]
            for k in range(nw6):
                C[a, 1 + k] = YtY[nw6 + a, k]
        Z = C.copy()
        if not small_solve(S, Z):                # Z = S⁻¹ C
            return False
        for a in range(nw6):
            for b in range(nw6):
                s = 0.0
                for j in range(nJ):
                    s += C[j, 1 + a] * Z[j, 1 + b]
                W[a, b] -= s
        # Δv_free = M̃⁻¹ (r + A_Jᵀ μ_free) = L⁻ᵀ (y_r + Y_J μ_free)
        for i in range(n):
            s = dv_free[i, 0]
            for j in range(nJ):
                s += Y[i, nw6 + j] * Z[j, 0]
            dv_free[i, 0] = s
    chol_backward(Mr, dv_free)
    for a in range(nw6):
        for b in range(a + 1, nw6):
            s = 0.5 * (W[a, b] + W[b, a])
            W[a, b] = s
            W[b, a] = s
    v1 = v + dv_free[::-1, 0]
    for a in range(A_w.shape[0]):
        u_free[a // 6, a % 6] = dot(A_w[a], v1)
    return True


# ------------------------------------------------------------------------- configuration update
# One row per joint of the model: [kind, idx_q, idx_v] (kinds of rover_sim._fk; OTHER: a joint
# these kernels do not integrate, and then the whole update is Pinocchio's).
JT_OTHER = -1


def joint_table(pin_model) -> np.ndarray:
    """The integration table of :func:`integrate_q` (row per joint); ``None`` if some joint is of
    a kind it does not handle (the simulator then calls ``pin.integrate``)."""
    from ._fk import _KINDS, PLANAR

    rows = []
    for j in range(1, pin_model.njoints):
        jm = pin_model.joints[j]
        kind = _KINDS.get(jm.shortname(), JT_OTHER)
        if kind in (JT_OTHER, PLANAR):
            return None
        rows.append((kind, jm.idx_q, jm.idx_v))
    return np.array(rows, dtype=np.int64).reshape(-1, 3)


@njit
def integrate_q(q, dq, jt, q_next):
    """``q_next = q ⊕ dq``, Pinocchio's ``integrate`` (its Lie-group formulas, per joint):

    - revolute, prismatic: ``q + dq``;
    - unbounded revolute, ``q = (cos θ, sin θ)``: rotated by dq, then the first-order
      renormalisation ``x ← x (3 − ‖x‖²)/2``;
    - free flyer, ``q = (p, quat)`` with the twist dq = (v, ω) in the base frame:
      ``(p, R) ← (p, R) · exp6(v, ω)``: ``p ← p + R V(ω) v``,
      ``V(ω) = I + (1 − cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×²`` (θ = ‖ω‖), and
      ``quat ← quat ⊗ (ω/θ sin(θ/2), cos(θ/2))``, then the same renormalisation.
    ``tests/test_step.py`` checks it against ``pin.integrate``."""
    for k in range(q.shape[0]):
        q_next[k] = q[k]
    for j in range(jt.shape[0]):
        kind, iq, iv = jt[j, 0], jt[j, 1], jt[j, 2]
        if kind == 1 or kind == 3:                       # REVOLUTE, PRISMATIC
            q_next[iq] = q[iq] + dq[iv]
        elif kind == 2:                                  # REVOLUTE_UNBOUNDED
            c, s = math.cos(dq[iv]), math.sin(dq[iv])
            x = c * q[iq] - s * q[iq + 1]
            y = s * q[iq] + c * q[iq + 1]
            f = (3.0 - (x * x + y * y)) * 0.5
            q_next[iq], q_next[iq + 1] = x * f, y * f
        elif kind == 0:                                  # FREE_FLYER
            v0, v1, v2 = dq[iv], dq[iv + 1], dq[iv + 2]
            w0, w1, w2 = dq[iv + 3], dq[iv + 4], dq[iv + 5]
            t2 = w0 * w0 + w1 * w1 + w2 * w2
            t = math.sqrt(t2)
            if t < 1e-4:                                 # Taylor: error below 1e-17
                a = 0.5 - t2 / 24.0
                b = 1.0 / 6.0 - t2 / 120.0
                hs = 0.5 - t2 / 48.0
                hc = 1.0 - t2 / 8.0
            else:
                a = (1.0 - math.cos(t)) / t2
                b = (t - math.sin(t)) / (t2 * t)
                hs = math.sin(0.5 * t) / t
                hc = math.cos(0.5 * t)
            # V v = v + a ω × v + b ω × (ω × v)
            c0, c1, c2 = w1 * v2 - w2 * v1, w2 * v0 - w0 * v2, w0 * v1 - w1 * v0
            d0, d1, d2 = w1 * c2 - w2 * c1, w2 * c0 - w0 * c2, w0 * c1 - w1 * c0
            l0, l1, l2 = v0 + a * c0 + b * d0, v1 + a * c1 + b * d1, v2 + a * c2 + b * d2
            x, y, z, w = q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]
            R = _quat(x, y, z, w)
            q_next[iq] = q[iq] + (R[0] * l0 + R[1] * l1 + R[2] * l2)
            q_next[iq + 1] = q[iq + 1] + (R[3] * l0 + R[4] * l1 + R[5] * l2)
            q_next[iq + 2] = q[iq + 2] + (R[6] * l0 + R[7] * l1 + R[8] * l2)
            ex, ey, ez, ew = hs * w0, hs * w1, hs * w2, hc
            nx = w * ex + x * ew + y * ez - z * ey
            ny = w * ey - x * ez + y * ew + z * ex
            nz = w * ez + x * ey - y * ex + z * ew
            nw_ = w * ew - x * ex - y * ey - z * ez
            if nx * x + ny * y + nz * z + nw_ * w < 0.0:   # the same hemisphere as before
                nx, ny, nz, nw_ = -nx, -ny, -nz, -nw_
            f = (3.0 - (nx * nx + ny * ny + nz * nz + nw_ * nw_)) * 0.5
            q_next[iq + 3], q_next[iq + 4] = nx * f, ny * f
            q_next[iq + 5], q_next[iq + 6] = nz * f, nw_ * f


# ----------------------------------------------------------------------------- the whole step


@njit
def contact_actuate(q, v, J, cmd_val, cmd_rate, h, alpha, ti, tf, n_w, H_w, plane, ops, vals,
                    raw, f, D, b_J):
    """Contact geometry from q (:func:`rover_sim.contact._fill` through the compiled chain) into
    the ContactData buffer ``raw``, and the actuation (:func:`rover_sim.actuation.actuate`).
    Returns the contact's q-check residual."""
    nc, nw = ti[0, 0], ti[0, 1]
    Mpl = np.empty((nc, 3, 4))
    fk_placements(q, ti[1:1 + nc, :N_INT], tf[:nc, :N_FLOAT], Mpl)
    out, inc = _buffers(raw, nw, J.shape[1])
    err = _fill(Mpl, True, n_w, H_w, plane, ti, tf, v, J, out, inc)
    actuate(q, v, cmd_val, cmd_rate, h, alpha, ops, vals, f, D, b_J)
    return err


@njit
def solve_update(rows, M, nle, f, D, h, A_w, u_c, lam_w, G, use_G, sup, A_J, b_J, v, Lr,
                 mask, target, unilateral, jt, q, v_next, hv, mu, mu_w, u_next, lam_out, tau,
                 q_next):
    """The KKT solve (:func:`kkt_plain`, or :func:`kkt_rows` for a law's constraint rows) and
    the configuration update :func:`integrate_q`.  Returns ``(status, max |v_{k+1}|, τ·v)``."""
    if rows:
        status, vmax, power = _solve_rows(M, nle, f, D, h, A_w, u_c, lam_w, G, use_G, sup, A_J,
                                          b_J, v, Lr, mask, target, unilateral, v_next, hv, mu,
                                          mu_w, u_next, lam_out, tau)
    else:
        status, vmax, power = _solve_plain(M, nle, f, D, h, A_w, u_c, lam_w, G, use_G, sup, A_J,
                                           b_J, v, Lr, mask, target, unilateral, v_next, hv, mu,
                                           mu_w, u_next, lam_out, tau)
    if status == 0:
        integrate_q(q, hv, jt, q_next)
    return status, vmax, power


# The fused step's constants and workspace travel packed (every array argument of a compiled
# call costs ≈ 0.13 µs of unboxing: 49 of them were 6–9 µs a step, more than the contact kernel):
# ``ci`` int64 = header (CI_*), then ops (n_ops, 7), sup (nw, 1 + nv), jt (n_jt, 3), sel;
# ``cf`` float64 = (h, g, α, plane), then vals (n_ops, 4), A_J (nJ, nv), r (nw), b (nw);
# ``wf`` float64 = the WORK fields below in order; ``wb`` bool = mask, uni (nw, 6 each).
CI_NOPS, CI_NJ, CI_NJT, CI_NW_SIDE, CI_NLR, CI_NSEL, CI_NW, CI_NV, CI_HEAD = range(9)
CF_HEAD = 4


def work_shapes(nw, nv, nJ, n_W, n_Lr):
    """The fields of the packed workspace ``wf``, in order, with their shapes."""
    return (("f", (nv,)), ("D", (nv,)), ("b_J", (nJ,)), ("W", (n_W, n_W)), ("u_free", (nw, 6)),
            ("Lr", (n_Lr, n_Lr)), ("lam", (nw, 6)), ("G", (nw, 6, 6)), ("target", (nw, 6)),
            ("hv", (nv,)), ("tau", (nv,)), ("mu", (nJ,)), ("mu_w", (nw, 6)),
            ("u_next", (nw, 6)), ("lam_out", (nw, 6)))


def pack_constants(ops, vals, sup, jt, sel, A_J, r, b, h, g, alpha, plane, nw, nv, n_W, n_Lr):
    head = np.array([ops.shape[0], A_J.shape[0], jt.shape[0], n_W, n_Lr, sel.shape[0], nw, nv],
                    dtype=np.int64)
    ci = np.concatenate([head, ops.ravel(), sup.ravel(), jt.ravel(), sel]).astype(np.int64)
    cf = np.concatenate([[h, g, alpha, float(plane)], vals.ravel(), A_J.ravel(), r, b])
    return ci, cf


@njit(inline=True)
def _take(a, o, n):
    return a[o:o + n], o + n


@njit
def _unpack(ci, cf, wf, wb):
    """The views of the packed constants and workspace (layout above :func:`work_shapes`)."""
    n_ops, nJ, n_jt, n_W, n_Lr, nsel, nw, nv = (ci[CI_NOPS], ci[CI_NJ], ci[CI_NJT], ci[CI_NW_SIDE],
                                                ci[CI_NLR], ci[CI_NSEL], ci[CI_NW], ci[CI_NV])
    o = CI_HEAD
    x, o = _take(ci, o, 7 * n_ops)
    ops = x.reshape(n_ops, 7)
    x, o = _take(ci, o, nw * (1 + nv))
    sup = x.reshape(nw, 1 + nv)
    x, o = _take(ci, o, 3 * n_jt)
    jt = x.reshape(n_jt, 3)
    sel, o = _take(ci, o, nsel)
    h, g, alpha, plane = cf[0], cf[1], cf[2], cf[3] != 0.0
    o = CF_HEAD
    x, o = _take(cf, o, 4 * n_ops)
    vals = x.reshape(n_ops, 4)
    x, o = _take(cf, o, nJ * nv)
    A_J = x.reshape(nJ, nv)
    r, o = _take(cf, o, nw)
    b, o = _take(cf, o, nw)
    f, o = _take(wf, 0, nv)
    D, o = _take(wf, o, nv)
    b_J, o = _take(wf, o, nJ)
    x, o = _take(wf, o, n_W * n_W)
    W = x.reshape(n_W, n_W)
    x, o = _take(wf, o, 6 * nw)
    u_free = x.reshape(nw, 6)
    x, o = _take(wf, o, n_Lr * n_Lr)
    Lr = x.reshape(n_Lr, n_Lr)
    x, o = _take(wf, o, 6 * nw)
    lam = x.reshape(nw, 6)
    x, o = _take(wf, o, 36 * nw)
    G = x.reshape(nw, 6, 6)
    x, o = _take(wf, o, 6 * nw)
    target = x.reshape(nw, 6)
    hv, o = _take(wf, o, nv)
    tau, o = _take(wf, o, nv)
    mu, o = _take(wf, o, nJ)
    x, o = _take(wf, o, 6 * nw)
    mu_w = x.reshape(nw, 6)
    x, o = _take(wf, o, 6 * nw)
    u_next = x.reshape(nw, 6)
    x, o = _take(wf, o, 6 * nw)
    lam_out = x.reshape(nw, 6)
    mask = wb[:6 * nw].reshape(nw, 6)
    uni = wb[6 * nw:12 * nw].reshape(nw, 6)
    return (sel, h, g, alpha, plane, ops, vals, A_J, sup, jt, r, b, f, D, b_J, W, u_free, Lr, lam,
            G, mask, target, uni, hv, tau, mu, mu_w, u_next, lam_out)


def _fused(q, v, M, nle, J, cmd_val, cmd_rate, ti, tf, n_w, H_w, ci, cf, prm, tab, st, st_next,
           raw, wf, wb, q_next, v_next, nH, xi, xf, bst, bst_next, xw):
    """One whole step of a built-in law: :func:`contact_actuate`, the joint damping
    (:func:`rover_sim.body_contact.damp`), the Delassus operator if the law asks for it
    (:func:`dyn_build`), the law's kernel, the joint limits, joint friction and body contacts
    (:func:`rover_sim.body_contact.extras_stage`: their impulse joins f), :func:`solve_update`,
    the law's state update and the body contacts' (:func:`~rover_sim.body_contact.extras_finish`).  Returns ``(status, max |v_{k+1}|, τ·v_{k+1}, q-check residual)``; status 0 ok,
    1 singular, 4 contradictory rows, 10 + the law's own nonzero status.

    A template, not a kernel: :func:`_specialise` makes two copies per law (with and without
    body points) whose globals ``LAW_EVALUATE``, ``LAW_ADVANCE``, ``PRE``, ``SOLVE``, ``USE_G``
    and the joint-row stage are that law's and that model's (:func:`contact_laws._jit.specialise`:
    why copies, not kernel arguments)."""
    (sel, h, g, alpha, plane, ops, vals, A_J, sup, jt, r, b, f, D, b_J, W, u_free, Lr, lam, G, mask,
     target, uni, hv, tau, mu, mu_w, u_next, lam_out) = _unpack(ci, cf, wf, wb)
    err = contact_actuate(q, v, J, cmd_val, cmd_rate, h, alpha, ti, tf, n_w, H_w, plane, ops,
                          vals, raw, f, D, b_J)
    DAMP(v, xi, xf, f, D)
    nw, nv = ti[0, 1], J.shape[1]
    out, inc = _buffers(raw, nw, nv)
    o_u, o_R, o_O, o_C, o_S, _ = _offsets_jit(nw, nv)
    A_w = out[:o_u].reshape(6 * nw, nv)
    u_c = out[o_u:o_R].reshape(nw, 6)
    sc = out[o_S:].reshape(N_SCALARS, nw)
    if not PRE(M, nle, f, D, h, A_w, sel, A_J, b_J, v, W, u_free, Lr):
        return 1, 0.0, 0.0, err
    s = LAW_EVALUATE(h, g, prm, tab, r, b, sc, inc, u_c, W, u_free, st, st_next, lam, G, mask, target,
                 uni)
    if s != 0:
        return 10 + s, 0.0, 0.0, err
    if EXTRAS_STAGE(q, v, M, nle, f, D, h, A_w, lam, G, USE_G, sup, A_J, b_J, J, nH, xi, xf, bst,
                    xw) != 0:
        return 1, 0.0, 0.0, err
    ADD_IMPULSE(f, xw, h, nv)
    status, vmax, power = SOLVE(M, nle, f, D, h, A_w, u_c, lam, G, USE_G, sup, A_J, b_J, v, Lr,
                                mask, target, uni, v_next, hv, mu, mu_w, u_next, lam_out, tau)
    if status != 0:
        return status, vmax, power, err
    integrate_q(q, hv, jt, q_next)
    LAW_ADVANCE(h, prm, tab, r, b, sc, inc, u_c, u_next, lam_out, st, st_next)
    power = EXTRAS_FINISH(v_next, h, xi, xf, xw, bst, bst_next, tau, power)
    return 0, vmax, power, err


# What a mode puts around the law (so that a law's step compiles only the solves it uses):
# ``PRE`` builds the Delassus operator (contact_laws.base.MODE_DYNAMICS) or nothing; ``SOLVE`` is
# the plain KKT solve or the one with the law's constraint rows (MODE_ROWS).
@njit(inline=True)
def _no_dynamics(M, nle, f, D, h, A_w, sel, A_J, b_J, v, W, u_free, Lr):
    return True


@njit(inline=True)
def _solve_plain(M, nle, f, D, h, A_w, u_c, lam, G, use_G, sup, A_J, b_J, v, Lr, mask, target,
                 uni, v_next, hv, mu, mu_w, u_next, lam_out, tau):
    return kkt_plain(M, nle, f, D, h, A_w, u_c, lam, G, use_G, sup, A_J, b_J, v, Lr, v_next, hv,
                     mu, u_next, lam_out, tau)


@njit(inline=True)
def _solve_rows(M, nle, f, D, h, A_w, u_c, lam, G, use_G, sup, A_J, b_J, v, Lr, mask, target,
                uni, v_next, hv, mu, mu_w, u_next, lam_out, tau):
    return kkt_rows(M, nle, f, D, h, A_w, u_c, lam, G, use_G, sup, A_J, b_J, v, mask, target, uni,
                    v_next, hv, mu, mu_w, u_next, lam_out, tau)


# ------------------------------------------------------------------- one fused step per law
# A built-in law's step: :func:`_fused` specialised on its kernels (:func:`_specialise`).  A law
# with a kernel and no entry in FUSED runs the generic path.
from contact_laws import base as _base  # noqa: E402
from contact_laws import bekker as _bekker  # noqa: E402
from contact_laws import elastoplastic as _elastoplastic  # noqa: E402
from contact_laws import simple as _simple  # noqa: E402

from . import body_contact as _bc  # noqa: E402  (joint limits, friction, damping, body contact)



def _specialise(name: str, evaluate, advance, pre, solve, use_G: bool, body: bool = True):
    """:func:`_fused` for one law, compiled (and cached under its own name).  ``body`` False: the
    variant for a model without body-contact points, whose joint-row stage
    (:data:`rover_sim.body_contact.extras_stage_box`) compiles none of their kernels."""
    return specialise(_fused, name, LAW_EVALUATE=evaluate, LAW_ADVANCE=advance, PRE=pre,
                      SOLVE=solve, USE_G=use_G, DAMP=_bc.damp, ADD_IMPULSE=_bc.add_impulse,
                      EXTRAS_STAGE=_bc.extras_stage if body else _bc.extras_stage_box,
                      EXTRAS_FINISH=_bc.extras_finish if body else _bc.extras_finish_box)


def _pair(name: str, *law):
    """The two fused steps of a law: with body-contact points, and without (``name + '_box'``)."""
    return _specialise(name, *law), _specialise(name + "_box", *law, body=False)


step_bekker, step_bekker_box = _pair("step_bekker", _bekker.bekker_evaluate,
                                     _bekker.bekker_advance, _no_dynamics, _solve_plain, True)
step_elastoplastic, step_elastoplastic_box = _pair(
    "step_elastoplastic", _elastoplastic.elastoplastic_evaluate,
    _elastoplastic.elastoplastic_advance, _no_dynamics, _solve_plain, True)
step_visco_elastic, step_visco_elastic_box = _pair(
    "step_visco_elastic", _simple.visco_elastic_evaluate, _simple.visco_elastic_advance,
    _no_dynamics, _solve_plain, True)
step_coulomb, step_coulomb_box = _pair("step_coulomb", _simple.coulomb_evaluate,
                                       _simple.coulomb_advance, dyn_build, _solve_plain, False)
step_ideal_rolling, step_ideal_rolling_box = _pair(
    "step_ideal_rolling", _simple.ideal_rolling_evaluate, _base.no_state_advance, _no_dynamics,
    _solve_rows, False)

# law kernel -> (fused step with body-contact points, fused step without)
FUSED = {_bekker.bekker_evaluate: (step_bekker, step_bekker_box),
         _elastoplastic.elastoplastic_evaluate: (step_elastoplastic, step_elastoplastic_box),
         _simple.visco_elastic_evaluate: (step_visco_elastic, step_visco_elastic_box),
         _simple.coulomb_evaluate: (step_coulomb, step_coulomb_box),
         _simple.ideal_rolling_evaluate: (step_ideal_rolling, step_ideal_rolling_box)}
