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

Status codes: 0 ok, 1 singular M̃ or Schur complement (the caller raises ``LinAlgError``).
"""
from __future__ import annotations

import numpy as np

from contact_laws._jit import njit
from contact_laws._linalg import (chol, chol_backward, chol_forward, dot, factor,  # noqa: F401
                                  fsolve, lu, lu_solve)

# Dense factorisations and substitutions: contact_laws._linalg (shared with the coulomb law).


@njit
def _eps(S):
    """1e-10 × the mean |diagonal| (≥ 1e-12): the regularisation of redundant rows."""
    n = S.shape[0]
    d = 0.0
    for i in range(n):
        d += abs(S[i, i])
    return 1e-10 * max(d / n, 1e-12)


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
    X[:, 0] = r
    X[:, 1:] = A_J.T
    fsolve(Mt, kind, piv, X)
    dv[:] = X[:, 0]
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
    A_c[:nJ] = A_J
    b_c[:nJ] = b_J
    for k in range(nc_w):
        A_c[nJ + k] = A_w[cand[k]]
        b_c[nJ + k] = target[cand[k] // 6, cand[k] % 6]
    X = np.empty((n, 1 + n_c))             # M̃⁻¹ [r, A_cᵀ]
    X[:, 0] = r
    X[:, 1:] = A_c.T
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
        dv[:] = X[:, 0]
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
    Mr[:, :] = Mt[::-1, ::-1]
    if not chol(Mr):
        return False
    m = nw6 + nJ + 1
    Y = np.empty((n, m))                   # columns: A_wᵀ, A_Jᵀ, r, rows reversed
    for k in range(nw6):
        Y[:, k] = A_w[sel[k], ::-1]
    Y[:, nw6:nw6 + nJ] = A_J.T[::-1]
    Y[:, m - 1] = r[::-1]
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
    W[:, :] = YtY[:nw6, :nw6]
    dv_free = np.empty((n, 1))
    dv_free[:, 0] = Y[:, m - 1]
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


# ---------------------------------------------------------------------------------- actuation
# One row of the actuation plan per joint an actuator or joint row touches (integrator
# ``Simulator._actuation``): ops[k] = [kind, i_v, i_q, i_q2, row, cmd]; vals[k] = [gain, limit,
# multiplier, value].  ``cmd_val[cmd]`` is the command's schedule value, evaluated in Python.
OP_MIMIC, OP_HOLD, OP_SPEED, OP_TORQUE = 0, 1, 2, 3


@njit
def actuate(q, v, cmd_val, h, alpha, ops, vals, f, D, b_J):
    """f, D (servo damping, implicit) and the targets b_J of the mimic and constant-hold rows."""
    for j in range(f.shape[0]):
        f[j] = 0.0
        D[j] = 0.0
    for k in range(ops.shape[0]):
        kind, iv, iq, iq2, row, cmd = ops[k, 0], ops[k, 1], ops[k, 2], ops[k, 3], ops[k, 4], ops[k, 5]
        if kind == OP_MIMIC:      # φ = q_j − m q_k − offset decays by (1 − α) per step
            phi = q[iq] - vals[k, 2] * q[iq2] - vals[k, 3]
            b_J[row] = -alpha * phi / h
        elif kind == OP_HOLD:     # a constant position: rate 0 + α (θ* − θ)/h
            b_J[row] = 0.0 + alpha * (vals[k, 3] - q[iq]) / h
        elif kind == OP_SPEED:    # τ = k (ω* − v), saturated at the limit (then not implicit)
            gain, limit = vals[k, 0], vals[k, 1]
            tau = gain * (cmd_val[cmd] - v[iv])
            if abs(tau) >= limit:
                f[iv] += limit if tau > 0.0 else -limit
            else:
                f[iv] += tau
                D[iv] += gain
        else:                     # OP_TORQUE
            f[iv] += cmd_val[cmd]
