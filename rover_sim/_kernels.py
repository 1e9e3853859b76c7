"""Compiled kernels of the linearly implicit step (:mod:`rover_sim.integrator`, DESIGN §4).

They compute exactly what the NumPy path of :class:`~rover_sim.integrator.Simulator` computes,
with loops instead of a few dozen small-array NumPy calls (each 1–3 µs at n = 20):

    M̃ = M + h D − h Σ_i A_iᵀ G_i A_i                 (A_i: the 6 rows of wheel i in A_w)
    r = h (f − c + A_wᵀ λ_w)
    X = M̃⁻¹ [r, A_Jᵀ],   S = A_J X_A + ε I,   μ = S⁻¹ (b_J − A_J (v + X_r)),   Δv = X_r + X_A μ
    u_{k+1} = A_w (v + Δv),   λ_applied = λ_w + G (u_{k+1} − u_c),   τ = f − D Δv

and, for a law that asks for the step's dynamics, the Delassus operator
``W = A_w P`` with ``P = F A_wᵀ − F A_Jᵀ S⁻¹ A_J F A_wᵀ`` (``F = M̃⁻¹``) and ``u_free``.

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

# ----------------------------------------------------------------------- dense linear algebra


@njit
def chol(A):
    """In place: the lower triangle of A becomes L with A = L Lᵀ.  False if A is not PD."""
    n = A.shape[0]
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    return True


@njit
def chol_solve(L, B):
    """In place B ← (L Lᵀ)⁻¹ B, B (n, m)."""
    n, m = B.shape
    for c in range(m):
        for i in range(n):
            s = B[i, c]
            for k in range(i):
                s -= L[i, k] * B[k, c]
            B[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = B[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * B[k, c]
            B[i, c] = s / L[i, i]


@njit
def lu(A, piv):
    """In place LU with partial pivoting (P A = L U, unit L below the diagonal); False if singular."""
    n = A.shape[0]
    for j in range(n):
        p = j
        amax = abs(A[j, j])
        for i in range(j + 1, n):
            if abs(A[i, j]) > amax:
                amax, p = abs(A[i, j]), i
        piv[j] = p
        if amax == 0.0:
            return False
        if p != j:
            for k in range(n):
                A[j, k], A[p, k] = A[p, k], A[j, k]
        inv = 1.0 / A[j, j]
        for i in range(j + 1, n):
            A[i, j] *= inv
            lij = A[i, j]
            if lij != 0.0:
                for k in range(j + 1, n):
                    A[i, k] -= lij * A[j, k]
    return True


@njit
def lu_solve(A, piv, B):
    """In place B ← A⁻¹ B from :func:`lu`'s factors, B (n, m)."""
    n, m = B.shape
    for j in range(n):
        p = piv[j]
        if p != j:
            for c in range(m):
                B[j, c], B[p, c] = B[p, c], B[j, c]
    for c in range(m):
        for i in range(n):
            s = B[i, c]
            for k in range(i):
                s -= A[i, k] * B[k, c]
            B[i, c] = s
        for i in range(n - 1, -1, -1):
            s = B[i, c]
            for k in range(i + 1, n):
                s -= A[i, k] * B[k, c]
            B[i, c] = s / A[i, i]


@njit
def factor(A, symmetric, piv):
    """Cholesky if ``symmetric`` and PD (returns 1), else LU (2); 0 if singular.  In place."""
    if symmetric:
        W = A.copy()
        if chol(W):
            A[:, :] = W
            return 1
    return 2 if lu(A, piv) else 0


@njit
def fsolve(A, kind, piv, B):
    if kind == 1:
        chol_solve(A, B)
    else:
        lu_solve(A, piv, B)


@njit
def _eps(S):
    """1e-10 × the mean |diagonal| (≥ 1e-12): the regularisation of redundant rows."""
    n = S.shape[0]
    d = 0.0
    for i in range(n):
        d += abs(S[i, i])
    return 1e-10 * max(d / n, 1e-12)


