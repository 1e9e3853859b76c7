"""The elastoplastic law's kernels (``_predict_kernel``, ``_advance_kernel``) against oracles
written from the equations of the module docstring of ``contact_laws/elastoplastic.py``.

:func:`oracle_step` is one evaluate + advance, one wheel and one material point at a time, in
plain Python: the velocity field (lattice motion, the compression field δ_WR with its smooth
minimum, the increments), the elastic predictor, the cap and its closed-form return with the
Bekker-calibrated hardening, remoulding, the Mohr–Coulomb band with its hardening m(κ) and radial
return (the consistency equation solved by ``brentq``, not by Newton), the linear interpolation of
σ to the rim, the Wong–Reece sums of the rim stresses, the damping, the front and side-wall berms
(options ``front_bulldozing``, ``bulldozing``: R_f and F_b from Ishigami's D1, D2, F_b by ``quad``)
and G.  It never calls the law's
kernels or helpers; it reads only the law's parameters.  It is compared with the kernel's lam_w, G,
extras and the whole advanced state after one step from random states (synthetic ones, states of
random histories, states recorded in a rocker–bogie run) and edge cases.

Closed forms, independent of the oracle: monotonic loading of the soil points of a wheel at rest is
Bekker's p = (k_c/b + k_φ) z^n, unloading is elastic with the stated k_n and reloading retraces it;
the return mapping lands on the yield surface; a wheel spinning in place has Janosi–Hanamoto's band
stress with j = r(θ_f − θ) and its rim resultants are the Wong–Reece integrals (``scipy.quad``);
G[2, 2] is the derivative of the normal force.

Regression cases of earlier findings kept as properties: inconsistent shapes are refused (the
kernels read without bounds checks), nothing the caller holds is mutated and advance is
deterministic (the evaluate cache is transparent), scalar r and b broadcast, and at deep sinkage the
rim's σ is never interpolated across the soil ring's seam (the kernel once blended the front and the
rear end there).

``@pytest.mark.interp`` tests also run with ``ROVER_SIM_JIT=0`` (the same kernels interpreted),
with fewer random cases.
"""
from __future__ import annotations

import bisect
import math
import zlib
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import integrate
from scipy.optimize import brentq

from contact_laws import _jit
from contact_laws.base import ContactProblem
from contact_laws.elastoplastic import ElastoplasticLaw, ElastoplasticState
from contact_laws.kinematics import slip_angle, slip_ratio
from contact_laws.soil import get_soil

from .conftest import SCENARIOS

TOL = {
    # oracle vs kernel: the same equations in double precision; they differ by libm's last bit
    # (sqrt(1 − x²) vs cos(asin x), the kernel's exact shortcuts), the summation order (the oracle
    # uses math.fsum), the interpolation weight computed in slots vs in x, and brentq vs the
    # kernel's Newton in the shear return (stopped at a remaining error of 1e-16 Δκ).  Worst
    # measured over this module [in brackets, compiled; interpreted: lower]; ~100× headroom.
    "force_rel": 1e-11,      # lam_w / (largest |lam_w| or r b π σ_max, + 1 N): the wrench is a
    #                          difference of such sums (F_t of a stiff soil)          [1.5e-13]
    "G_rel": 1e-11,          # G / (its largest entry + 1 N·s/m)                        [3.8e-13]
    "extras_rel": 1e-11,     # each extra channel / its largest value (σ_max: + k_n r)  [1.1e-13]
    "stress_rel": 1e-11,     # σ, τ (state and rim samples) / (largest stress + stiffness ×
    #                          length, k_n r for σ, k_s K for τ: a length's round-off
    #                          times the stiffness)                                     [5.2e-15]
    "length_rel": 1e-11,     # δ, ζ / r; κ / K (δ_rim is ill-conditioned in x near x = ±r:
    #                          x one rounding apart moves it by ~1e-16 r/√(1 − x²))      [1.1e-13]
    "phase_abs": 1e-12,      # lattice phases [slots], rim angles [rad]                 [4.4e-16]
    # closed forms
    "bekker_rel": 1e-12,     # σ on the virgin curve vs k_b δ^n, of the largest σ: round-off,
    #                          δ being a sum of steps                                   [2.4e-14]
    "elastic_rel": 1e-11,    # σ on the unloading line vs p_c − k_n (ζ − δ), of p_c     [7.9e-14]
    "yield_rel": 1e-10,      # |τ| vs m(κ)(c + σ tanφ) after a plastic step, relative: the
    #                          cancellation in |τ_tr| − k_s Δκ where |τ| ≪ |τ_tr|         [2.2e-12]
    "janosi_rel": 5e-4,      # band stress of a wheel spinning in place vs Janosi–Hanamoto, of
    #                          τ_max: the elastic slip τ/k_s (~3e-4 K) is not plastic    [5e-5]
    "quad_rel": 5e-3,        # lattice sums (N = 96, M = 120) vs quad of the Wong–Reece
    #                          integrals, of F_n: the rectangle rule at the arc's ends   [6e-4]
    "quad_fine_rel": 1e-4,   # the same with N = 800, M = 1200: the sums converge         [9e-6]
    "kz_rel": 0.01,          # G[2,2] vs a one-sided difference of lam_w[2] in v_n: k_z sums
    #                          the soil tangent over x, F_n integrates σ on the rim      [2.4e-3]
}

INTERP = not _jit.ENABLED          # the kernels run interpreted: ~100× slower, fewer cases
SOILS = ("dry_sand", "azimi_2013", "lunar_nominal")
OPTIONS = {                        # every option of the law, one at a time, off its default
    "default": {},
    "rear_ratio": {"rear_ratio": 0.4},
    "entry_precompaction": {"entry_precompaction": 0.004},
    "sharp_peak": {"peak_smoothing": 0.0},
    "damping": {"damping": 150.0, "damping_ratio": 0.0},
    "lattices": {"n_soil": 37, "n_rim": 53},
    "stiff_thin_zone": {"E": 60e6, "nu": 0.45, "zone_depth_ratio": 0.3, "shear_band": 0.02,
                        "remould_length": 1e-3},
    "grousers": {"grouser_height": 0.01, "grouser_count": 20},      # issue 15
    "front_bulldozing": {"front_bulldozing": True, "bulldozing_mobilisation": 0.03},  # issue 15
    "bulldozing": {"bulldozing": True, "rear_ratio": 0.3},                         # side wall
}


# ================================================================================== the oracle
def constants(law: ElastoplasticLaw, b: float) -> SimpleNamespace:
    """The moduli of the module docstring, from the law's parameters (not its methods)."""
    soil = law.soil
    E, nu = law.E, law.nu
    E_oed = E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))    # confined column
    G_shear = E / (2.0 * (1.0 + nu))
    return SimpleNamespace(
        k_n=E_oed / (law.zone_depth_ratio * b),                    # σ = k_n (δ − z_p)
        k_s=G_shear / law.shear_band,                              # Δτ = k_s Δj^e
        k_b=soil.k_c / b + soil.k_phi,                             # Bekker: p = k_b z^n
        n=soil.n, c=soil.cohesion, tan_phi=math.tan(soil.friction_angle), K=soil.K)


