"""Oracles for ``contact_laws.bekker``, written from the equations of its docstrings.

Slow and readable on purpose: scalar Python per wheel, adaptive ``scipy.integrate.quad`` on each
branch of the contact arc, ``scipy.optimize.brentq`` for the steady sinkage.  They share no code
with the kernels (no import from ``contact_laws.bekker``) and none of their numerics (no fixed
rule, no node mirroring, no small-increment series): only the equations.

- :func:`wong_reece_reference`: the Wong–Reece resultants of one wheel (module docstring).
- :func:`steady_state_reference`: the steady sinkage for a load, per slip (``steady_state``).
- :func:`bekker_law_reference`: ``BekkerLaw``'s lam_w and extras for a ContactProblem (the class
  docstring: predicted sinkage, standstill factors, orientation, damping).
"""
from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import integrate, optimize

from contact_laws.kinematics import SLIP_EPS
from contact_laws.soil import Soil

# the guards the module docstring states: θ_m/θ_f = c1 + c2 s held in [0.01, 0.99]; ν = 1/(1 + s)
# with 1 + s floored at 1e-6 (a locked wheel is fully sheared)
RATIO_MIN, RATIO_MAX = 0.01, 0.99
SKID_MIN = 1e-6


def _integrands(z, s, r, b, soil: Soil, beta, rear_ratio, gravity, skid_reversal=False,
                combined_slip=False, grouser_height=0.0, grouser_count=0):
    """Pointwise integrands written directly from the equations (plain math, rear formula as
    published, no node mirroring), for scipy.integrate.quad.

    Issue-15 features, from the module docstring of ``contact_laws.bekker`` ("Features"):
    n = n0 + n1 s (s ≥ 0) or n0 + n2 |s| (s < 0), plus n_β |sin β|; grousers shear at
    r_s = r + h_g and add (N_g/2π) P(θ)/(r_s b) to the longitudinal strength, P the Rankine passive
    thrust b[K_p γ h_g (h + h_g/2) + 2c √K_p h_g] of one grouser whose top is at depth h(θ); skid
    reversal: behind θ_t, cos θ_t = r_s/(r ν), the mobilisation unloads from the value reached
    towards −1 (below −θ_t back towards +1) with j counted from the reversal (Masing), the lateral
    shear planar there; combined slip mobilises one
    1 − exp(−sqrt((j/K)² + (j_y/K_y)²)) along (j, j_y)/|(j, j_y)|."""
    n2 = -soil.n1 if soil.n2 is None else soil.n2
    n = soil.n + (soil.n1 * s if s >= 0 else n2 * -s) + soil.n_beta * abs(math.sin(beta))
    kk = r ** n * (soil.k_c / b + soil.k_phi)
    th_f = math.acos(min(max(1.0 - z / r, 0.0), 1.0))
    th_r = -rear_ratio * th_f
    th_m = min(max(soil.c1 + soil.c2 * s, RATIO_MIN), RATIO_MAX) * th_f
    nu = 1.0 - s if s >= 0 else 1.0 / max(1.0 + s, SKID_MIN)
    c, tphi = soil.cohesion, math.tan(soil.friction_angle)
    tb = math.tan(beta)
    phi = soil.friction_angle
    X_c = math.pi / 4 - phi / 2
    D1 = 1 / math.tan(X_c) + math.tan(X_c + phi)
    D2 = 1 / math.tan(X_c) + (1 / math.tan(X_c)) ** 2 / (1 / math.tan(phi))

    def sigma(t):
        if t >= th_m:
            arg = math.cos(t) - math.cos(th_f)
        else:
            arg = math.cos(th_f - (t - th_r) * (th_f - th_m) / (th_m - th_r)) - math.cos(th_f)
        return kk * max(arg, 0.0) ** n

    def shear(tmax, jj, KK):
        return math.copysign(tmax * -math.expm1(-abs(jj) / KK), jj)

    grousers = grouser_height > 0 and grouser_count > 0
    r_s = r + grouser_height if grousers else r
    K_p = math.tan(math.pi / 4 + phi / 2) ** 2
    th_t = None
    if skid_reversal and s < 0 and r * nu > r_s:
        th_t = math.acos(r_s / (r * nu))
        if th_t >= th_f:
            th_t = None

    def j_from(start, t):
        # ∫ (r_s ω − v cos θ) dt from the start angle, dt = −dθ/ω, v/ω = r ν
        return r_s * (start - t) - r * nu * (math.sin(start) - math.sin(t))

    def j_x(t):
        return j_from(th_f, t)

    def mob(jj):
        return math.copysign(-math.expm1(-abs(jj) / soil.K), jj)

    def mob_x(t):
        """Longitudinal mobilisation: Janosi–Hanamoto on j from θ_f; with skid reversal, behind
        θ_t unloading from the value reached towards −1 (then, below −θ_t, towards +1), with the
        displacement counted from the reversal (Masing's rule)."""
        if th_t is None or t >= th_t:
            return mob(j_x(t))
        m_t = mob(j_x(th_t))
        if combined_slip and tb != 0:     # the combined law's longitudinal value at θ_t
            jj, jy = j_x(th_t), j_y(th_t)
            m_t = -math.expm1(-math.hypot(jj / soil.K, jy / soil.K_y)) * jj / math.hypot(jj, jy)
        if t >= -th_t:
            return m_t + (-1 - m_t) * abs(mob(j_from(th_t, t)))
        m_t2 = m_t + (-1 - m_t) * abs(mob(j_from(th_t, -th_t)))
        return m_t2 + (1 - m_t2) * abs(mob(j_from(-th_t, t)))

    def behind(t):
        return th_t is not None and t < th_t

    def j_y(t):
        return r * nu * (th_f - t) * tb

    def tau_x_max(t):
        tm = c + sigma(t) * tphi
        if grousers:
            hh = r * max(math.cos(t) - math.cos(th_f), 0.0)
            P = b * (K_p * soil.density * gravity * grouser_height * (hh + grouser_height / 2)
                     + 2 * c * math.sqrt(K_p) * grouser_height)
            tm += grouser_count / (2 * math.pi) * P / (r_s * b)
        return tm

    def tau(t):
        jj = j_x(t)
        if behind(t):
            return tau_x_max(t) * mob_x(t)
        if combined_slip and tb != 0:
            jy = j_y(t)
            J = math.hypot(jj, jy)
            if J == 0:
                return 0.0
            return tau_x_max(t) * -math.expm1(-math.hypot(jj / soil.K, jy / soil.K_y)) * jj / J
        return shear(tau_x_max(t), jj, soil.K)

    def tau_y(t):
        jy = j_y(t)
        if combined_slip and tb != 0 and not behind(t):
            jj = j_x(t)
            J = math.hypot(jj, jy)
            if J == 0:
                return 0.0
            return ((c + sigma(t) * tphi) * -math.expm1(-math.hypot(jj / soil.K, jy / soil.K_y))
                    * jy / J)
        return shear(c + sigma(t) * tphi, jy, soil.K_y)

    def bull(t):
        hh = r * max(math.cos(t) - math.cos(th_f), 0.0)
        R_b = D1 * (c * hh + D2 * soil.density * gravity * hh * hh / 2)
        jy = r * nu * (th_f - t) * tb
        return R_b * (r - hh * math.cos(t)) * -math.expm1(-abs(jy) / soil.K_y)

    f = {"F_n": lambda t: r * b * sigma(t) * math.cos(t) + r_s * b * tau(t) * math.sin(t),
         "F_tau": lambda t: r_s * b * tau(t) * math.cos(t),
         "F_c": lambda t: r * b * sigma(t) * math.sin(t),
         "T": lambda t: r_s * r_s * b * tau(t),
         "H_x": lambda t: r_s * b * tau_x_max(t) * math.cos(t),
         "H_y": lambda t: r * b * (c + sigma(t) * tphi),
         "H_T": lambda t: r_s * r_s * b * tau_x_max(t),
         "F_l": lambda t: -r * b * tau_y(t),
         "F_b": lambda t: -math.copysign(1.0, tb) * bull(t) if tb != 0 else 0.0,
         # gross magnitudes: the scale against which the error of a cancelling sum is judged
         "abs_F_tau": lambda t: r * b * abs(tau(t) * math.cos(t)),
         "abs_F_n": lambda t: r * b * (abs(sigma(t) * math.cos(t)) + abs(tau(t) * math.sin(t))),
         "abs_T": lambda t: r * r * b * abs(tau(t)),
         "abs_F_l": lambda t: r * b * abs(tau_y(t)),
         "abs_F_b": lambda t: bull(t) if tb != 0 else 0.0}
    f["abs_F_tau"] = lambda t: r_s * b * abs(tau(t) * math.cos(t))
    f["abs_F_n"] = lambda t: r * b * abs(sigma(t) * math.cos(t)) + r_s * b * abs(tau(t) * math.sin(t))
    f["abs_T"] = lambda t: r_s * r_s * b * abs(tau(t))
    # front bulldozing (a resultant, no integral): b D1 (c z + D2 γ z²/2)
    f["front"] = b * D1 * (c * z + D2 * soil.density * gravity * z * z / 2)
    breaks = sorted({x for x in (th_t, -th_t if th_t is not None else None)
                     if x is not None and th_r < x < th_f and x != th_m})
    return f, (th_r, th_m, th_f, breaks)