@njit
def small_solve(S, g):
    """x = (S + ε I)⁻¹ g by LU (S is modified); None-free: returns (x, ok)."""
    n = S.shape[0]
    e = _eps(S)
    for i in range(n):
        S[i, i] += e
    piv = np.empty(n, np.int64)
    x = g.copy().reshape(n, 1)
    ok = lu(S, piv)
    if ok:
        lu_solve(S, piv, x)
    return x[:, 0], ok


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
def add_G(Mt, A_w, G, sup, nsup, h):
    """M̃ −= h Σ_i A_iᵀ G_i A_i on wheel i's support columns.  Returns whether every G_i is symmetric."""
    nw = G.shape[0]
    sym = True
    GA = np.empty((6, A_w.shape[1]))
    for i in range(nw):
        ns = nsup[i]
        for a in range(6):
            for b in range(a + 1, 6):
                if G[i, a, b] != G[i, b, a]:
                    sym = False
        # GA = G_i A_i on the support columns
        for a in range(6):
            for c in range(ns):
                col = sup[i, c]
                s = 0.0
                for b in range(6):
                    s += G[i, a, b] * A_w[6 * i + b, col]
                GA[a, c] = s
        for c1 in range(ns):
            j1 = sup[i, c1]
            for c2 in range(ns):
                j2 = sup[i, c2]
                s = 0.0
                for a in range(6):
                    s += A_w[6 * i + a, j1] * GA[a, c2]
                Mt[j1, j2] -= h * s
    return sym


@njit
def add_AwT_lam(r, A_w, lam_w, h):
    """r += h A_wᵀ λ_w."""
    m, n = A_w.shape
    lam = lam_w.ravel()
    for k in range(m):
        lk = lam[k]
        if lk != 0.0:
            hl = h * lk
            for j in range(n):
                r[j] += A_w[k, j] * hl


@njit
def joint_solve(Mt, kind, piv, r, A_J, b_J, v, dv, mu):
    """Δv and μ of the joint rows: X = M̃⁻¹ [r, A_Jᵀ], Schur complement, back-substitution."""
    n = Mt.shape[0]
    nJ = A_J.shape[0]
    X = np.empty((n, 1 + nJ))
    for i in range(n):
        X[i, 0] = r[i]
        for k in range(nJ):
            X[i, 1 + k] = A_J[k, i]
    fsolve(Mt, kind, piv, X)
    if nJ == 0:
        for i in range(n):
            dv[i] = X[i, 0]
        return True
    S = np.empty((nJ, nJ))
    g = np.empty(nJ)
    for a in range(nJ):
        s = b_J[a]
        for i in range(n):
            s -= A_J[a, i] * (v[i] + X[i, 0])
        g[a] = s
        for b in range(nJ):
            t = 0.0
            for i in range(n):
                t += A_J[a, i] * X[i, 1 + b]
            S[a, b] = t
    x, ok = small_solve(S, g)
    if not ok:
        return False
    for a in range(nJ):
        mu[a] = x[a]
    for i in range(n):
        s = X[i, 0]
        for a in range(nJ):
            s += X[i, 1 + a] * x[a]
        dv[i] = s
    return True