def wheel_of(P: ContactProblem, i: int) -> SimpleNamespace:
    """Wheel i of a problem: geometry and the centre velocities (DESIGN §3: v_centre = v_C + ω × r n)."""
    r = float(np.broadcast_to(P.r, (P.nw,))[i])
    b = float(np.broadcast_to(P.b, (P.nw,))[i])
    v_t, v_l, v_n, _, w_l, _ = (float(x) for x in P.u_c[i])
    return SimpleNamespace(r=r, b=b, z=float(P.z[i]), v_t=v_t, v_l=v_l, v_n=v_n, omega=w_l,
                           v_x=v_t + r * w_l, slip=float(P.slip[i]),
                           contact=bool(P.in_contact[i]))


def soil_x(j: int, phase: float, N: int) -> float:
    """x/r of soil point j at lattice phase φ: slot (j + φ) mod N over [−1, 1)."""
    return -1.0 + 2.0 * ((j + phase) % N) / N


def rim_theta(j: int, phase: float, M: int) -> float:
    """θ of rim point j at lattice phase ψ: slot (j + ψ) mod M over [−π/2, π/2)."""
    return -math.pi / 2 + math.pi * ((j + phase) % M) / M


def moved_phases(phi: float, psi: float, v_x: float, omega: float, h: float, r: float,
                 N: int, M: int):
    """Phases after a step: soil back by v_x h, rim back by ω h, each capped (module doc)."""
    dx = min(max(v_x * h / r, -0.45), 0.45)
    dth = min(max(omega * h, -0.45 * math.pi), 0.45 * math.pi)
    return (phi - dx * N / 2) % N, (psi - dth * M / math.pi) % M, dth


class Field:
    """The compression field δ_WR(θ) of the deformation zone at one sinkage and slip (module doc)."""

    def __init__(self, law, r, z_new, slip, d):
        soil = law.soil
        s = min(max(slip, -1.0), 1.0)
        self.r, self.d = r, d
        z = min(z_new, 0.999 * r)
        self.cos_f = 1.0 - z / r
        self.th_f = math.acos(self.cos_f)
        self.th_m = min(max(soil.c1 + soil.c2 * s, 0.05), 0.95) * self.th_f
        self.th_r = -law.rear_ratio * self.th_f
        # without sinkage the zones have no length: Θ stays at 0
        span = self.th_m - self.th_r
        self.slope = (self.th_f - self.th_m) / span if span > 0.0 else 0.0
        self.eps = law.peak_smoothing * self.rim_depth(self.th_m) + 1e-12

    def rim_depth(self, th):
        """δ_rim(θ) = r (cos θ − cos θ_f)."""
        return self.r * (math.cos(th) - self.cos_f)

    def __call__(self, th):
        """δ_WR(θ) = smin(δ_rim(θ), r[cos Θ − cos θ_f]), Θ = θ_f − (dθ − θ_r)(θ_f − θ_m)/(θ_m − θ_r)."""
        Theta = min(max(self.th_f - (self.d * th - self.th_r) * self.slope, 0.0), math.pi)
        a = self.rim_depth(th)
        b = self.r * (math.cos(Theta) - self.cos_f)
        return 0.5 * (a + b - math.sqrt((a - b) ** 2 + self.eps ** 2))


def initial_state(law, P) -> dict:
    """The first state (``_init``'s docstring): soil under a wheel that starts sunk was pressed
    in at rest, virgin-loaded to the rim depth; lattice phases 0; no band stress."""
    N, M = law.n_soil, law.n_rim
    out = {k: [] for k in ("phi", "psi", "z", "delta", "zeta", "sigma", "fresh", "tau", "kappa",
                           "bull", "bull_l")}
    for i in range(P.nw):
        w = wheel_of(P, i)
        cst = constants(law, w.b)
        z = max(w.z, 0.0)
        delta = [w.r * (math.sqrt(1.0 - soil_x(j, 0.0, N) ** 2) - 1.0) + min(z, 0.999 * w.r)
                 for j in range(N)]
        out["delta"].append(delta)
        out["zeta"].append([max(dl, 0.0, law.entry_precompaction) for dl in delta])
        out["sigma"].append([cst.k_b * dl ** cst.n if dl > 0.0 else 0.0 for dl in delta])
        out["fresh"].append([False] * N)
        out["tau"].append([[0.0, 0.0]] * M)
        out["kappa"].append([0.0] * M)
        out["phi"].append(0.0)
        out["psi"].append(0.0)
        out["z"].append(z)
        out["bull"].append(0.0)
        out["bull_l"].append(0.0)
    return {k: np.array(v) for k, v in out.items()}


def shear_return(tau_tr, kappa0, tau_f, cst):
    """Radial return on |τ| ≤ m(κ) τ_f, m(κ) = 1 − exp(−κ/K): (τ, κ, k_st).

    Plastic: |τ| = |τ_tr| − k_s Δκ and |τ| = τ_f m(κ0 + Δκ), solved for |τ| by brentq (the
    function is increasing in |τ|); the tangent is k_s H'/(k_s + H'), H' = τ_f m'(κ) = τ_f e^{−κ/K}/K."""
    t_tr = math.hypot(*tau_tr)
    if not t_tr > tau_f * (1.0 - math.exp(-kappa0 / cst.K)):
        return list(tau_tr), kappa0, cst.k_s
    F = lambda t: t - tau_f * (1.0 - math.exp(-(kappa0 + (t_tr - t) / cst.k_s) / cst.K))
    t = brentq(F, 0.0, t_tr, xtol=1e-14 * t_tr, rtol=1e-15, maxiter=200)
    kappa = kappa0 + (t_tr - t) / cst.k_s
    H = tau_f * math.exp(-kappa / cst.K) / cst.K
    return [tau_tr[0] * t / t_tr, tau_tr[1] * t / t_tr], kappa, cst.k_s * H / (cst.k_s + H)


def ishigami_D(phi):
    """Ishigami's (2007) bulldozing coefficients (D1, D2): D1 = cot X_c + tan(X_c + φ),
    D2 = cot X_c + cot² X_c / cot φ, X_c = π/4 − φ/2 (the soil destructive angle)."""
    X_c = math.pi / 4 - phi / 2
    return (1.0 / math.tan(X_c) + math.tan(X_c + phi),
            1.0 / math.tan(X_c) + (1.0 / math.tan(X_c)) ** 2 / (1.0 / math.tan(phi)))


def front_berm(law, w, z_new, q0, h, g):
    """The berm ahead of the wheel (module doc, Front bulldozing): (q⁺, k_f, elastic).

    R_f(z) = b D1 (c z + D2 γ z²/2) (:func:`ishigami_D`); k_f = R_f/(m z);
    q⁺ = clip(q0 − k_f h v_x, ±R_f)."""
    soil = law.soil
    D1, D2 = ishigami_D(soil.friction_angle)
    gamma = soil.density * g
    R = w.b * D1 * (soil.cohesion * z_new + D2 * gamma * z_new ** 2 / 2)
    k_f = w.b * D1 * (soil.cohesion + D2 * gamma * z_new / 2) / law.bulldozing_mobilisation
    q_tr = q0 - k_f * h * w.v_x
    return min(max(q_tr, -R), R), k_f, -R < q_tr < R