def wong_reece_reference(z: float, s: float, r: float, b: float, soil: Soil, beta: float = 0.0,
                         rear_ratio: float = 0.0, lateral: bool = False, bulldozing: bool = False,
                         gravity: float = 9.81, epsrel: float = 1e-10, *, skid_reversal=False,
                         combined_slip=False, front_bulldozing=False, grouser_height=0.0,
                         grouser_count=0) -> dict[str, float]:
    """The resultants of ``contact_laws.bekker.wong_reece`` for one wheel by adaptive ``quad`` on
    each branch: ``F_t = F_tau − F_c, F_tau, F_c, F_n, T, F_l`` and the angles.

    Besides them it returns the gross magnitudes ``abs_F_t, abs_F_tau, abs_F_c, abs_F_n, abs_T,
    abs_F_l`` (the integrals of the absolute values of the terms): where terms cancel (T in skid,
    F_t near zero drawbar pull) an error is judged against them, not against the small net.
    """
    z = max(float(z), 0.0)
    f, (th_r, th_m, th_f, breaks) = _integrands(
        z, float(np.clip(s, -1, 1)), float(r), float(b), soil, float(beta), rear_ratio, gravity,
        skid_reversal, combined_slip and lateral, grouser_height, grouser_count)
    # the branches, split again where skid reversal restarts the displacement (τ jumps there)
    edges = sorted({th_r, th_m, th_f, *breaks})

    def q(g, epsabs=0.0, epsrel=epsrel):
        if th_f <= 0.0:
            return 0.0
        # quad warns when round-off keeps it from epsrel = 1e-10 (saturated shear, a net that
        # cancels); it then stops near 1e-12, far below what the tests compare
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", integrate.IntegrationWarning)
            return sum(integrate.quad(g, lo, hi, epsabs=epsabs, epsrel=epsrel, limit=400)[0]
                       for lo, hi in zip(edges[:-1], edges[1:]))

    # gross magnitudes first (no cancellation, pure relative tolerance); they set the absolute
    # tolerance of the signed integrals, whose net can be ≈ 0 (T in skid, F_t at zero pull).  Being
    # scales, they need few digits (and quad's time goes down by a third)
    rel = max(epsrel, 1e-6)
    out = {k: q(f[k], epsrel=rel) for k in ("abs_F_tau", "abs_F_n", "abs_T")}
    out["abs_F_c"] = q(lambda t: abs(f["F_c"](t)), epsrel=rel)   # σ sin θ < 0 where θ < 0 (rebound)
    out["abs_F_t"] = out["abs_F_tau"] + out["abs_F_c"]
    out["abs_F_l"] = ((q(f["abs_F_l"], epsrel=rel) if lateral else 0.0)
                      + (q(f["abs_F_b"], epsrel=rel) if bulldozing else 0.0))
    for k in ("F_tau", "F_n", "T"):
        out[k] = q(f[k], epsrel * out["abs_" + k])
    out["F_c"] = q(f["F_c"], epsrel * out["abs_F_c"])
    if front_bulldozing:
        out["F_c"] += f["front"]
        out["abs_F_c"] += f["front"]
        out["abs_F_t"] += f["front"]
    out["F_t"] = out["F_tau"] - out["F_c"]
    for k in ("H_x", "H_y", "H_T"):
        out[k] = q(f[k])
    tol_l = epsrel * out["abs_F_l"]
    out["F_l"] = (q(f["F_l"], tol_l) if lateral else 0.0) + (q(f["F_b"], tol_l) if bulldozing else 0.0)
    out.update(theta_f=th_f, theta_m=th_m, theta_r=th_r)
    return out