@njit
def finish(A_w, v, dv, u_c, lam_w, G, use_G, f, D, u_next, lam_out, tau):
    """u_{k+1} = A_w (v + Δv);  λ_applied = λ_w + G (u_{k+1} − u_c);  τ = f − D Δv."""
    m, n = A_w.shape
    nw = m // 6
    for k in range(m):
        s = 0.0
        for j in range(n):
            s += A_w[k, j] * (v[j] + dv[j])
        u_next[k // 6, k % 6] = s
    for i in range(nw):
        for a in range(6):
            s = lam_w[i, a]
            if use_G:
                for b in range(6):
                    s += G[i, a, b] * (u_next[i, b] - u_c[i, b])
            lam_out[i, a] = s
    for j in range(n):
        tau[j] = f[j] - D[j] * dv[j]


@njit
def kkt_plain(M, nle, f, D, h, A_w, u_c, lam_w, G, use_G, sup, nsup, A_J, b_J, v,
              dv, mu, u_next, lam_out, tau):
    """The whole step without law rows (integrator ``_kkt``, ``rows is None``).  Status code."""
    n = M.shape[0]
    Mt = np.empty((n, n))
    r = np.empty(n)
    assemble(M, nle, f, D, h, Mt, r)
    sym = True
    if use_G:
        sym = add_G(Mt, A_w, G, sup, nsup, h)
    add_AwT_lam(r, A_w, lam_w, h)
    piv = np.empty(n, np.int64)
    kind = factor(Mt, sym, piv)
    if kind == 0:
        return 1
    if not joint_solve(Mt, kind, piv, r, A_J, b_J, v, dv, mu):
        return 1
    finish(A_w, v, dv, u_c, lam_w, G, use_G, f, D, u_next, lam_out, tau)
    return 0


@njit
def kkt_rows(M, nle, f, D, h, A_w, u_c, lam_w, G, use_G, sup, nsup, A_J, b_J, v,
             mask, target, unilateral, dv, mu, mu_w, u_next, lam_out, tau):
    """The step with a constraint law's rows (integrator ``_solve_rows``): the Schur complement
    of every candidate row (joint rows, then the masked rows of A_w in row order) is built once;
    a wheel whose unilateral row would pull is released with all its rows and the active rows
    solved again.  ``mu`` gets the joint-row impulses, ``mu_w`` (nw, 6) the law-row impulses;
    ``lam_out`` includes ``mu_w / h``.  Status code."""
    n = M.shape[0]
    nw = mask.shape[0]
    nJ = A_J.shape[0]
    Mt = np.empty((n, n))
    r = np.empty(n)
    assemble(M, nle, f, D, h, Mt, r)
    sym = True
    if use_G:
        sym = add_G(Mt, A_w, G, sup, nsup, h)
    add_AwT_lam(r, A_w, lam_w, h)
    piv = np.empty(n, np.int64)
    kind = factor(Mt, sym, piv)
    if kind == 0:
        return 1
    cand = np.empty(6 * nw, np.int64)
    nc_w = 0
    for i in range(nw):
        for a in range(6):
            if mask[i, a]:
                cand[nc_w] = 6 * i + a
                nc_w += 1
    n_c = nJ + nc_w
    A_c = np.empty((n_c, n))
    b_c = np.empty(n_c)
    for a in range(nJ):
        A_c[a, :] = A_J[a, :]
        b_c[a] = b_J[a]
    for k in range(nc_w):
        A_c[nJ + k, :] = A_w[cand[k], :]
        b_c[nJ + k] = target[cand[k] // 6, cand[k] % 6]
    X = np.empty((n, 1 + n_c))
    for i in range(n):
        X[i, 0] = r[i]
        for k in range(n_c):
            X[i, 1 + k] = A_c[k, i]
    fsolve(Mt, kind, piv, X)
    S_c = np.empty((n_c, n_c))
    g_c = np.empty(n_c)
    for a in range(n_c):
        s = b_c[a]
        for i in range(n):
            s -= A_c[a, i] * (v[i] + X[i, 0])
        g_c[a] = s
        for b in range(n_c):
            t = 0.0
            for i in range(n):
                t += A_c[a, i] * X[i, 1 + b]
            S_c[a, b] = t
    wheel_on = np.ones(nw, np.bool_)
    idx = np.empty(n_c, np.int64)
    for _ in range(nw + 1):
        n_s = 0
        for k in range(n_c):
            if k < nJ or wheel_on[cand[k - nJ] // 6]:
                idx[n_s] = k
                n_s += 1
        for i in range(n):
            dv[i] = X[i, 0]
        for k in range(6 * nw):
            mu_w.ravel()[k] = 0.0
        if n_s:
            S = np.empty((n_s, n_s))
            g = np.empty(n_s)
            for a in range(n_s):
                g[a] = g_c[idx[a]]
                for b in range(n_s):
                    S[a, b] = S_c[idx[a], idx[b]]
            x, ok = small_solve(S, g)
            if not ok:
                return 1
            for i in range(n):
                s = dv[i]
                for a in range(n_s):
                    s += X[i, 1 + idx[a]] * x[a]
                dv[i] = s
            for a in range(n_s):
                k = idx[a]
                if k < nJ:
                    mu[k] = x[a]
                else:
                    c = cand[k - nJ]
                    mu_w[c // 6, c % 6] = x[a]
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
    finish(A_w, v, dv, u_c, lam_w, G, use_G, f, D, u_next, lam_out, tau)
    for i in range(nw):
        for a in range(6):
            lam_out[i, a] += mu_w[i, a] / h
    return 0


@njit
def dyn_build(M, nle, f, D, h, A_w, A_J, b_J, v, Mt, piv, dv_free, P, mu_free, mu_P, W, u_free):
    """The step's Delassus operator (integrator ``_Dynamics``).  ``Mt`` and ``piv`` keep the
    factorisation of M̃ for the final solve.  Returns the factor kind (1 Cholesky, 2 LU) or 0."""
    n = M.shape[0]
    nw6 = A_w.shape[0]
    nJ = A_J.shape[0]
    r = np.empty(n)
    assemble(M, nle, f, D, h, Mt, r)
    kind = factor(Mt, True, piv)
    if kind == 0:
        return 0
    X = np.empty((n, 1 + nw6 + nJ))
    for i in range(n):
        X[i, 0] = r[i]
        for k in range(nw6):
            X[i, 1 + k] = A_w[k, i]
        for k in range(nJ):
            X[i, 1 + nw6 + k] = A_J[k, i]
    fsolve(Mt, kind, piv, X)
    for i in range(n):
        dv_free[i] = X[i, 0]
        for k in range(nw6):
            P[i, k] = X[i, 1 + k]
    if nJ:
        S = np.empty((nJ, nJ))
        rhs = np.empty((nJ, 1 + nw6))
        for a in range(nJ):
            s = b_J[a]
            for i in range(n):
                s -= A_J[a, i] * (v[i] + X[i, 0])
            rhs[a, 0] = s
            for k in range(nw6):
                t = 0.0
                for i in range(n):
                    t += A_J[a, i] * X[i, 1 + k]
                rhs[a, 1 + k] = -t
            for b in range(nJ):
                t = 0.0
                for i in range(n):
                    t += A_J[a, i] * X[i, 1 + nw6 + b]
                S[a, b] = t
        e = _eps(S)
        for a in range(nJ):
            S[a, a] += e
        piv_s = np.empty(nJ, np.int64)
        if not lu(S, piv_s):
            return 0
        lu_solve(S, piv_s, rhs)
        for a in range(nJ):
            mu_free[a] = rhs[a, 0]
            for k in range(nw6):
                mu_P[a, k] = rhs[a, 1 + k]
        for i in range(n):
            s = dv_free[i]
            for a in range(nJ):
                s += X[i, 1 + nw6 + a] * rhs[a, 0]
            dv_free[i] = s
            for k in range(nw6):
                t = P[i, k]
                for a in range(nJ):
                    t += X[i, 1 + nw6 + a] * rhs[a, 1 + k]
                P[i, k] = t
    for a in range(nw6):
        for b in range(nw6):
            s = 0.0
            for i in range(n):
                s += A_w[a, i] * P[i, b]
            W[a, b] = s
    for a in range(nw6):
        for b in range(a + 1, nw6):
            s = 0.5 * (W[a, b] + W[b, a])
            W[a, b] = s
            W[b, a] = s
    for a in range(nw6):
        s = 0.0
        for i in range(n):
            s += A_w[a, i] * (v[i] + dv_free[i])
        u_free[a // 6, a % 6] = s
    return kind


@njit
def dyn_finish(dv_free, P, mu_free, mu_P, h, lam_w, A_w, v, f, D, dv, mu, u_next, tau):
    """Δv = Δv_free + P (h λ_w), μ likewise, u_{k+1}, τ: the step of a law that used the operator."""
    n, m = P.shape
    lam = lam_w.ravel()
    for i in range(n):
        s = dv_free[i]
        for k in range(m):
            s += P[i, k] * (h * lam[k])
        dv[i] = s
    for a in range(mu.shape[0]):
        s = mu_free[a]
        for k in range(m):
            s += mu_P[a, k] * (h * lam[k])
        mu[a] = s
    for k in range(m):
        s = 0.0
        for j in range(n):
            s += A_w[k, j] * (v[j] + dv[j])
        u_next[k // 6, k % 6] = s
    for j in range(n):
        tau[j] = f[j] - D[j] * dv[j]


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