def side_berm(law, w, z_new, q0, h, g):
    """The side-wall berm (module doc, Side-wall bulldozing): (q_l⁺, k_l, elastic).

    F_b(z) = ∫_{θ_r}^{θ_f} D1 (c h + D2 γ h²/2)(r − h cos θ) dθ, h = r(cos θ − cos θ_f), by quad;
    k_l = F_b/(m z); q_l⁺ = clip(q0 − k_l h v_l, ±F_b)."""
    z = min(z_new, 0.999 * w.r)
    if z <= 0.0:
        return 0.0, 0.0, False
    soil = law.soil
    D1, D2 = ishigami_D(soil.friction_angle)
    gamma = soil.density * g
    cos_f = 1.0 - z / w.r
    th_f = math.acos(cos_f)

    def R_b(th):
        d = w.r * (math.cos(th) - cos_f)
        return D1 * (soil.cohesion * d + D2 * gamma * d * d / 2) * (w.r - d * math.cos(th))

    F = integrate.quad(R_b, -law.rear_ratio * th_f, th_f, epsabs=0.0, epsrel=1e-13)[0]
    k_l = F / (law.bulldozing_mobilisation * z)
    q_tr = q0 - k_l * h * w.v_l
    return min(max(q_tr, -F), F), k_l, -F < q_tr < F