def normal_load_reference(z: float, s: float, r: float, b: float, soil: Soil,
                          rear_ratio: float = 0.0, epsrel: float = 1e-10, beta: float = 0.0,
                          gravity: float = 9.81, **features) -> float:
    """F_n of :func:`wong_reece_reference` alone (what the root finder needs); ``features``:
    skid_reversal, combined_slip, grouser_height, grouser_count."""
    f, (th_r, th_m, th_f, breaks) = _integrands(max(float(z), 0.0), float(np.clip(s, -1, 1)),
                                                float(r), float(b), soil, beta, rear_ratio,
                                                gravity, **features)
    if th_f <= 0.0:
        return 0.0
    edges = sorted({th_r, th_m, th_f, *breaks})
    branches = tuple(zip(edges[:-1], edges[1:]))
    gross = sum(integrate.quad(f["abs_F_n"], lo, hi, epsabs=0.0, epsrel=epsrel, limit=400)[0]
                for lo, hi in branches)
    return sum(integrate.quad(f["F_n"], lo, hi, epsabs=epsrel * gross, epsrel=epsrel, limit=400)[0]
               for lo, hi in branches)


def steady_state_reference(soil: Soil, r: float, b: float, W: float, slips, rear_ratio: float = 0.0,
                           beta: float = 0.0, lateral: bool = True, bulldozing: bool = False,
                           gravity: float = 9.81, epsrel: float = 1.49e-8,
                           **features) -> dict[str, np.ndarray]:
    """Plain reference for ``contact_laws.bekker.steady_state``: ``quad`` integrals and ``brentq``
    per slip (the sinkage at which the zero-slip-angle F_n equals W, then the forces there with β).

    SciPy's default tolerances (quad epsrel 1.49e-8 on each branch, brentq xtol 2e-12): the
    straightforward implementation a user would write, accurate far below the 0.1 % comparison.
    A load not carried at z = r gives a NaN row.
    """
    rows = []
    for s in np.atleast_1d(np.asarray(slips, dtype=float)):
        s = float(np.clip(s, -1.0, 1.0))

        nf = {k: v for k, v in features.items() if k != "front_bulldozing"}
        if not lateral:
            nf.pop("combined_slip", None)
        beta_n = beta if (lateral or bulldozing or soil.n_beta != 0) else 0.0

        def resid(z):
            return normal_load_reference(z, s, r, b, soil, rear_ratio, epsrel, beta_n, gravity,
                                         **nf) - W

        z_lo, z_hi = 1e-9 * r, float(r)
        if resid(z_hi) < 0.0:
            rows.append((s, math.nan, math.nan, math.nan, math.nan, math.nan))
            continue
        z = optimize.brentq(resid, z_lo, z_hi)
        o = wong_reece_reference(z, s, r, b, soil, beta, rear_ratio, lateral, bulldozing, gravity,
                                 epsrel, **features)
        rows.append((s, z, o["F_t"], o["T"], o["F_n"], o["F_l"]))
    a = np.array(rows, dtype=float).reshape(-1, 6)
    return {"slip": a[:, 0], "sinkage_m": a[:, 1], "drawbar_pull_N": a[:, 2], "torque_Nm": a[:, 3],
            "normal_load_N": a[:, 4], "lateral_force_N": a[:, 5]}