def interp_sorted(x, xs, ys):
    """Linear interpolation in x between the two soil points around it; beyond the outermost
    point its value holds (never across the ring seam)."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    k = bisect.bisect_right(xs, x) - 1
    return ys[k] + (ys[k + 1] - ys[k]) * (x - xs[k]) / (xs[k + 1] - xs[k])


def oracle_wheel(law, P, i, S, u_next, g):
    """One wheel of :func:`oracle_step` (S: the state's arrays, row i)."""
    N, M = law.n_soil, law.n_rim
    h = float(P.h)
    w = wheel_of(P, i)
    cst = constants(law, w.b)
    r = w.r
    rw = r * w.omega
    grousers = law.grouser_height > 0 and law.grouser_count > 0
    r_s = r + law.grouser_height if grousers else r
    d = 1.0 if (rw if abs(rw) >= abs(w.v_x) else w.v_x) >= 0.0 else -1.0
    z_new = max(w.z - h * w.v_n, 0.0)
    field = Field(law, r, z_new, w.slip, d)
    phi0, psi0 = float(S["phi"][i]), float(S["psi"][i])
    fresh0, delta0, zeta0 = S["fresh"][i].tolist(), S["delta"][i].tolist(), S["zeta"][i].tolist()
    tau0, kappa0 = S["tau"][i].tolist(), S["kappa"][i].tolist()
    phi1, psi1, dth = moved_phases(phi0, psi0, w.v_x, w.omega, h, r, N, M)
    dz = z_new - float(S["z"][i])

    # ---- soil points: flow increment, remoulding, cap
    delta, zeta, sigma, k_tan, xs = [], [], [], [], []
    for j in range(N):
        x_old, x_new = soil_x(j, phi0, N), soil_x(j, phi1, N)
        th_new = math.asin(x_new)
        fresh = fresh0[j] or abs(x_new - x_old) > 1.0
        if fresh:       # re-enters with the field's compression (before the vertical increment)
            dl, zt = field(th_new) - dz, law.entry_precompaction
        else:           # advected through the field at the new sinkage and slip
            dl = delta0[j] + field(th_new) - field(math.asin(x_old))
            zt = zeta0[j]
        d_plus = max(dl, 0.0)
        if d * th_new < field.th_m and field.rim_depth(th_new) > 0.0 and zt > d_plus:
            ell = h * (abs(w.v_x) + abs(rw - w.v_x * math.cos(th_new)))
            zt = d_plus + (zt - d_plus) * math.exp(-ell / law.remould_length)
        dl = min(dl + dz, field.rim_depth(th_new))          # + the rim's penetration; δ ≤ δ_rim
        p_c = cst.k_b * zt ** cst.n if zt > 0.0 else 0.0
        z_p = zt - p_c / cst.k_n
        sig_tr = cst.k_n * (dl - z_p)
        if sig_tr > p_c:                                     # on the cap: ζ' = δ
            zt = dl
            p_c = cst.k_b * max(dl, 0.0) ** cst.n
        sg = min(max(sig_tr, 0.0), p_c)
        if sg > 0.0:
            on_cap = sg >= p_c * (1.0 - 1e-9)
            kt = (min(cst.n * p_c / zt, cst.k_n) if zt > 0.0 else cst.k_n) if on_cap else cst.k_n
        else:
            kt = 0.0
        delta.append(dl)
        zeta.append(zt)
        sigma.append(sg)
        k_tan.append(kt)
        xs.append(x_new * r)
    k_z = w.b * (2.0 * r / N) * sum(k_tan)
    sigma_max, max_compaction = max(sigma), max(max(zt, 0.0) for zt in zeta)
    order = np.argsort(xs)
    xs_sorted = [xs[k] for k in order]
    sig_sorted = [sigma[k] for k in order]

    # ---- rim points: σ from the soil, band shear
    wq = math.pi / M
    tau, kappa, rows, samples = [], [], [], []
    for j in range(M):
        th, th_old = rim_theta(j, psi1, M), rim_theta(j, psi0, M)
        sr = interp_sorted(r * math.sin(th), xs_sorted, sig_sorted)
        if not (sr > 0.0 and math.cos(th) > field.cos_f):      # above the soil: no band
            tau.append([0.0, 0.0])
            kappa.append(0.0)
            samples.append((th, 0.0, 0.0))
            continue
        if abs(th - th_old) > math.pi / 2:                      # re-entered: a fresh band
            t0, k0 = [0.0, 0.0], 0.0
        else:
            t0, k0 = tau0[j], kappa0[j]
        # grousers (bekker's module docstring, Features): the band slips at the tip circle r_s,
        # and N_g/(2π) grousers per radian add their Rankine passive thrust to the strength
        v_j = r_s * w.omega - w.v_x * math.cos(th + dth / 2)   # at the mid-step angle
        f_in = 1.0 if dth == 0.0 else min(max((field.th_f - d * th) / abs(dth), 0.0), 1.0)
        tau_tr = (t0[0] + cst.k_s * f_in * h * v_j, t0[1] - cst.k_s * f_in * h * w.v_l)
        strength = cst.c + sr * cst.tan_phi
        if grousers:
            depth = r * (math.cos(th) - field.cos_f)
            K_p = math.tan(math.pi / 4 + law.soil.friction_angle / 2) ** 2
            P = w.b * (K_p * law.soil.density * g * law.grouser_height
                       * (depth + law.grouser_height / 2)
                       + 2 * cst.c * math.sqrt(K_p) * law.grouser_height)
            strength += law.grouser_count / (2 * math.pi) * P / (r_s * w.b)
        t, kap, k_st = shear_return(tau_tr, k0, strength, cst)
        tau.append(t)
        kappa.append(kap)
        rows.append((th, sr, t[0], t[1], k_st))
        samples.append((th, sr, t[0]))

    # ---- resultants (Wong–Reece sums), damping, G
    rb = r * w.b
    rsb = r_s * w.b                  # the band's stresses act on the tip circle
    F_n = math.fsum(wq * (rb * s_ * math.cos(th) + rsb * tt * math.sin(th))
                    for th, s_, tt, _, _ in rows)
    F_t = math.fsum(wq * (rsb * tt * math.cos(th) - rb * s_ * math.sin(th))
                    for th, s_, tt, _, _ in rows)
    T = r_s * rsb * math.fsum(wq * tt for _, _, tt, _, _ in rows)
    F_l = rb * math.fsum(wq * tl for _, _, _, tl, _ in rows)
    c_z = law.damping + 2.0 * law.damping_ratio * math.sqrt(k_z * max(F_n, 0.0) / g)
    F_n_out = F_n - c_z * w.v_n
    lam = np.zeros(6)
    G = np.zeros((6, 6))
    q, elastic = 0.0, False
    if w.contact and law.front_bulldozing:          # its force adds to F_t (through the centre)
        q, k_f, elastic = front_berm(law, w, z_new, float(S["bull"][i]), h, g)
        F_t += q
    q_l, elastic_l = 0.0, False
    if w.contact and law.bulldozing:                # the side wall's adds to F_l
        q_l, k_l, elastic_l = side_berm(law, w, z_new, float(S["bull_l"][i]), h, g)
        F_l += q_l
    if w.contact:
        lam[:] = [F_t, F_l, max(F_n_out, 0.0), 0.0, r * F_t - T, 0.0]
        # ∂τ_t = h k_st ∂v_j, v_j = r_s ω_l − (v_t + r ω_l) cos θ; ∂τ_l = −h k_st ∂v_l
        dvj = [(-math.cos(th), r_s - r * math.cos(th)) for th, *_ in rows]   # ∂/∂(v_t, ω_l)
        for col, a in ((0, 0), (4, 1)):
            dFt = rsb * math.fsum(wq * math.cos(th) * h * k * dv[a]
                                  for (th, _, _, _, k), dv in zip(rows, dvj))
            dT = r_s * rsb * math.fsum(wq * h * k * dv[a] for (_, _, _, _, k), dv in zip(rows, dvj))
            G[0, col] = dFt
            G[4, col] = r * dFt - dT
        if elastic:                 # ∂q/∂(v_t, ω_l) = −h k_f (1, r): v_x = v_t + r ω_l
            for row, a in ((0, 1.0), (4, r)):
                G[row, 0] -= a * h * k_f
                G[row, 4] -= a * h * k_f * r
        G[1, 1] = -rb * math.fsum(wq * h * k for *_, k in rows)
        if elastic_l:               # ∂q_l/∂v_l = −h k_l
            G[1, 1] -= h * k_l
        if F_n_out > 0.0:
            G[2, 2] = -(c_z + h * k_z)

    # ---- advance: register the lattices and the sinkage with u_next, reset what crossed a seam
    v_x1 = u_next[i, 0] + r * u_next[i, 4]
    phi2, psi2, _ = moved_phases(phi0, psi0, v_x1, u_next[i, 4], h, r, N, M)
    fresh2 = [abs(soil_x(j, phi2, N) - soil_x(j, phi0, N)) > 1.0 for j in range(N)]
    for j in range(N):
        if fresh2[j]:
            zeta[j], sigma[j] = law.entry_precompaction, 0.0
    for j in range(M):
        if abs(rim_theta(j, psi2, M) - rim_theta(j, psi0, M)) > math.pi / 2:
            tau[j], kappa[j] = [0.0, 0.0], 0.0
    extras = dict(theta_f=field.th_f, theta_m=field.th_m, sigma_max=sigma_max,
                  damping_coefficient=c_z, stiffness_z=k_z, sinkage_predicted=z_new,
                  max_compaction=max_compaction)
    return dict(lam=lam, G=G, extras=extras, delta=delta, zeta=zeta, sigma=sigma, tau=tau,
                kappa=kappa, bull=q, bull_l=q_l, phi=phi2, psi=psi2, z=max(w.z - h * u_next[i, 2], 0.0),
                fresh=fresh2, rim=sorted(samples))


def oracle_step(law, P, S, u_next) -> SimpleNamespace:
    """evaluate + advance of the whole problem by the oracle: lam_w, G, extras and the new state."""
    arrays = initial_state(law, P) if not S.ready else {
        k: np.asarray(getattr(S, k)) for k in ("phi", "psi", "z", "delta", "zeta", "sigma",
                                                "fresh", "tau", "kappa", "bull", "bull_l")}
    u_next = np.asarray(u_next, dtype=float)
    rows = [oracle_wheel(law, P, i, arrays, u_next, max(float(P.gravity), 1e-12))
            for i in range(P.nw)]
    out = SimpleNamespace(lam_w=np.array([w["lam"] for w in rows]),
                          G=np.array([w["G"] for w in rows]),
                          extras={k: np.array([w["extras"][k] for w in rows])
                                  for k in rows[0]["extras"]})
    for k in ("delta", "zeta", "sigma", "tau", "kappa", "bull", "bull_l", "phi", "psi", "z", "fresh",
              "rim"):
        setattr(out, k, np.array([w[k] for w in rows]))
    return out


# ================================================================================ comparison
def _scale(a, floor=0.0):
    return float(np.max(np.abs(a), initial=0.0)) + floor


def compare(law, P, S, u_next, what=""):
    """Kernel (evaluate + advance) and oracle on (P, S, u_next); assert agreement; return the
    kernel's new state (a history continues from it) and the worst errors, per TOL entry."""
    o = law.evaluate(P, S)
    new = law.advance(P, S, u_next, o.lam_w)
    ref = oracle_step(law, P, S, u_next)
    rim = np.stack(law.rim_stresses(P, S), axis=-1)            # (nw, M, 3): θ, σ, τ_t by θ
    err = {}
    rb = np.broadcast_to(np.asarray(P.r, float) * np.asarray(P.b, float), (P.nw,))
    f_scale = max(_scale(ref.lam_w), _scale(np.pi * rb * ref.extras["sigma_max"])) + 1.0
    err["force_rel"] = max(np.abs(o.lam_w - ref.lam_w).max(), np.abs(new.bull - ref.bull).max(),
                           np.abs(new.bull_l - ref.bull_l).max()) / f_scale   # + the berms' state
    err["G_rel"] = np.abs(o.G - ref.G).max() / _scale(ref.G, 1.0)
    r = np.broadcast_to(np.asarray(P.r, float), (P.nw,))
    b = np.broadcast_to(np.asarray(P.b, float), (P.nw,))
    k_n = max(constants(law, float(bi)).k_n * float(ri) for ri, bi in zip(r, b))
    assert set(o.extras) == set(ref.extras), what
    # σ_max is a stress: its round-off includes k_n r × a length's (see stress_rel)
    err["extras_rel"] = max(np.abs(o.extras[k] - v).max()
                            / (_scale(v, 1e-300) + (k_n if k == "sigma_max" else 0.0))
                            for k, v in ref.extras.items())
    k_s = constants(law, 1.0).k_s
    stress = max(_scale(ref.sigma), _scale(ref.tau)) + 1.0
    err["stress_rel"] = max(np.abs(new.sigma - ref.sigma).max() / (stress + k_n),
                            np.abs(new.tau - ref.tau).max() / (stress + k_s * law.soil.K),
                            np.abs(rim[..., 1] - ref.rim[..., 1]).max() / (stress + k_n),
                            np.abs(rim[..., 2] - ref.rim[..., 2]).max() / (stress + k_s * law.soil.K))
    err["phase_abs"] = np.abs(rim[..., 0] - ref.rim[..., 0]).max()          # θ [rad] ≪ 1 slot
    keep = ~ref.fresh            # a re-entered point's δ is never read again
    err["length_rel"] = max((np.abs(new.delta - ref.delta) / r[:, None])[keep].max(initial=0.0),
                            (np.abs(new.zeta - ref.zeta) / r[:, None]).max(),
                            np.abs(new.kappa - ref.kappa).max() / law.soil.K)
    err["phase_abs"] = max(err["phase_abs"], np.abs(new.phi - ref.phi).max(),
                           np.abs(new.psi - ref.psi).max())
    for k, e in err.items():
        assert e <= TOL[k], (what, k, e)
    np.testing.assert_array_equal(new.fresh, ref.fresh, err_msg=what)
    np.testing.assert_array_equal(new.z, ref.z, err_msg=what)
    # exact zeros stay exact: the unused moments, the wheels out of contact
    np.testing.assert_array_equal(o.lam_w == 0.0, ref.lam_w == 0.0, err_msg=what)
    return new, err


# ================================================================================== problems
def make_problem(h, r, b, z, u_c, in_contact=None, g=9.81):
    """A ContactProblem from rim-point velocities u_c (nw, 6), as the integrator builds it."""
    r, b, z = (np.asarray(a, dtype=float) for a in (r, b, z))
    rr = np.broadcast_to(r, z.shape)
    omega = u_c[:, 4]
    v_x = u_c[:, 0] + rr * omega
    v_y = u_c[:, 1] - rr * u_c[:, 3]
    return ContactProblem(h=h, t=0.0, r=r, b=b, z=z,
                          in_contact=z > 0.0 if in_contact is None else in_contact, u_c=u_c,
                          omega=omega, v_x=v_x, v_y=v_y, v_z=u_c[:, 2],
                          slip=slip_ratio(v_x, rr * omega), slip_angle=slip_angle(v_x, v_y),
                          gravity=g)


def random_problem(rng, nw):
    """Random valid wheels: sunk or not, rolling either way, driving or skidding, side-slipping."""
    r = rng.uniform(0.05, 0.4, nw)
    b = rng.uniform(0.03, 0.3, nw)
    z = np.where(rng.random(nw) < 0.2, 0.0, rng.uniform(0.0, 0.5, nw) * r)
    v_x = rng.uniform(-1.0, 1.0, nw) * rng.choice([0.0, 0.01, 1.0], nw)
    omega = v_x / r * rng.uniform(-0.5, 3.0, nw) + rng.normal(0.0, 1.0, nw) * rng.choice([0, 1], nw)
    u_c = np.column_stack([v_x - r * omega, rng.uniform(-0.3, 0.3, nw), rng.uniform(-0.2, 0.2, nw),
                           rng.uniform(-0.1, 0.1, nw), omega, rng.uniform(-0.1, 0.1, nw)])
    return make_problem(float(rng.choice([2.5e-4, 1e-3, 2e-3])), r, b, z, u_c)


def random_state(rng, law, P) -> ElastoplasticState:
    """A synthetic state: any phases, compressions around the rim depth, over-consolidated or
    not, a few fresh points, band stresses on either side of the yield surface."""
    nw, N, M = P.nw, law.n_soil, law.n_rim
    r = np.broadcast_to(np.asarray(P.r, float), (nw,))[:, None]
    phi = rng.uniform(0.0, N, nw)
    x = -1.0 + (2.0 / N) * np.mod(np.arange(N)[None, :] + phi[:, None], N)
    z_st = np.where(rng.random(nw) < 0.8, P.z * rng.uniform(0.98, 1.02, nw),
                    rng.uniform(0.0, 0.4, nw) * r[:, 0])
    rim = r * (np.sqrt(1.0 - x * x) - 1.0) + z_st[:, None]
    delta = rim - np.abs(rng.normal(0.0, 0.02, (nw, N))) * r * rng.choice([0.0, 1.0], (nw, N))
    zeta = np.maximum(delta, 0.0) + rng.exponential(0.01, (nw, N)) * r * rng.choice([0, 1], (nw, N))
    zeta = np.where(rng.random((nw, N)) < 0.05, rng.uniform(0.0, 0.01, (nw, N)), zeta)
    tau = rng.normal(0.0, 3e3, (nw, M, 2))
    kappa = rng.exponential(law.soil.K, (nw, M)) * rng.choice([0.0, 1.0], (nw, M))
    return ElastoplasticState(ready=True, nw=nw, phi=phi, z=z_st,
                              fresh=rng.random((nw, N)) < 0.05, delta=delta, zeta=zeta,
                              sigma=rng.uniform(0.0, 1e4, (nw, N)), psi=rng.uniform(0.0, M, nw),
                              tau=tau, kappa=kappa,
                              bull=rng.normal(0.0, 20.0, nw) * rng.choice([0.0, 1.0], nw),
                              bull_l=rng.normal(0.0, 5.0, nw) * rng.choice([0.0, 1.0], nw))


def _rolling(nw=1, r=0.15, b=0.1, z=0.03, v_x=0.2, omega=None, v_l=0.0, v_n=0.0, h=1e-3):
    omega = v_x / r if omega is None else omega
    u_c = np.tile([v_x - r * omega, v_l, v_n, 0.0, omega, 0.0], (nw, 1))
    return make_problem(h, np.full(nw, r), np.full(nw, b), np.full(nw, z), u_c)


# ================================================================= oracle vs kernel: random
@pytest.mark.interp
@pytest.mark.parametrize("option", sorted(OPTIONS))
@pytest.mark.parametrize("soil_name", SOILS)
def test_random_states_match_oracle(soil_name, option):
    """One evaluate + advance from synthetic random states (every branch: loading and unloading,
    remoulding, fresh points, yielding and elastic band points, seams), and from the initial state."""
    rng = np.random.default_rng(zlib.crc32(f"{soil_name}/{option}".encode()))
    law = ElastoplasticLaw(soil=get_soil(soil_name), **OPTIONS[option])
    for trial in range(2 if INTERP else 3):
        nw = int(rng.integers(1, 4 if INTERP else 5))
        P = random_problem(rng, nw)
        u_next = P.u_c + rng.normal(0.0, 0.01, P.u_c.shape)
        compare(law, P, random_state(rng, law, P), u_next, f"{soil_name}/{option} trial {trial}")
        compare(law, P, law.initial_state(nw), u_next, f"{soil_name}/{option} initial {trial}")


@pytest.mark.parametrize("option", sorted(OPTIONS))
@pytest.mark.parametrize("soil_name", SOILS)
def test_random_histories_match_oracle(soil_name, option):
    """States the law itself produced: random histories (continuous motion, now and then a jump
    to a new problem) run by the kernel, the oracle checking a step every few."""
    rng = np.random.default_rng(zlib.crc32(f"history/{soil_name}/{option}".encode()))
    law = ElastoplasticLaw(soil=get_soil(soil_name), **OPTIONS[option])
    for trial in range(2):
        nw = int(rng.integers(1, 5))
        P = random_problem(rng, nw)
        S = law.initial_state(nw)
        for k in range(int(rng.integers(20, 80))):
            u_next = P.u_c + rng.normal(0.0, 0.01, P.u_c.shape)
            if k % 20 == 19:
                S, _ = compare(law, P, S, u_next, f"{soil_name}/{option} trial {trial} step {k}")
            else:
                S = law.advance(P, S, u_next, law.evaluate(P, S).lam_w)
            if rng.random() < 0.1:
                P = random_problem(rng, nw)
            else:
                z = np.maximum(P.z - P.h * u_next[:, 2], 0.0)
                P = make_problem(P.h, P.r, P.b, z, u_next)


EDGE = {
    "out_of_contact": dict(z=0.0),
    "standstill": dict(v_x=0.0, omega=0.0),
    "creep": dict(v_x=1e-7, omega=2e-7),
    "skid_locked": dict(v_x=0.3, omega=0.0),                 # s = −1
    "skid_30": dict(v_x=0.3, omega=0.3 * 0.7 / 0.15),         # s = −0.3
    "driving_40": dict(v_x=0.2, omega=0.2 / (0.15 * 0.6)),   # s = +0.4
    "spin_in_place": dict(v_x=0.0, omega=3.0),                # s = +1
    "reversing": dict(v_x=-0.25, omega=-0.25 / (0.15 * 0.8)),
    "large_slip_angle": dict(v_x=0.05, v_l=0.4),              # β ≈ 83°
    "sinking_fast": dict(v_n=-0.5, z=0.01),
    "rising": dict(v_n=0.3, z=0.04),
    "deep": dict(z=0.2),                                      # z > r: the z/r cap
    # reversing deep: the rim reaches behind the rearmost soil point, where soil enters loaded
    "deep_seam": dict(z=0.14, v_x=-0.3, omega=-0.3 / (0.15 * 0.7)),
    "phase_clip": dict(v_x=400.0, omega=-3000.0),             # |v| h > 0.45 r: clipped motion
}


@pytest.mark.parametrize("case", sorted(EDGE))
@pytest.mark.parametrize("option", ["default", "rear_ratio", "entry_precompaction", "sharp_peak"])
def test_edge_cases_match_oracle(case, option):
    """Each edge case held for 200 steps from virgin soil (a moving wheel's soil and rim points
    cross the seams of their rings every ~20 steps), the oracle checking a few steps."""
    law = ElastoplasticLaw(soil=get_soil("azimi_2013"), **OPTIONS[option])
    P = _rolling(**EDGE[case])
    S = law.initial_state(1)
    for k in range(200):
        if k in (0, 1, 23, 77, 141, 199):
            S, _ = compare(law, P, S, P.u_c, f"{case}/{option} step {k}")
        else:
            S = law.advance(P, S, P.u_c, law.evaluate(P, S).lam_w)


@pytest.mark.interp
def test_mixed_wheels_and_scalar_geometry():
    """Six wheels in different regimes in one problem; r and b given as scalars (broadcast)."""
    law = ElastoplasticLaw(soil=get_soil("dry_sand"))
    r = 0.125
    omega = np.array([0.0, 1.6, 0.8, -0.8, 3.0, 0.0])
    v_x = np.array([0.0, 0.1, 0.15, -0.1, 0.0, 0.2])
    z = np.array([0.02, 0.025, 0.0, 0.03, 0.02, 0.015])
    u_c = np.column_stack([v_x - r * omega, [0, 0.05, 0, 0, 0, -0.2], [-0.01, 0, 0, 0.01, 0, 0],
                           np.zeros(6), omega, np.zeros(6)])
    P = make_problem(1e-3, r, 0.16, z, u_c)
    assert np.ndim(P.r) == 0
    S = law.initial_state(6)
    for k in range(3 if INTERP else 60):
        if k % 20 == 2:
            S, _ = compare(law, P, S, u_c, f"mixed step {k}")
        else:
            S = law.advance(P, S, u_c, law.evaluate(P, S).lam_w)


@pytest.fixture(scope="module")
def recorded():
    """(problem, state, u_next) of a real rocker–bogie run on flat sand with this law (six wheels,
    settling, then spinning up), every 150th step."""
    from rover_sim.scenario import build, load_scenario
    from rover_sim.testing import record_law

    run = build(load_scenario(SCENARIOS / "rocker_bogie_flat_sand.toml", law="elastoplastic"))
    records = record_law(run.sim, run.q0, run.v0, 1.4, 150)
    return run.sim.law, [(p, s, u) for p, s, u, _ in records]


def test_recorded_rover_states_match_oracle(recorded):
    law, records = recorded
    assert len(records) >= 10 and records[0][0].nw == 6
    for k, (P, S, u_next) in enumerate(records):
        compare(law, P, S, u_next, f"record {k}")
    # the run did what it is meant to exercise: contact, shear, both lattices moved by more than
    # a slot (points have crossed their ring's seam and re-entered)
    P, S, _ = records[-1]
    assert np.all(S.z > 0.01) and np.all(S.kappa.max(axis=1) > 0.0)
    assert np.all(np.minimum(S.phi, law.n_soil - S.phi) > 1.0)
    assert np.all(np.minimum(S.psi, law.n_rim - S.psi) > 1.0)


@pytest.mark.interp
def test_flow_field_is_the_oracle_field():
    """The public ``flow_field`` (the kernels' field function) against :class:`Field`."""
    from contact_laws.elastoplastic import flow_field

    rng = np.random.default_rng(11)
    for soil_name in SOILS:
        soil = get_soil(soil_name)
        law = ElastoplasticLaw(soil=soil, rear_ratio=0.3, peak_smoothing=0.2)
        for _ in range(5):
            r, z, s, d = rng.uniform(0.05, 0.4), 0.0, rng.uniform(-1, 1), rng.choice([-1.0, 1.0])
            z = rng.uniform(0.0, 0.6) * r
            th = rng.uniform(-math.pi / 2, math.pi / 2, (1, 50))
            f, rim = flow_field(th, z, s, r, soil, d=d, rear_ratio=0.3, peak_smoothing=0.2)
            fld = Field(law, r, z, s, d)
            np.testing.assert_allclose(f[0], [fld(t) for t in th[0]], rtol=0, atol=1e-15 * r)
            np.testing.assert_allclose(rim[0], [fld.rim_depth(t) for t in th[0]], rtol=0,
                                       atol=1e-15 * r)


# ============================================================================== closed forms
def _press(law, z_path, h=1e-3, r=0.15, b=0.1, omega=0.0):
    """A wheel at rest (or spinning in place) whose sinkage follows ``z_path`` (from 0, virgin
    soil): yields (z, state after the step) per step."""
    S = law.initial_state(1)
    z = 0.0
    for z_next in z_path:
        P = _rolling(r=r, b=b, z=z, v_x=0.0, omega=omega, v_n=(z - z_next) / h, h=h)
        S = law.advance(P, S, P.u_c, law.evaluate(P, S).lam_w)
        z = float(S.z[0])
        yield z, S


def _soil_rim_depth(law, z, r=0.15):
    """δ_rim at the soil points of a wheel that never moved (phase 0): r(√(1 − x²) − 1) + z."""
    x = -1.0 + 2.0 * np.arange(law.n_soil) / law.n_soil
    return r * (np.sqrt(1.0 - x * x) - 1.0) + z


CONSTITUTIVE = {                 # soils × elastic constants: the calibration holds for any of them
    "azimi_2013": {},                                        # n = 0.8
    "dry_sand": {"E": 30e6, "nu": 0.2},                      # n = 1.1
    "lunar_nominal": {"E": 5e6, "nu": 0.45, "zone_depth_ratio": 0.5},   # n = 1
}


@pytest.mark.interp
@pytest.mark.parametrize("soil_name", sorted(CONSTITUTIVE))
def test_monotonic_loading_is_bekker(soil_name):
    """A soil point loaded monotonically (a wheel at rest pressed in) follows Bekker's curve
    p = (k_c/b + k_φ) δ^n exactly, whatever the elastic constants: the calibration is an identity."""
    law = ElastoplasticLaw(soil=get_soil(soil_name), **CONSTITUTIVE[soil_name])
    k_b = law.soil.k_c / 0.1 + law.soil.k_phi
    path = np.linspace(0.0, 0.03, 16 if INTERP else 61)[1:]
    for z, S in _press(law, path):
        delta = _soil_rim_depth(law, z)
        loaded = delta > 1e-6                 # below ~1e-9 m: σ = k_n δ < p_c (module doc, n < 1)
        expect = k_b * delta[loaded] ** law.soil.n
        # δ is r(√(1 − x²) − 1) + z summed over the steps: its round-off is that of z, not of δ
        np.testing.assert_allclose(S.sigma[0, loaded], expect, rtol=0,
                                   atol=TOL["bekker_rel"] * expect.max())
        assert np.all(S.sigma[0, delta <= 0.0] == 0.0)
        np.testing.assert_allclose(S.zeta[0, loaded], delta[loaded], rtol=0,
                                   atol=TOL["bekker_rel"] * z)


@pytest.mark.interp
@pytest.mark.parametrize("soil_name", sorted(CONSTITUTIVE))
def test_unloading_is_elastic_and_reloading_retraces(soil_name):
    """Load to z1, unload (σ falls on the line of slope k_n = E_oed/H, E_oed = E(1 − ν)/((1 + ν)
    (1 − 2ν)), H = zone_depth_ratio · b, down to no tension), reload (the same line up to the
    previous maximum), then on along Bekker's curve: σ = max(0, k_b Z^n − k_n (Z − δ)), Z the
    largest δ so far."""
    law = ElastoplasticLaw(soil=get_soil(soil_name), **CONSTITUTIVE[soil_name])
    b = 0.1
    E, nu = law.E, law.nu
    k_n = E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu)) / (law.zone_depth_ratio * b)
    k_b = law.soil.k_c / b + law.soil.k_phi
    z1 = 0.02
    n = 10 if INTERP else 40
    dz = 2.0 * k_b * z1 ** law.soil.n / k_n / n     # n steps unload the bottom twice over
    path = np.concatenate([np.linspace(0.0, z1, n)[1:], z1 - dz * np.arange(1, n + 1),
                           z1 - dz * n + dz * np.arange(1, 2 * n + 1)])
    Z = np.full(law.n_soil, -np.inf)
    seen = {"unloaded": 0, "tension_free": 0, "reloaded_past": 0}
    for z, S in _press(law, path):
        delta = _soil_rim_depth(law, z)
        Z = np.maximum(Z, delta)
        on = Z > 1e-6
        p_c = k_b * Z[on] ** law.soil.n
        expect = np.maximum(0.0, p_c - k_n * (Z[on] - delta[on]))
        np.testing.assert_allclose(S.sigma[0, on], expect, rtol=0,
                                   atol=TOL["elastic_rel"] * p_c.max())
        seen["unloaded"] += int(np.sum((expect > 0) & (expect < 0.99 * p_c)))
        seen["tension_free"] += int(np.sum(expect == 0.0))
        seen["reloaded_past"] += int(z > z1 + 1e-9)
    assert all(v > 0 for v in seen.values()), seen


@pytest.mark.interp
def test_return_mapping_lands_on_the_yield_surface():
    """After every step of a rolling wheel that drives, then rolls slower than the ground (the
    band slips back and unloads elastically first): |τ| ≤ m(κ)(c + σ tanφ) at every rim point in
    contact, with equality where κ grew in the step; m(κ) = 1 − exp(−κ/K), σ the rim's normal
    stress (``rim_stresses``)."""
    soil = get_soil("azimi_2013")
    law = ElastoplasticLaw(soil=soil)
    M = law.n_rim
    S = law.initial_state(1)
    z = 0.025
    counts = {"plastic": 0, "elastic": 0}
    for k in range(30 if INTERP else 120):
        # driving, then rolling slightly slower than the ground: near the bottom the band
        # slips back by ~1e-6 m a step, less than its elastic range (|τ|/k_s ~ 1e-5 m)
        spin = 1.3 if k < (15 if INTERP else 60) else 0.99
        P = _rolling(z=z, v_x=0.2, omega=0.2 / 0.15 * spin, v_l=0.02 if spin > 1.0 else 0.0)
        th, sig, _ = (a[0] for a in law.rim_stresses(P, S))
        new = law.advance(P, S, P.u_c, law.evaluate(P, S).lam_w)
        theta = -math.pi / 2 + math.pi * np.mod(np.arange(M) + new.psi[0], M) / M
        order = np.argsort(theta)
        np.testing.assert_allclose(theta[order], th, atol=1e-12)
        t = np.hypot(new.tau[0, order, 0], new.tau[0, order, 1])
        kap = new.kappa[0, order]
        kap_old = S.kappa[0, order] if S.ready else np.zeros(M)
        surf = (1.0 - np.exp(-kap / soil.K)) * (soil.cohesion + sig * math.tan(soil.friction_angle))
        on = sig > 0.0
        assert np.all(t[on] <= surf[on] * (1.0 + TOL["yield_rel"]))
        assert np.all(t[~on] == 0.0)
        grew = on & (kap > kap_old) & (kap_old > 0.0)
        np.testing.assert_allclose(t[grew], surf[grew], rtol=TOL["yield_rel"])
        counts["plastic"] += int(grew.sum())
        counts["elastic"] += int(np.sum(on & (kap == kap_old) & (t < 0.99 * surf)))
        S = new
    assert counts["plastic"] > 0 and counts["elastic"] > 0, counts