# ------------------------------------------------------------------------------- the law
def smootherstep(x: float) -> float:
    """10x³ − 15x⁴ + 6x⁵ of x clipped to [0, 1] (the law's standstill factor of x = speed/v0)."""
    x = min(max(x, 0.0), 1.0)
    return 10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5


def damping_reference(z: float, r: float, b: float, soil: Soil, zeta: float, damping: float,
                      gravity: float) -> float:
    """c_z = damping + 2ζ sqrt(k W / g) with W(z) = ρ (k_c + b k_φ) √(2r) I_n z^(n+1/2) and
    k = dW/dz (``BekkerLaw.damping_coefficient``), the two shape integrals by quad."""
    n = soil.n
    a = min(max(soil.c1, RATIO_MIN), RATIO_MAX)        # θ_m = c1 θ_f at zero slip
    I_n = integrate.quad(lambda u: (1 - u * u) ** n, 0.0, 1.0, epsabs=0.0, epsrel=1e-13)[0]
    rho = integrate.quad(lambda u: (1 - u * u) ** n, a, 1.0, epsabs=0.0,
                         epsrel=1e-13)[0] / ((1 - a) * I_n)
    z = max(z, 0.0)
    if z == 0.0:
        return damping
    W = rho * (soil.k_c + b * soil.k_phi) * math.sqrt(2 * r) * I_n * z ** (n + 0.5)
    k = (n + 0.5) * W / z
    return damping + 2 * zeta * math.sqrt(k * W / gravity)