def _wong_reece_spin(soil, r, b, z):
    """Wong–Reece resultants (quad) of a wheel spinning in place on soil pressed in at rest:
    σ(θ) = k_b (r(cos θ − cos θ_f))^n, τ(θ) = (c + σ tanφ)(1 − exp(−j/K)), j = r(θ_f − θ)."""
    th_f = math.acos(1.0 - z / r)
    k_b = soil.k_c / b + soil.k_phi
    sig = lambda th: k_b * max(r * (math.cos(th) - math.cos(th_f)), 0.0) ** soil.n
    tau = lambda th: ((soil.cohesion + sig(th) * math.tan(soil.friction_angle))
                      * (1.0 - math.exp(-r * (th_f - th) / soil.K)))
    q = lambda f: integrate.quad(f, -th_f, th_f, epsabs=0.0, epsrel=1e-12, limit=200)[0]
    F_n = r * b * q(lambda th: sig(th) * math.cos(th) + tau(th) * math.sin(th))
    F_t = r * b * q(lambda th: tau(th) * math.cos(th) - sig(th) * math.sin(th))
    T = r * r * b * q(tau)
    return F_n, F_t, T, sig, tau


@pytest.mark.parametrize("lattice", [
    pytest.param({}, marks=pytest.mark.interp, id="default"),
    pytest.param({"n_soil": 800, "n_rim": 1200}, id="fine")])
def test_spinning_in_place_is_janosi_and_wong_reece(lattice):
    """A wheel pressed in at rest, then spun in place (v_x = 0: the soil is not moved, σ stays
    Bekker's): the band stress of each rim point is Janosi–Hanamoto's with the rim's travel since
    it entered the soil, j = r(θ_f − θ), and the wrench is the Wong–Reece integral of σ and τ over
    the arc (scipy quad), converging with the lattices."""
    soil = get_soil("azimi_2013")
    law = ElastoplasticLaw(soil=soil, **lattice)
    r, b, z, omega, h = 0.15, 0.1, 0.02, 5.0, 2e-3
    S = law.initial_state(1)
    P = _rolling(r=r, b=b, z=z, v_x=0.0, omega=omega, h=h)
    th_f = math.acos(1.0 - z / r)
    for _ in range(int(2.2 * th_f / (omega * h)) + 1):    # every rim point in contact entered it
        S = law.advance(P, S, P.u_c, law.evaluate(P, S).lam_w)
    o = law.evaluate(P, S)
    th, sig, tau = (a[0] for a in law.rim_stresses(P, S))
    F_n, F_t, T, sig_wr, tau_wr = _wong_reece_spin(soil, r, b, z)
    on = sig > 0.0
    tau_max = (soil.cohesion + sig.max() * math.tan(soil.friction_angle))
    janosi = ((soil.cohesion + sig[on] * math.tan(soil.friction_angle))
              * (1.0 - np.exp(-r * (th_f - th[on]) / soil.K)))
    assert np.abs(tau[on] - janosi).max() <= TOL["janosi_rel"] * tau_max
    tol = TOL["quad_rel" if not lattice else "quad_fine_rel"]
    lam = o.lam_w[0]
    assert abs(lam[2] - F_n) <= tol * F_n, (lam[2], F_n)
    assert abs(lam[0] - F_t) <= tol * F_n, (lam[0], F_t)
    assert abs((r * lam[0] - lam[4]) - T) <= tol * r * F_n, (r * lam[0] - lam[4], T)