def bekker_law_reference(law, p, epsrel: float = 1e-10) -> dict[str, np.ndarray]:
    """lam_w (nw, 6) of ``BekkerLaw.evaluate`` for the ContactProblem ``p``, from its docstring:

        z⁺ = max(z − h v_n, 0),  tan β_C = v_l / sqrt(v_x² + ε²),  Wong–Reece at (z⁺, s, β_C)
        F_t = d f F_tau − sign(v_x) g F_c,   F_n = max(F_n,soil − c_z v_n, 0),   M_l = r F_t − d f T
        lam_w = [F_t, F_l, F_n, 0, M_l, 0] in contact, 0 otherwise

    d = sign of the larger (in size) of v_x and rω, f = smootherstep(sqrt(v_x² + (rω)²)/v0),
    g = smootherstep(|v_x|/v0).  Also returns ``scale`` (nw, 6), the gross magnitude each entry's
    quadrature error is judged against (∫|terms| through the same combination), and the extras
    ``theta_f, theta_m, standstill_factor, damping_coefficient, sinkage_predicted`` and the
    rim point's ``tan_beta``.
    """
    nw = p.nw
    r = np.broadcast_to(np.asarray(p.r, dtype=float), (nw,))
    b = np.broadcast_to(np.asarray(p.b, dtype=float), (nw,))
    soil = law.soil
    lam, scale = np.zeros((nw, 6)), np.zeros((nw, 6))
    ext = {k: np.zeros(nw) for k in ("theta_f", "theta_m", "standstill_factor",
                                     "damping_coefficient", "sinkage_predicted", "tan_beta")}
    for i in range(nw):
        ri, bi = float(r[i]), float(b[i])
        z = max(float(p.z[i]), 0.0)
        v_l, v_n = float(p.u_c[i, 1]), float(p.u_c[i, 2])
        s = min(max(float(p.slip[i]), -1.0), 1.0)
        v_x, V = float(p.v_x[i]), ri * float(p.omega[i])
        z_p = max(z - p.h * v_n, 0.0)
        c_z = damping_reference(z, ri, bi, soil, law.damping_ratio, law.damping, p.gravity)
        f = smootherstep(math.hypot(v_x, V) / law.standstill_speed)
        g = smootherstep(abs(v_x) / law.standstill_speed)
        d = math.copysign(1.0, V if abs(V) >= abs(v_x) else v_x)
        th_f = math.acos(min(max(1.0 - z_p / ri, 0.0), 1.0))
        ext["theta_f"][i] = th_f
        ext["theta_m"][i] = min(max(soil.c1 + soil.c2 * s, RATIO_MIN), RATIO_MAX) * th_f
        ext["standstill_factor"][i] = f
        ext["damping_coefficient"][i] = c_z
        ext["sinkage_predicted"][i] = z_p
        tan_beta = v_l / math.sqrt(v_x * v_x + SLIP_EPS * SLIP_EPS)
        ext["tan_beta"][i] = tan_beta
        if not p.in_contact[i]:
            continue
        beta = math.atan(tan_beta)
        o = wong_reece_reference(z_p, s, ri, bi, soil, beta, law.rear_ratio, law.lateral,
                                 law.bulldozing, p.gravity, epsrel)
        F_t = d * f * o["F_tau"] - math.copysign(g, v_x) * o["F_c"]
        lam[i, 0] = F_t
        lam[i, 1] = o["F_l"]
        lam[i, 2] = max(o["F_n"] - c_z * v_n, 0.0)
        lam[i, 4] = ri * F_t - d * f * o["T"]
        scale_t = f * o["abs_F_tau"] + g * o["abs_F_c"]
        scale[i, :5] = (scale_t, o["abs_F_l"], o["abs_F_n"], 0.0, ri * scale_t + f * o["abs_T"])
    return {"lam_w": lam, "scale": scale, **ext}