@pytest.mark.interp
def test_normal_stiffness_is_the_derivative_of_the_normal_force():
    """G[2, 2] = −h ∂F_n/∂z (no damping): against a one-sided difference of lam_w[2] in v_n on
    the loading side (sinking: the cap tangent), for a wheel resting on soil it pressed in."""
    for soil_name in sorted(CONSTITUTIVE):
        law = ElastoplasticLaw(soil=get_soil(soil_name), damping_ratio=0.0)
        h, z = 1e-3, 0.02
        P0 = _rolling(z=z, v_x=0.0, omega=0.0, h=h)
        S = law.advance(P0, law.initial_state(1), P0.u_c, law.evaluate(P0, law.initial_state(1)).lam_w)
        eps = 1e-4                                        # m/s: the sinkage moves by h ε = 0.1 µm
        P1 = _rolling(z=z, v_x=0.0, omega=0.0, h=h, v_n=-eps)
        o0, o1 = law.evaluate(P0, S), law.evaluate(P1, S)
        fd = (o1.lam_w[0, 2] - o0.lam_w[0, 2]) / (-eps)
        assert abs(o0.G[0, 2, 2] - fd) <= TOL["kz_rel"] * abs(fd), (soil_name, o0.G[0, 2, 2], fd)


# ============================================================================ regression cases
@pytest.mark.interp
def test_inconsistent_shapes_are_refused():
    """The kernels read without bounds checks; a state of another wheel count, or a u_next of the
    wrong shape, is an error, not a wild read."""
    law = ElastoplasticLaw(soil=get_soil("dry_sand"))
    P3, P2 = _rolling(nw=3), _rolling(nw=2)
    S3 = law.advance(P3, law.initial_state(3), P3.u_c, law.evaluate(P3, law.initial_state(3)).lam_w)
    with pytest.raises(ValueError):
        law.evaluate(P2, S3)
    with pytest.raises(ValueError):
        law.advance(P3, S3, P3.u_c[:2], np.zeros((3, 6)))
    with pytest.raises(ValueError):
        law.advance(P3, S3, P3.u_c[:, :5], np.zeros((3, 6)))


@pytest.mark.interp
def test_inputs_untouched_and_advance_deterministic():
    """advance reuses the arrays of the evaluate it follows; nothing the caller holds (problem,
    old state, the LawOutput) changes, and advance without the matching evaluate gives the same
    state bit for bit."""
    rng = np.random.default_rng(3)
    # soil re-enters pre-compacted: the seam resets change what the rear points carried
    law = ElastoplasticLaw(soil=get_soil("dry_sand"), entry_precompaction=0.004)
    P = random_problem(rng, 3)
    # and a wheel fast enough that points of both lattices cross their seams in every step
    fast = _rolling(v_x=2.0, omega=25.0, h=2e-3, z=0.03)
    P = make_problem(2e-3, np.append(P.r, fast.r), np.append(P.b, fast.b),
                     np.append(P.z, fast.z), np.vstack([P.u_c, fast.u_c]))
    S = law.initial_state(4)
    for _ in range(80):              # the fast wheel's soil has passed under it (> 100 slots)
        S = law.advance(P, S, P.u_c, law.evaluate(P, S).lam_w)
    arrays = lambda obj: {k: np.array(v, copy=True) for k, v in vars(obj).items()
                          if isinstance(v, np.ndarray)}
    before_P, before_S = arrays(P), arrays(S)
    o = law.evaluate(P, S)
    lam, G = o.lam_w.copy(), o.G.copy()
    u_next = P.u_c + 0.05
    new = law.advance(P, S, u_next, o.lam_w)
    again = law.advance(P, S, u_next, o.lam_w)         # no cache: recomputed
    for k, v in arrays(P).items():
        np.testing.assert_array_equal(v, before_P[k])
    for k, v in arrays(S).items():
        np.testing.assert_array_equal(v, before_S[k])
    np.testing.assert_array_equal(o.lam_w, lam)
    np.testing.assert_array_equal(o.G, G)
    for k, v in arrays(new).items():
        np.testing.assert_array_equal(v, getattr(again, k))
    # the step did reset points: soil re-entered the ring where it had been remoulded
    assert np.any(new.fresh[3] & (S.zeta[3] != law.entry_precompaction))


def test_deep_sinkage_rim_stress_not_blended_across_the_seam():
    """Reversing at z = 0.93 r, the rim reaches behind the rearmost soil point, where soil enters
    loaded; the rim's σ there is that point's (constant beyond the lattice), not a blend with
    the point at the other end of the ring (the kernel did that once: the oracle cases
    ``deep_seam`` check it step by step; this one says that the case is reached)."""
    law = ElastoplasticLaw(soil=get_soil("azimi_2013"))
    P = _rolling(**EDGE["deep_seam"])
    S = law.initial_state(1)
    reached = 0
    for k in range(120):
        o = law.evaluate(P, S)
        th, sig, _ = (a[0] for a in law.rim_stresses(P, S))
        S_new = law.advance(P, S, P.u_c, o.lam_w)
        x_min = -1.0 + 2.0 * (S_new.phi[0] % 1.0) / law.n_soil     # the rearmost soil point
        behind = (np.sin(th) < x_min) & (np.cos(th) > 1.0 - P.z[0] / 0.15)
        j_min = int(np.argmin(np.mod(np.arange(law.n_soil) + S_new.phi[0], law.n_soil)))
        if behind.any() and S_new.sigma[0, j_min] > 0.0:
            reached += 1
            np.testing.assert_allclose(sig[behind], S_new.sigma[0, j_min], rtol=1e-12)
        S = S_new
    assert reached > 10
