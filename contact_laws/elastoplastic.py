r"""Elastoplastic wheel–soil law with stress history (DESIGN §5.5, seed 000 in spirit).

Seed 000 (Azimi, Kövecses & Angeles, IEEE T-RO 29(5) 2013) proposes a velocity field for the soil
near the contact patch, driven by the wheel's generalized velocities, and incremental stress
updates from an elastoplastic constitutive relation; only its abstract and introduction are
available, so everything below is this project's own model built from that description and
standard (critical-state) soil plasticity.  It is *not* a reimplementation of the paper.

Geometry and symbols (as in :mod:`contact_laws.bekker`)
--------------------------------------------------------
θ is measured at the wheel centre from the downward vertical, positive forward (direction of
travel); x = r sin θ the horizontal position in a frame moving with the wheel centre; z the sinkage.

    θ_f = arccos(1 − z/r)     θ_m = (c1 + c2 s) θ_f     θ_r = −rear_ratio · θ_f
    rim depth below the virgin surface     δ_rim(θ) = r (cos θ − cos θ_f)

Two families of material points, per wheel (state arrays (nw, N) and (nw, M))
-------------------------------------------------------------------------------
* ``N`` **soil points** (ground-attached, Lagrangian): a uniform lattice over x ∈ [−r, r] that is
  advected backwards by the wheel's forward motion, ``Δx = −v_x h``.  It is a ring buffer: a point
  leaving the window at the rear is dropped and re-enters at the front as virgin soil (or with the
  ``entry_precompaction`` of a rut), so the stress history is exact (no numerical diffusion of
  the peak stress that an Eulerian grid with interpolated advection would have).  Each holds the
  normal (compaction) state: the effective compression δ and the hardening variable ζ.
  Point j sits at slot p_j = (j + φ) mod N, x/r = −1 + 2 p_j / N; a step moves the phase by
  φ ← (φ − clip(v_x h / r, ±0.45) N/2) mod N.  A point whose x jumps by more than r in a step has
  crossed the seam: it re-enters (``fresh``) with δ = δ_WR at its new position and the new
  sinkage (below; δ_WR − Δz before the vertical increment) and ζ = ``entry_precompaction``.
* ``M`` **rim points** (wheel-attached): a uniform lattice of angles that turns with the wheel,
  ``Δθ = −ω h``, also a ring buffer: θ_j = −π/2 + (π/M)((j + ψ) mod M),
  ψ ← (ψ − clip(ω h, ±0.45π) M/π) mod M; a point whose θ jumps by more than π/2 re-enters with
  τ = κ = 0.  Each holds the state of the thin shear band of soil the rim
  entrains: the interface shear stress τ = (τ_t, τ_l) and the accumulated plastic shear
  displacement κ.  Rim stresses are integrated on this lattice as Wong–Reece do (Forces, below).

Velocity field (the kinematic input; DESIGN: "driven by the wheel's generalized velocities")
--------------------------------------------------------------------------------------------
The wheel centre moves with (v_x, v_y, v_z) and spins with ω.  The rim point at θ moves with

    v_rim = (v_x − rω cos θ,  v_y,  v_z − rω sin θ)          (x forward, y lateral, z up)

1. *Shear band.*  A thin band of soil is entrained by the rim; its shear deformation rate is the
   velocity of the rim relative to the soil at rest below, along the rim tangent and laterally:

       v_j = rω − v_x cos θ,      v_jl = −v_l

   integrated on the rim points (the band travels with the rim), Δj = f_in v_j h with v_j at the
   mid-step angle θ + ωh/2 (θ the end-of-step angle, ωh clipped as the lattice's step), and
   f_in = clip((θ_f − dθ)/|ωh|, 0, 1): a point that enters the soil during the step slips over
   its part in contact only.  In steady rolling
   this integrates exactly to Wong–Reece's j(θ) = r[(θ_f − θ) − (1 − s)(sin θ_f − sin θ)] and to
   Ishigami's j_y, because it *is* the displacement of the rim element since it entered the soil.
   The soil is taken at rest horizontally (as Wong–Reece do); vertically it follows the rim (the
   columns below are compressed, item 2), so the centre's vertical velocity v_z shears nothing:
   pressing a wheel straight down mobilises no rim shear.  Laterally the rim point at θ slides
   with v_y + r(ω_t cos θ + ω_n sin θ), which is v_l of C at θ = 0; the band uses v_l at every θ:
   the roll and yaw parts would need the moments M_t, M_n, which this law (like ``bekker``) does
   not return, and leaving them out keeps the wrench at C exactly dissipative.
2. *Compression of the deformation zone.*  Below the band, soil in the zone of depth H under the rim
   is compressed by the rim's normal motion.  Following Wong & Reece's (1967) flow observations
   under driven rigid wheels, the zone splits at the dividing angle θ_m into a forward-flow zone
   (θ > θ_m: soil pushed down and forward; it follows the rim, the compression is the rim depth)
   and a backward-flow zone (θ < θ_m: soil entrained backwards and extruded out of the rear, the
   compression decreases towards the exit).  θ_m = (c1 + c2 s)θ_f is where Wong & Reece saw the
   two zones meet (and the stress peak), so the soil's c1, c2 place the boundary.  The compression
   field of the zone, steady in the wheel frame for given (z, s), is

       δ_WR(θ) = smin( δ_rim(θ),  r[cos Θ(θ) − cos θ_f] ),   Θ = θ_f − (θ − θ_r)(θ_f − θ_m)/(θ_m − θ_r)

   (the second branch maps the rear zone onto the front one, as the Wong–Reece rear branch does),
   with a smooth minimum ``smin(a, b) = (a + b − sqrt((a − b)² + ε²))/2``, ε = ``peak_smoothing``
   × δ_rim(θ_m) + 1e-12 m: the flow does not switch direction abruptly, so there is no kink at θ_m.  Θ is
   clipped to [0, π] (beyond the mapped rear zone the rear branch is r(1 − cos θ_f)); the sinkage
   to z ≤ 0.999 r and θ_m/θ_f to [0.05, 0.95] (both zones keep a length).  For a wheel travelling
   backwards θ is replaced by dθ, d = ±1 the sign of the larger of rω and v_x in magnitude (+1 at
   a tie): the zones mirror at once, as in ``bekker``.  A soil
   point receives *increments*: its advection through the flow field at the current sinkage and
   slip plus the rim's vertical penetration (δ_rim = r cos θ − r + z moves by exactly Δz),

       Δδ = δ_WR(x_new; z_new, s) − δ_WR(x_old; z_new, s) + (z_new − z_old),     δ ≤ δ_rim always

   (the zone cannot be compressed more than the rim penetrates).  A change of slip therefore
   changes the field that new increments are drawn from, not the compression already stored: the
   soil already under the wheel keeps its history and the new flow pattern is established as soil
   passes through the patch — the dynamic slip–sinkage of seed 000 comes from this memory.  A
   wheel at rest receives only Δz: pure, symmetric pressure–sinkage, no flow zones.  A wheel that
   sinks while rolling compresses the whole patch by Δz, the backward-flow zone included, so its
   sinkage settles over a travel of a few contact lengths (≈ 0.5 m for the seed-000 wheel), not
   instantly.

Constitutive relation (on the rim–soil interface plane: normal stress σ, shear stress τ)
-------------------------------------------------------------------------------------------
Yield surface: **Mohr–Coulomb on the interface plane, closed by a compression cap**

    f_s = |τ| − m(κ) (c + σ tan φ) ≤ 0,        f_c = σ − p_c(ζ) ≤ 0

Why Mohr–Coulomb and not Drucker–Prager: the model carries the traction on one known plane (the
rim), not a full stress tensor, and on a known failure plane Mohr–Coulomb *is* the strength law
(c + σ tan φ, the same envelope Janosi–Hanamoto and Wong–Reece use, so c and φ of the preset mean
what they mean there).  Drucker–Prager is the smooth cone for a 3-D tensor when the failure plane
is unknown; it would need the out-of-plane stresses and an extra matching convention (inner/outer
cone) for c, φ.  The cap is needed because soft soil yields in compression long before it fails
in shear (compaction, the Bekker curve).

Elasticity (linear, about the current plastic state):

    σ = k_n (δ − z_p),   k_n = E_oed / H,   E_oed = E (1 − ν)/((1 + ν)(1 − 2ν)),  H = zone_depth_ratio·b
    Δτ = k_s Δj^e,       k_s = G / t_s,     G = E / (2(1 + ν)),                   t_s = shear_band

(one-dimensional confined column for the compression zone: the oedometric modulus; simple shear
of the band for the interface).

Hardening of the cap, calibrated to Bekker: with the total compression on the virgin path ζ
(the hardening variable), p_c(ζ) = (k_c/b + k_φ) ζ^n and the plastic part of it
z_p(ζ) = ζ − p_c(ζ)/k_n.  Monotonic confined loading then gives *exactly* σ = (k_c/b + k_φ) δ^n, the
Bekker curve of the same preset, for any elastic constants: the calibration is an identity, not
a fit.  Unloading is elastic with slope k_n (the Wong 2008 §2.4 repetitive-loading picture: a
steep, almost vertical unloading line), reloading runs up the same line to p_c and then continues
on the Bekker curve.  (For n < 1, z_p(ζ) < 0 for ζ < (k_b/k_n)^{1/(1−n)} ~ 1e-9 m with the defaults;
σ is capped at p_c there, harmless.)

Shear hardening: m(κ) = 1 − exp(−κ/K), i.e. strength is mobilised with plastic shear
displacement.  With k_s ≫ (c + σ tan φ)/K the monotonic shear response is τ = (c + σ tanφ)(1 −
exp(−j/K)), Janosi–Hanamoto, again by construction.  Isotropic hardening: on slip reversal the
band unloads elastically and then slides the other way at the mobilised strength (no creep at
rest: a parked wheel is held by the elastic band, with the stiffness k_s, up to the MC limit).

Remoulding in the backward-flow zone: soil entrained into the backward-flow zone is sheared at
failure and loses its over-consolidation (critical-state reasoning: heavily sheared soil tends to
the state that corresponds to its current compression).  Its hardening variable relaxes towards
its current compression, ζ ← δ⁺ + (ζ − δ⁺) exp(−ℓ/L_r) where ζ > δ⁺, with ℓ = |Δx| + |Δj| =
h(|v_x| + |rω − v_x cos θ|) the distance the soil has been moved and sheared in the step and
L_r = ``remould_length``, at the points where dθ < θ_m and δ_rim > 0; δ⁺ = max(δ, 0) with δ the
compression after the flow increment and before the vertical one Δz (soil that the flow carries
out of the zone dilates back to its virgin state, while a rim that rises unloads it elastically
like anywhere else: remoulding never pushes the wheel).  σ then follows the virgin
curve down, not the stiff unloading line.  No flow, no remoulding: a wheel at rest (or a soil
point outside the backward-flow zone) unloads elastically and keeps its memory.

Return mapping (stable at any step; h = 1–2 ms used in the tests):
* Cap: elastic predictor σ_tr = k_n(δ − z_p(ζ)); if σ_tr > p_c(ζ) the consistency condition
  σ = p_c(ζ') with z_p(ζ') is solved in closed form, ζ' = δ (a consequence of the calibration), so
  the return is exact for any increment; then σ = clip(σ_tr, 0, p_c) (no tension).
* Shear: predictor τ_tr = τ + k_s Δj; if |τ_tr| > m(κ)(c + σ tan φ) a radial return in the
  (τ_t, τ_l) plane with Δκ from  |τ_tr| − k_s Δκ = (c + σ tanφ) m(κ + Δκ)  (g convex decreasing: Newton
  from Δκ = 0 converges monotonically, quadratically: after a step u the error left is
  ≤ C u², C = τ_f/(2K²k_s) (g''/2|g'|); the code stops when C u² ≤ 1e-16 Δκ, at most ``_NEWTON``
  = 8 steps.  k_s ≫ H' makes the first nearly exact: two steps at millisecond steps, three on a
  large slip increment (Δj ~ 0.2 K, where two left τ off the surface by 1e-9 τ_f)).
* The two surfaces interact only through σ in f_s, and f_c does not depend on τ, so the staggered
  return (cap, then shear with the new σ) is the exact two-surface return, not an approximation.

Grousers (issue 15; ``grouser_height`` h_g, ``grouser_count`` N_g, as in ``bekker``'s module
docstring, Features, after Irani, Bauer & Warkentin 2011 and Wong's shearing surface through the
lug tips): the band slips at the tip circle, v_j = (r + h_g) ω − v_x cos θ, its stresses act
on it (r_s b and r_s² b in the shear resultants), and the N_g/(2π) grousers per radian add the
Rankine passive thrust P = b[K_p γ h_g (h + h_g/2) + 2c√K_p h_g] of a grouser whose top is at
depth h = r(cos θ − cos θ_f) to the band's strength, P N_g/(2π r_s b).  h_g = 0 or N_g = 0 is
the smooth wheel bit for bit.  The other issue-15 features of ``bekker`` are here by
construction (shear state, reversal, one limit on (τ_t, τ_l)) or do not apply (n(s)), except
front bulldozing, which is a switch (below).

Front bulldozing (issue 15; ``front_bulldozing``, as in ``bekker``: the passive earth pressure of
the soil pushed ahead of a sinking or locked wheel over its width, Ishigami 2007 after Bekker 1960
/ Hegedus, X_c = π/4 − φ/2, D1 = cot X_c + tan(X_c + φ), D2 = cot X_c + cot² X_c tan φ):

    R_f(z) = b D1 (c z + D2 γ z²/2),    γ = ρ g

Here it is material state, like the band: the berm ahead of the wheel is a one-dimensional
elastic–perfectly-plastic element whose force on the wheel along t, q, builds with the travel of
the wheel centre and is capped by the passive resistance at the current sinkage,

    q⁺ = clip(q − k_f h v_x,  −R_f(z⁺),  R_f(z⁺)),     k_f = R_f(z) / (m z) = b D1 (c + D2 γ z/2) / m

with m = ``bulldozing_mobilisation`` the travel, as a fraction of the sinkage (the berm's
height), that mobilises the full passive pressure (0.04: loose sand's wall movement for the
passive state is of order a few per cent of the wall height; the value commonly tabulated after
Clough & Duncan 1991 for loose sand, not checked against the original here).  So a wheel that
travels forward meets −R_f, as ``bekker``'s, one that stops keeps the berm's force (it holds, as
the band does: no fade at standstill is needed, the sign follows the travel's history), one that
backs off unloads it elastically over m z and then builds a berm behind.  q adds to F_t (the
resultant of a normal pressure on the rim passes through the centre: no soil torque), so r q to
the moment at C; a wheel out of contact, or at z⁺ = 0, has none.  In G, while the element is
elastic, ∂q/∂v_t = −h k_f and ∂q/∂ω_l = −h k_f r (v_x = v_t + r ω_l), symmetric and negative:
dissipative; R_f's dependence on z is held fixed, as σ's is.

Side-wall bulldozing (``bulldozing``, as ``bekker``'s: the soil pushed sideways by the wheel's side
wall when it slips laterally, Ishigami 2007 after Bekker 1960 / Hegedus), with h(θ) = r(cos θ −
cos θ_f) the depth of the rim at θ:

    F_b(z) = ∫_{θ_r}^{θ_f} D1 (c h + D2 γ h²/2) (r − h cos θ) dθ      (8-point Gauss–Legendre)

the same element as the front berm, laterally: its force on the wheel along l, q_l⁺ = clip(q_l −
k_l h v_l, ±F_b(z⁺)), k_l = F_b/(m z) with the same m, v_l the lateral velocity of C (the band's).
``bekker`` mobilises each angle's share by 1 − exp(−|j_y|/K_y) of the steady lateral shear
displacement and applies it with the sign of β; here the berm builds with the lateral travel and
keeps its force when the wheel stops sliding.  Saturated, the two are the same F_b (tests).
q_l adds to F_l; in G, while elastic, ∂q_l/∂v_l = −h k_l.

Forces (same wrench and convention as every law, DESIGN §3): σ of the soil points is
interpolated linearly in x to the rim points (constant beyond the outermost soil point, never
across the ring seam); a rim point touches the soil where that σ > 0 and cos θ > cos θ_f (τ = κ = 0
elsewhere), and with w = π/M

    F_n = r b Σ w (σ cos θ + τ_t sin θ) − c_z v_n      F_t = r b Σ w (τ_t cos θ − σ sin θ)
    T   = r² b Σ w τ_t                                   F_l = r b Σ w τ_l
    lam_w = [F_t, F_l, max(F_n, 0), 0, r F_t − T, 0]       (0 for a wheel not in contact)

The forces are those of the state *predicted at the end of the step* with the current velocities
(z⁺ = z − h v_n, points moved by h·v), as :mod:`contact_laws.bekker` does, so that with
G = ∂lam_w/∂u_c the step applies the end-of-step force to first order (Baraff–Witkin):

    G[2,2] = −(c_z + h ∂F_n/∂z),   ∂F_n/∂z = b Σ_soil k_tan Δx   (∂δ/∂z = 1, Δx = 2r/N, over σ > 0;
             k_tan = min(n p_c/ζ, k_n) on the cap, σ ≥ p_c (1 − 1e-9); k_n inside)
    G[{0,4,1},{0,4,1}]  from the shear tangent k_st (elastic k_s, elastoplastic k_s H'/(k_s + H'),
             H' = τ_f exp(−κ/K)/K): ∂τ_t/∂v_j = ∂τ_l/∂v_jl = h k_st, with ∂v_j/∂v_t = −cos θ,
             ∂v_j/∂ω_l = r(1 − cos θ), ∂v_jl/∂v_l = −1 (v_x = v_t + r ω_l); σ, f_in and the
             mid-step rotation are held fixed

and the damping c_z = ``damping`` + 2 ζ_d sqrt(k_z F_n / g) (ζ_d = ``damping_ratio``, the same
Hunt–Crossley-like form as ``bekker``, so the two laws are compared with the same numerical
damping).

State update.  ``advance`` commits the stress state predicted by ``evaluate`` (the one whose forces,
linearised by G, were applied over the step; it is recomputed if ``advance`` is called without the
matching ``evaluate``, with the same result) and registers the material-point lattices and the
sinkage with the end-of-step velocities ``u_next``.  The mismatch between the two (an O(h Δv)
shift of the stored field) does not accumulate: the next increment is a field difference from the
registered positions, so the sum over steps telescopes to the true path up to h·(v_end − v_start).
``advance`` never mutates its inputs, and is deterministic (the cache of the last ``evaluate`` is a
pure optimisation).

Implementation (``contact_laws._jit``).  ``evaluate`` / ``advance`` run two loop kernels,
``_predict_kernel`` (the prediction, the wrench, G, the extras and the rim samples: one pass per
wheel over its N soil and M rim points) and ``_advance_kernel`` (the registration with ``u_next``
and the seam resets, in place on the predicted arrays, which nobody else holds).  Numba compiles
them; with ``ROVER_SIM_JIT=0`` the same functions run interpreted (slowly, for debugging).  There
is no second implementation: ``tests/test_elastoplastic_oracle.py`` checks the kernels against
slow per-point oracles written from the equations above, and against closed forms.  The kernels
skip only work whose result is exactly known: the shear return of rim points off the soil
(τ = κ = 0), the Newton iterations of elastic ones (Δκ = 0), cos 0, 0ⁿ, fmod of a lattice
position that needs no wrapping.

What is inherited from Wong–Reece, and what is not
--------------------------------------------------
In steady rolling the model reduces to Wong–Reece by construction, up to the smoothing at θ_m and
the discretisation: the cap is calibrated to Bekker, the band hardening is Janosi–Hanamoto, the
band kinematics give Wong–Reece's j, and the flow zones are placed with the soil's c1, c2 (the
rear zone uses the same mapping as Wong–Reece's rear branch).  So the steady-state agreement the
tests show (sinkage +5 %, torque +3 %, drawbar pull within 0.9 N) is a consistency check of the
implementation, not an independent validation.  What the elastoplastic formulation adds is
everything away from the steady state: stress history on material points (elastic unloading
and reloading of a resting wheel, pre-compacted soil via ``entry_precompaction``), sinkage that
responds to a change of slip over the travel needed to renew the soil under the wheel, a smooth
(semi-elliptical) normal stress, a band that holds a parked wheel elastically, and inputs that
are the wheel's generalized velocities only (slip enters only through c1 + c2 s).

Assumptions and limitations
---------------------------
* Plane (x, z) kinematics per wheel; lateral motion shears the band and, with ``bulldozing``,
  loads the side-wall berm (no lateral soil flow under the wheel); yaw rate ignored in the band's
  slip.
* The flow-zone boundary θ_m uses the instantaneous slip (through c1, c2); the zone's stored
  compression and the band's stresses carry the history.
* No rut memory between wheels or passes (the terrain is not deformed); soil enters virgin or with
  a uniform ``entry_precompaction``.
* Spinning in place (v_x = 0, s = 1) gets no flow-zone relief (the soil points do not move):
  excavation by a spinning wheel is not represented.
* A wheel reversing direction mirrors the flow zones at once (d = ±1, as ``bekker``).
* Velocities are kept per step below one lattice cell per step by construction (|v| h < r, the
  window half-width; far above any rover speed at millisecond steps).

What to check against the full paper
------------------------------------
The form of its velocity field (whether the soil velocity decays with depth, the assumed flow
zones and how they depend on slip) and whether it needs Wong–Reece's c1, c2 at all; the
constitutive relation it calls "appropriate already existing" (Drucker–Prager cap? modified
Cam-clay?) and its parameters for the comparison soil; how the stress field is mapped to the rim;
its exit angle/rebound; its reported time constant of the dynamic slip–sinkage and the
normal-stress distributions, against ours (tests/test_elastoplastic.py records them).

Defaults of the extra constants and where they come from
--------------------------------------------------------
* E = 10 MPa, ν = 0.3: loose sand (Bowles, *Foundation Analysis and Design*, 5th ed., table 2-8:
  loose sand E ≈ 10–25 MPa, ν ≈ 0.2–0.4); the lower end because the soil under a wheel is at low
  confinement.  Read from ``soil.extras['E']``, ``['nu']`` when the preset gives them.
* H = 1.0·b: the depth of the pressure bulb under a loaded strip of width b where the vertical
  stress is still about half the surface pressure (Boussinesq; Wong §2.1 on the depth of the
  deformation zone ∝ contact width).  ``soil.extras['zone_depth_ratio']``.
* t_s = 5 mm: a shear band ~10–20 grain diameters of sand; only its ratio to K matters (it must
  keep the elastic slip ≪ K).  ``soil.extras['shear_band']``.
* L_r = 0.05 mm (``remould_length``): a fraction of a sand grain diameter, i.e. remoulding is
  effectively immediate once soil is moved in the backward-flow zone.  It must satisfy
  k_n L_r |dδ/dℓ| ≪ σ (the stress lag of the remoulding behind the virgin curve): 0.5 mm left the
  rear zone ~20 kPa short and the wheel 45 % too deep; 0.05 mm is within 2 % of the limit L_r → 0.
* ``peak_smoothing`` = 0.3: the flow reverses over ±30 % of the peak compression around θ_m.  It
  rounds the stress peak (tests: the discrete curvature at the peak is a third to a fifth of
  Wong–Reece's kink on the same grid) at the price of +2…5 % sinkage against Wong–Reece.  These two
  are the knobs a comparison with measured stress distributions would fit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _jit
from ._linalg import copy1, copy2, copy3, gauss_legendre_01
from .base import (MODE_EXPLICIT, SC_SLIP, SC_Z, SC_ZR, SC_ZU, ContactLaw, ContactProblem, LawKernel,
                   LawOutput, ParameterError, check_int, check_range, param, register)
from .soil import Soil, earth_pressure, require_soil

__all__ = ["ElastoplasticLaw", "ElastoplasticState", "flow_field"]

_RATIO_MIN, _RATIO_MAX = 0.05, 0.95   # θ_m/θ_f kept inside the arc (both zones have length)
_Z_MAX = 0.999                        # z/r cap: θ_f < π/2, the window x ∈ [−r, r] holds the arc
_NEWTON = 8                           # at most, Newton steps of the shear return (2–3 are taken)
_NEWTON_RTOL = 1e-16                  # its stop: the error left (C u², module doc) below this × Δκ


@dataclass(frozen=True)
class ElastoplasticState:
    """Per-wheel material-point state; every advance returns new arrays, none is mutated.

    Soil points (nw, N): ``delta`` effective compression of the deformation zone [m], ``zeta``
    hardening variable [m] (compression on the virgin path at the current preconsolidation
    p_c = k_b ζ^n), ``sigma`` normal stress [Pa], ``fresh`` points that re-entered the window (no
    old position).  ``phi`` (nw,) lattice phase [slots], ``z`` (nw,) sinkage at which the state is
    registered [m].  Rim points (nw, M): ``tau`` (nw, M, 2) band shear stress (t, l) [Pa],
    ``kappa`` plastic shear displacement [m]; ``psi`` (nw,) phase [slots].  ``bull`` (nw,) the
    force of the soil heaped in front of the wheel on it along t [N] (``front_bulldozing``; 0
    without), ``bull_l`` (nw,) that of the soil pushed by its side wall, along l [N]
    (``bulldozing``).  ``ready`` is False until the first evaluate sees the wheel geometry
    (``initial_state`` only knows nw).
    """

    ready: bool = False
    nw: int = 0
    phi: Any = None
    z: Any = None
    fresh: Any = None
    delta: Any = None
    zeta: Any = None
    sigma: Any = None
    psi: Any = None
    tau: Any = None
    kappa: Any = None
    bull: Any = None
    bull_l: Any = None


def flow_field(theta, z, s, r, soil: Soil, d=1.0, rear_ratio=0.0, peak_smoothing=0.3):
    """Compression field δ_WR(θ) [m] of the deformation zone and the rim depth δ_rim (module doc).

    ``theta`` (nw, k) [rad]; ``z`` [m], ``s`` [-], ``r`` [m], ``d`` (±1, direction of travel) scalars
    or (nw,).  Negative values: not reached by the rim.  Public for tests and plots; no state.
    Computed by the kernels' own field function (``_zone``, ``_field_at``).
    """
    theta = np.ascontiguousarray(np.atleast_2d(np.asarray(theta, dtype=float)))
    nw = theta.shape[0]
    z, s, r, d = (np.array(np.broadcast_to(np.asarray(a, dtype=float), (nw,))) for a in (z, s, r, d))
    return _flow_field_kernel(theta, z, s, r, d, float(soil.c1), float(soil.c2),
                              float(rear_ratio), float(peak_smoothing))


@register("elastoplastic")
@dataclass(frozen=True)
class ElastoplasticLaw(ContactLaw):
    """Elastoplastic soil with stress history on advected material points (module docstring)."""

    soil: Soil = param(None, "", "soil parameters (from the scenario); extras E, nu, "
                                 "zone_depth_ratio, shear_band override the defaults below")
    E: float = param(10e6, "Pa", "Young's modulus of the soil (loose sand, Bowles table 2-8)")
    nu: float = param(0.3, "-", "Poisson's ratio of the soil")
    zone_depth_ratio: float = param(1.0, "-", "depth H of the compression zone as a multiple of b")
    shear_band: float = param(0.005, "m", "thickness t_s of the rim-entrained shear band")
    remould_length: float = param(5e-5, "m", "travel + shear over which backward-flow soil is remoulded")
    peak_smoothing: float = param(0.3, "-", "width of the flow-zone transition at θ_m / peak compression")
    rear_ratio: float = param(0.0, "-", "exit angle θ_r = −rear_ratio·θ_f of the flow field, 0..0.9")
    entry_precompaction: float = param(0.0, "m", "hardening ζ of soil entering the window (0 = virgin)")
    n_soil: int = param(96, "-", "soil material points per wheel over x ∈ [−r, r]")
    n_rim: int = param(120, "-", "rim material points per wheel over θ ∈ [−π/2, π/2]")
    damping_ratio: float = param(1.0, "-", "vertical damping ratio ζ_d: c_z = 2ζ_d sqrt(k_z F_n / g)")
    damping: float = param(0.0, "N·s/m", "constant vertical damping added per wheel")
    grouser_height: float = param(0.0, "m", "grouser height h_g (0: smooth wheel; as bekker's)")
    grouser_count: int = param(0, "-", "number of grousers around the rim (0: smooth wheel)")
    front_bulldozing: bool = param(False, "-", "front bulldozing resistance b·R_b(z) of a sinking or "
                                               "locked wheel, as bekker's, built up by its travel")
    bulldozing: bool = param(False, "-", "side-wall bulldozing of a side-slipping wheel, as bekker's "
                                         "(Ishigami 2007), built up by its lateral travel")
    bulldozing_mobilisation: float = param(0.04, "-", "travel, over the sinkage, that mobilises the "
                                                      "full front and side-wall bulldozing resistance")

    uses_soil = True
    dissipative = True
    unilateral = True

    # ------------------------------------------------------------------ validation, constants
    def __post_init__(self):
        require_soil(self.soil)
        ex = dict(self.soil.extras or {})
        # soil.extras, when present, override the law defaults (a preset that measured them wins)
        for key in ("E", "nu", "zone_depth_ratio", "shear_band"):
            if key in ex:
                check_range(f"soil.extras.{key}", ex[key])
                object.__setattr__(self, key, float(ex[key]))
        check_range("E", self.E, 0.0, lo_open=True)
        check_range("nu", self.nu, 0.0, 0.5, hi_open=True)
        check_range("zone_depth_ratio", self.zone_depth_ratio, 0.0, 100.0, lo_open=True)
        check_range("shear_band", self.shear_band, 0.0, 1.0, lo_open=True)
        check_range("remould_length", self.remould_length, 0.0, 1.0, lo_open=True)
        check_range("peak_smoothing", self.peak_smoothing, 0.0, 1.0)
        check_range("rear_ratio", self.rear_ratio, 0.0, 0.9)
        check_range("entry_precompaction", self.entry_precompaction, 0.0, 1.0)
        for name in ("n_soil", "n_rim"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), 8, 4096))
        check_range("damping_ratio", self.damping_ratio, 0.0, 100.0)
        check_range("damping", self.damping, 0.0)
        check_range("grouser_height", self.grouser_height, 0.0, 1.0)
        object.__setattr__(self, "grouser_height", float(self.grouser_height))
        object.__setattr__(self, "grouser_count", check_int("grouser_count", self.grouser_count, 0, 1000))
        for name in ("front_bulldozing", "bulldozing"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ParameterError(name, f"must be true or false, got {getattr(self, name)!r}")
        check_range("bulldozing_mobilisation", self.bulldozing_mobilisation, 0.0, 1.0, lo_open=True)
        object.__setattr__(self, "_cache", None)        # the last evaluate (problem, state, result)
        object.__setattr__(self, "_consts", self._kernel_constants())

    def k_n(self, b):
        """Compression-zone stiffness k_n = E_oed / H [Pa/m], H = zone_depth_ratio · b."""
        E, nu = self.E, self.nu
        E_oed = E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))
        return E_oed / (self.zone_depth_ratio * np.asarray(b, dtype=float))

    def k_s(self):
        """Shear-band stiffness k_s = G / t_s [Pa/m]."""
        return self.E / (2.0 * (1.0 + self.nu)) / self.shear_band

    def _kernel_constants(self) -> np.ndarray:
        """The law and soil constants of the kernels, indexed by the ``_C_*`` names."""
        soil, E, nu = self.soil, self.E, self.nu
        C = np.empty(_C_SIZE)
        C[_C_C1], C[_C_C2] = soil.c1, soil.c2
        C[_C_REAR], C[_C_PEAK] = self.rear_ratio, self.peak_smoothing
        C[_C_ENTRY], C[_C_REMOULD] = self.entry_precompaction, self.remould_length
        C[_C_N], C[_C_KC], C[_C_KPHI] = soil.n, soil.k_c, soil.k_phi
        C[_C_COH], C[_C_TANPHI], C[_C_K] = soil.cohesion, math.tan(soil.friction_angle), soil.K
        C[_C_KS] = self.k_s()
        C[_C_EOED] = E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))   # as in k_n
        C[_C_ZDR] = self.zone_depth_ratio
        C[_C_DAMP], C[_C_DRATIO] = self.damping, self.damping_ratio
        # grousers as in bekker (its module docstring, Features): shear at r + h_g, and per unit
        # of rim angle (N_g/2π) the Rankine passive thrust b[K_p γ h_g (h + h_g/2) + 2c√K_p h_g];
        # stored without the 1/(r_s b) and γ = ρ g that the kernel applies
        on = self.grouser_height > 0.0 and self.grouser_count > 0
        h_g = self.grouser_height if on else 0.0
        g_t = self.grouser_count / (2.0 * math.pi) if on else 0.0
        D1, D2, K_p = earth_pressure(soil.friction_angle)
        C[_C_HG] = h_g
        C[_C_GC] = g_t * h_g * 2.0 * soil.cohesion * math.sqrt(K_p)
        C[_C_GG] = g_t * h_g * K_p * soil.density
        # front and side-wall bulldozing as in bekker: R_f = b D1 (c z + D2 γ z²/2) (Ishigami
        # 2007 after Bekker/Hegedus); D1 = 0 switches each off; stored without b and g
        C[_C_FB1] = D1 if self.front_bulldozing else 0.0
        C[_C_SB1] = D1 if self.bulldozing else 0.0
        C[_C_FB2] = 0.5 * D2 * soil.density
        C[_C_FBM] = self.bulldozing_mobilisation
        C[_C_GLU:_C_GLU + _N_GL], C[_C_GLW:_C_GLW + _N_GL] = gauss_legendre_01(_N_GL)
        return C

    def initial_state(self, nw: int) -> ElastoplasticState:
        return ElastoplasticState(ready=False, nw=int(nw))

    def kernel(self) -> LawKernel:
        return _kernel_spec(self)

    def pack_state(self, state: ElastoplasticState, nw: int):
        """The packed state (layout above :func:`elastoplastic_evaluate`); None while the state
        is not ready (its first evaluate needs the wheel geometry: the step then takes the
        generic path once)."""
        if not state.ready:
            return None
        parts = []
        for name, shape in _state_fields(nw, self.n_soil, self.n_rim):
            parts.append(np.asarray(getattr(state, name), dtype=float).reshape(-1))
        return np.concatenate(parts)

    def unpack_state(self, st, nw: int) -> ElastoplasticState:
        st = np.asarray(st, dtype=float)
        kw, o = {}, 0
        for name, shape in _state_fields(nw, self.n_soil, self.n_rim):
            n = int(np.prod(shape))
            kw[name] = st[o:o + n].reshape(shape).copy()
            o += n
        kw["fresh"] = kw["fresh"] != 0.0
        return ElastoplasticState(ready=True, nw=nw, **kw)

    def _init(self, problem: ContactProblem) -> ElastoplasticState:
        """The state of the first evaluate, once the wheel geometry is known.

        Soil already under a wheel that starts sunk was pressed in at rest: virgin-loaded to the
        rim depth, symmetric (no flow zones without motion), so a wheel at rest feels no F_t."""
        nw = problem.nw
        r = _per_wheel(problem.r, nw)
        b = _per_wheel(problem.b, nw)
        z = np.maximum(np.asarray(problem.z, dtype=float), 0.0)
        N, M = self.n_soil, self.n_rim
        xi = -1.0 + (2.0 / N) * np.arange(N)[None, :]                 # x/r at phase 0
        field = r[:, None] * (np.sqrt(1.0 - xi * xi) - 1.0) + np.minimum(z, _Z_MAX * r)[:, None]
        zeta = np.maximum(np.maximum(field, 0.0), self.entry_precompaction)
        k_b = (self.soil.k_c / b + self.soil.k_phi)[:, None]
        sigma = np.where(field > 0.0, k_b * np.maximum(field, 0.0) ** self.soil.n, 0.0)
        return ElastoplasticState(ready=True, nw=nw, phi=np.zeros(nw), z=z,
                                  fresh=np.zeros((nw, N), bool), delta=field, zeta=zeta,
                                  sigma=sigma, psi=np.zeros(nw), tau=np.zeros((nw, M, 2)),
                                  kappa=np.zeros((nw, M)), bull=np.zeros(nw),
                                  bull_l=np.zeros(nw))

    def _predict(self, problem: ContactProblem, st: ElastoplasticState):
        """``_predict_kernel`` on (problem, st): the tuple documented there."""
        return _predict_kernel(self._consts, *_kernel_inputs(problem), st.phi, st.z, st.fresh,
                               st.delta, st.zeta, st.psi, st.tau, st.kappa, st.bull, st.bull_l,
                               *_history(problem))

    # ------------------------------------------------------------------ interface
    def evaluate(self, problem: ContactProblem, state: ElastoplasticState) -> LawOutput:
        st = state if state.ready else self._init(problem)
        upd = self._predict(problem, st)
        object.__setattr__(self, "_cache", (problem, state, upd))   # pure optimisation for advance
        ext = upd[7]
        extras = {"theta_f": ext[0], "theta_m": ext[1], "sigma_max": ext[2],
                  "damping_coefficient": ext[3], "stiffness_z": ext[4],
                  "sinkage_predicted": ext[5], "max_compaction": ext[6]}
        return LawOutput(lam_w=upd[5], G=upd[6], extras=extras)

    def advance(self, problem: ContactProblem, state: ElastoplasticState, u_next: np.ndarray,
                lam_applied: np.ndarray) -> ElastoplasticState:
        st = state if state.ready else self._init(problem)
        cache = self._cache
        object.__setattr__(self, "_cache", None)
        if cache is not None and cache[0] is problem and cache[1] is state:
            upd = cache[2]
        else:
            upd = self._predict(problem, st)
        delta, zeta, sigma, tau, kappa = upd[:5]
        bull, bull_l = upd[9], upd[10]
        # the predicted arrays belong to nobody else (evaluate returned only lam, G and reductions):
        # the kernel applies the seam resets to them in place and they become the new state
        phi, psi, z, fresh = _advance_kernel(
            self._consts, float(problem.h), _per_wheel(problem.r, problem.nw),
            np.ascontiguousarray(problem.z, dtype=np.float64),
            np.ascontiguousarray(u_next, dtype=np.float64), st.phi, st.psi, zeta, sigma, tau, kappa,
            *_history(problem))
        return ElastoplasticState(ready=True, nw=st.nw, phi=phi, z=z, fresh=fresh, delta=delta,
                                  zeta=zeta, sigma=sigma, psi=psi, tau=tau, kappa=kappa, bull=bull,
                                  bull_l=bull_l)

    # ------------------------------------------------------------------ diagnostics
    def rim_stresses(self, problem: ContactProblem, state: ElastoplasticState):
        """(θ, σ, τ_t) [rad, Pa, Pa] at the rim points of the predicted end-of-step state, sorted by θ.

        σ is the soil stress interpolated to the rim point (0 off the soil), as the forces use it."""
        st = state if state.ready else self._init(problem)
        upd = self._predict(problem, st)
        th, sig, tau = upd[8][..., 0], upd[8][..., 1], upd[3][..., 0]
        order = np.argsort(th, axis=1)
        return (np.take_along_axis(th, order, 1), np.take_along_axis(sig, order, 1),
                np.take_along_axis(tau, order, 1))


# ------------------------------------------------------------------------------ kernels
# One pass per wheel over its N soil and M rim points, scalar math.  Rim points off the soil
# (σ = 0 or above the surface) carry no stress by construction (τ = κ = 0, k_st = 0), so their
# shear return is skipped, which is exact.  Compiled by Numba, or run as plain Python with
# ROVER_SIM_JIT=0 (so: no Numba-only construct below).

# the constants vector of ``ElastoplasticLaw._kernel_constants``
(_C_C1, _C_C2, _C_REAR, _C_PEAK, _C_ENTRY, _C_REMOULD, _C_N, _C_KC, _C_KPHI, _C_COH, _C_TANPHI,
 _C_K, _C_KS, _C_EOED, _C_ZDR, _C_DAMP, _C_DRATIO, _C_HG, _C_GC, _C_GG, _C_FB1, _C_FB2, _C_FBM,
 _C_SB1) = range(24)
_N_GL = 8                              # Gauss–Legendre nodes of the side-wall integral F_b
_C_GLU = _C_SB1 + 1                    # its nodes on [0, 1], then its weights
_C_GLW = _C_GLU + _N_GL
_C_SIZE = _C_GLW + _N_GL


def _per_wheel(a, nw: int) -> np.ndarray:
    """``a`` as a contiguous float64 (nw,) array (a scalar or a length-1 array is broadcast)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != (nw,):
        a = np.array(np.broadcast_to(a, (nw,)))      # a copy: a broadcast view is read-only
    return a


def _history(problem: ContactProblem) -> tuple[np.ndarray, np.ndarray]:
    """(z_r, z_u): the terrain's history ahead of each wheel (ContactProblem; 0: virgin)."""
    return tuple(np.zeros(problem.nw) if x is None else np.ascontiguousarray(x, dtype=np.float64)
                 for x in (problem.z_r, problem.z_u))


def _kernel_inputs(problem: ContactProblem):
    """(h, g, r, b, z, slip, in_contact, u_c) of ``problem`` as the kernels take them."""
    nw = problem.nw
    return (float(problem.h), float(problem.gravity), _per_wheel(problem.r, nw),
            _per_wheel(problem.b, nw), np.ascontiguousarray(problem.z, dtype=np.float64),
            np.ascontiguousarray(problem.slip, dtype=np.float64),
            np.ascontiguousarray(problem.in_contact, dtype=np.bool_),
            np.ascontiguousarray(problem.u_c, dtype=np.float64))


@_jit.njit
def _mod(x, m):
    """np.mod(x, m) for m > 0, bit for bit, without the (slow) fmod in the usual cases.

    NumPy computes fmod(x, m), then adds m to a negative remainder and turns a zero into +0.
    For x in [m, 2m) fmod gives x − m, which is exact (Sterbenz); for x in [0, m) it gives x;
    for x in [−m, 0) it gives x, and NumPy's x + m is what is computed here.  Lattice positions
    j + φ (0 ≤ φ ≤ m) and phase updates always fall in [−m, 2m)."""
    if x >= 0.0:
        if x < m:
            return x + 0.0                     # −0 → +0, as NumPy
        if x < 2.0 * m:
            return x - m
    elif x >= -m:
        return x + m
    return x % m                                # numba's float % is NumPy's npy_divmod


@_jit.njit
def _phase_step(phi, psi, v_x, omega, h, r, N, M):
    """Lattice phases of one wheel after moving by h·v: soil back by v_x h, rim back by ω h
    (ring buffers): (φ', ψ' [slots], Δθ [rad]).  The motion per step is capped below half a
    window (the seam test needs it; ≫ any rover speed)."""
    dx = min(max(v_x * h / r, -0.45), 0.45)
    dth = min(max(omega * h, -0.45 * math.pi), 0.45 * math.pi)
    return _mod(phi - dx * (0.5 * N), N), _mod(psi - dth * (M / math.pi), M), dth


@_jit.njit
def _flow_ratio(c1, c2, slip):
    """θ_m/θ_f = c1 + c2 s (s clipped to [−1, 1]), kept inside the arc."""
    s = min(max(slip, -1.0), 1.0)
    return min(max(c1 + c2 * s, _RATIO_MIN), _RATIO_MAX)


@_jit.njit
def _zone(z, r, ratio, rear_ratio, peak_smoothing):
    """Constants of the flow field of one wheel at sinkage z: (cos θ_f, θ_f, θ_r, θ_m, A, ε),
    A = (θ_f − θ_m)/(θ_m − θ_r) the slope of the rear-zone map, ε the smoothing of smin."""
    zc = min(max(z, 0.0), _Z_MAX * r)
    cos_f = 1.0 - zc / r
    th_f = math.acos(cos_f)
    th_r = -rear_ratio * th_f
    th_m = ratio * th_f
    A = (th_f - th_m) / max(th_m - th_r, 1e-12)
    # + 1e-12: ε = 0 (a sharp peak, or no sinkage) would make smin a bare min (sqrt(0) at a tie)
    eps = peak_smoothing * r * max(math.cos(th_m) - cos_f, 0.0) + 1e-12
    return cos_f, th_f, th_r, th_m, A, eps


@_jit.njit
def _field_at(th, cos_t, d, r, cos_f, th_f, th_r, A, eps):
    """(δ_WR, δ_rim) [m] at θ (cos θ given) for the zone constants of :func:`_zone`."""
    delta_rim = r * (cos_t - cos_f)
    Theta = min(max(th_f - (d * th - th_r) * A, 0.0), math.pi)
    # beyond the mapped rear zone Θ is clipped to 0, and cos 0 = 1 exactly: spare the call
    delta_rear = r * ((math.cos(Theta) if Theta > 0.0 else 1.0) - cos_f)
    diff = delta_rim - delta_rear
    # smooth minimum (≤ min(δ_rim, δ_rear)): the flow turns round over ε, no kink at θ_m
    return 0.5 * (delta_rim + delta_rear - math.sqrt(diff * diff + eps * eps)), delta_rim


@_jit.njit
def _flow_field_kernel(theta, z, slip, r, d, c1, c2, rear_ratio, peak_smoothing):
    """:func:`flow_field` for θ (nw, k) and per-wheel z, slip, r, d (nw,)."""
    nw, k = theta.shape
    f = np.empty((nw, k))
    rim = np.empty((nw, k))
    for i in range(nw):
        cos_f, th_f, th_r, th_m, A, eps = _zone(z[i], r[i], _flow_ratio(c1, c2, slip[i]),
                                                rear_ratio, peak_smoothing)
        for j in range(k):
            f[i, j], rim[i, j] = _field_at(theta[i, j], math.cos(theta[i, j]), d[i], r[i], cos_f,
                                           th_f, th_r, A, eps)
    return f, rim


@_jit.njit(inline=True)
def _offset(z_r, z_u):
    """(o, ζ_h): the cap's depth offset o = min(z_r, z_u) of a wheel in a rut and the hardening
    z_u − o of the soil entering its window (both 0 on virgin soil; a rut no wheel pressed, z_u = 0,
    is fresh soil at its floor)."""
    if z_u <= 0.0:
        return 0.0, 0.0
    o = min(max(z_r, 0.0), z_u)
    return o, z_u - o


@_jit.njit
def _predict_kernel(C, h, g, r, b, z, slip, contact, u_c, phi, z_st, fresh, delta0, zeta0, psi,
                    tau0, kappa0, bull0, bull_l0, z_r, z_u):
    """The state at the end of the step moved with the problem's velocities u_c, its wrench and
    G (module docstring).

    Inputs: constants ``C``; step h [s], gravity g [m/s²]; per wheel r, b, z [m], slip [-],
    contact (bool), u_c (nw, 6); the state's arrays; z_r, z_u (nw,) [m] the terrain's history
    ahead (rover_sim.deformable; 0 virgin): with the wheel in a rut z_r below the undisturbed
    surface whose soil was pressed to z_u, the cap is taken at the depth below that surface,
    p_c = k (ζ + o)ⁿ with o = min(z_r, z_u), and soil entering the window is hardened to
    ζ = max(entry_precompaction, z_u − o): it is elastic from the rut floor and yields again at
    k z_uⁿ, the pressure it carried (Wong's repetitive loading, as in ``bekker``).  Returns the predicted end-of-step state
    (δ, ζ, σ (nw, N); τ (nw, M, 2); κ (nw, M)), lam_w (nw, 6), G (nw, 6, 6), the extras
    (7, nw): θ_f, θ_m, σ_max, c_z, k_z, z⁺, max ζ⁺, the rim samples (nw, M, 2): θ and the
    σ interpolated to the rim point (0 off the soil), in lattice order, and the front and the
    side berm's forces (nw,) of the predicted state.
    """
    nw, N = delta0.shape
    M = kappa0.shape[1]
    # the loops read without bounds checks: refuse inconsistent shapes once (not a wild read)
    if (r.shape[0] != nw or b.shape[0] != nw or z.shape[0] != nw or slip.shape[0] != nw
            or contact.shape[0] != nw or u_c.shape[0] != nw or u_c.shape[1] != 6
            or phi.shape[0] != nw or z_st.shape[0] != nw or psi.shape[0] != nw
            or fresh.shape[0] != nw or fresh.shape[1] != N or zeta0.shape[0] != nw
            or zeta0.shape[1] != N or tau0.shape[0] != nw or tau0.shape[1] != M
            or tau0.shape[2] != 2 or kappa0.shape[0] != nw or bull0.shape[0] != nw
            or bull_l0.shape[0] != nw or C.shape[0] != _C_SIZE):
        raise ValueError("elastoplastic kernel: problem and state shapes disagree")
    # δ, ζ, σ, τ, κ become the next state (``advance``): fresh arrays, never the inputs
    delta = np.empty((nw, N))
    zeta = np.empty((nw, N))
    sigma = np.empty((nw, N))
    tau = np.empty((nw, M, 2))
    kappa = np.empty((nw, M))
    lam = np.zeros((nw, 6))
    G = np.zeros((nw, 6, 6))
    ext = np.empty((7, nw))
    rim = np.empty((nw, M, 2))
    bull = np.zeros(nw)
    bull_l = np.zeros(nw)
    for i in range(nw):
        _predict_wheel(C, h, g, i, r[i], b[i], z[i], slip[i], contact[i], u_c, phi[i], z_st[i],
                       psi[i], fresh, delta0, zeta0, tau0, kappa0,
                       delta, zeta, sigma, tau, kappa, lam, G, ext, rim,
                       _offset(z_r[i], z_u[i]), C[_C_ENTRY])
        if C[_C_FB1] != 0.0 and contact[i]:
            _front_berm(C, h, g, i, r[i], b[i], ext[5, i], u_c, bull0[i], bull, lam, G)
        if C[_C_SB1] != 0.0 and contact[i]:
            _side_berm(C, h, g, i, r[i], ext[5, i], u_c, bull_l0[i], bull_l, lam, G)
    return delta, zeta, sigma, tau, kappa, lam, G, ext, rim, bull, bull_l


@_jit.njit
def _predict_wheel(C, h, g, i, r, b, z, slip, contact, u_c, phi, z_st, psi, fresh, delta0,
                   zeta0, tau0, kappa0, delta, zeta, sigma, tau, kappa, lam, G, ext, rim, hist,
                   entry):
    """Wheel ``i`` of :func:`_predict_kernel` (writes row i of every output)."""
    N = delta0.shape[1]
    M = kappa0.shape[1]
    n = C[_C_N]
    k_s, K = C[_C_KS], C[_C_K]
    omega = u_c[i, 4]
    # wheel-centre velocity v_centre = v_C + ω × (r n): ω_l l × r n = r ω_l t (DESIGN §3)
    v_x = u_c[i, 0] + r * omega
    rw = r * omega
    d = 1.0 if (rw if abs(rw) >= abs(v_x) else v_x) >= 0.0 else -1.0
    z_new = max(z - h * u_c[i, 2], 0.0)
    phi_new, psi_new, dth = _phase_step(phi, psi, v_x, omega, h, r, N, M)
    cos_f, th_f, th_r, th_m, A, eps = _zone(z_new, r, _flow_ratio(C[_C_C1], C[_C_C2], slip),
                                            C[_C_REAR], C[_C_PEAK])

    # --- soil points: flow increment, remoulding, cap return; tangent k_tan summed into k_z
    dz_step = z_new - z_st
    k_b = C[_C_KC] / b + C[_C_KPHI]
    k_n = C[_C_EOED] / (C[_C_ZDR] * b)
    two_N = 2.0 / N
    abs_vx = abs(v_x)
    k_sum = 0.0
    sig_max = -np.inf
    zeta_max = -np.inf
    for j in range(N):
        x_new = -1.0 + two_N * _mod(j + phi_new, N)
        x_old = -1.0 + two_N * _mod(j + phi, N)
        fr = fresh[i, j] or abs(x_new - x_old) > 1.0           # crossed the ring seam
        cos_new = math.sqrt(1.0 - x_new * x_new)
        th_new = math.asin(x_new)
        f_new, d_rim = _field_at(th_new, cos_new, d, r, cos_f, th_f, th_r, A, eps)
        if fr:
            delta_a = f_new - dz_step
            zt = max(entry, hist[1])
        else:
            f_old, _ = _field_at(math.asin(x_old), math.sqrt(1.0 - x_old * x_old), d, r, cos_f,
                                 th_f, th_r, A, eps)
            delta_a = delta0[i, j] + (f_new - f_old)
            zt = zeta0[i, j]
        apos = max(delta_a, 0.0)
        if d * th_new < th_m and d_rim > 0.0 and zt > apos:     # remoulding, backward-flow zone
            path = h * (abs_vx + abs(rw - v_x * cos_new))
            zt = apos + (zt - apos) * math.exp(-path / C[_C_REMOULD])
        dl = min(delta_a + dz_step, d_rim)
        off = hist[0]                                            # depth of the rut floor, m
        p_c = k_b * (zt + off) ** n if zt + off > 0.0 else 0.0  # 0ⁿ = 0 (n > 0): virgin soil
        sig_tr = k_n * (dl - zt) + p_c
        if sig_tr > p_c:                                          # on the cap: ζ' = δ
            zt = dl
            p_c = k_b * max(dl + off, 0.0) ** n
        sg = min(max(sig_tr, 0.0), p_c)
        delta[i, j] = dl
        zeta[i, j] = zt
        sigma[i, j] = sg
        if sg > 0.0:
            k_plast = n * p_c / max(zt + off, 1e-300) if zt + off > 0.0 else k_n
            k_sum += min(k_plast, k_n) if sg >= p_c * (1.0 - 1e-9) else k_n
        sig_max = max(sig_max, sg)
        zeta_max = max(zeta_max, max(zt, 0.0))
    k_z = b * (2.0 * r / N) * k_sum

    # --- rim points: σ interpolated from the soil lattice, band shear return, resultants, G sums
    w = math.pi / M
    hc, hs = math.cos(0.5 * dth), math.sin(0.5 * dth)
    kh0 = k_s * h
    c_q0 = 1.0 / (2.0 * K * K * k_s)                             # C / τ_f of the Newton stop
    adth = max(abs(dth), 1e-12)
    v_l = u_c[i, 1]
    tan_phi, coh = C[_C_TANPHI], C[_C_COH]
    h_g = C[_C_HG]
    grouser = h_g > 0.0
    r_s = r + h_g if grouser else r                              # the shearing radius
    rws = r_s * omega if grouser else rw
    g_c = C[_C_GC] / r_s if grouser else 0.0                      # grouser thrust per rim angle,
    g_g = C[_C_GG] * g / r_s if grouser else 0.0                  # as a stress: cohesion, weight
    wh = w * h
    S_sc = 0.0      # Σ w σ cos θ
    S_ss = 0.0      # Σ w σ sin θ
    S_tc = 0.0      # Σ w τ_t cos θ
    S_ts = 0.0      # Σ w τ_t sin θ
    S_t = 0.0       # Σ w τ_t
    S_l = 0.0       # Σ τ_l
    S_cc = 0.0      # Σ w h k_st cos² θ
    S_c = 0.0       # Σ w h k_st cos θ
    S_1 = 0.0       # Σ w h k_st
    for j in range(M):
        th = -0.5 * math.pi + w * _mod(j + psi_new, M)
        th_old = -0.5 * math.pi + w * _mod(j + psi, M)
        rim[i, j, 0] = th
        rim[i, j, 1] = 0.0
        if abs(th) > th_f + 1e-6:       # surely cos θ < cos θ_f (the margin ≫ round-off): off the soil
            tau[i, j, 0] = 0.0
            tau[i, j, 1] = 0.0
            kappa[i, j] = 0.0
            continue
        sn, cs = math.sin(th), math.cos(th)
        q = (sn + 1.0) * (0.5 * N)                               # slot coordinate of x_rim
        u = q - phi_new
        fl = math.floor(u)
        frac = u - fl
        j_lo = int(_mod(fl, N))
        j_hi = j_lo + 1
        if j_hi == N:
            j_hi = 0
        # never across the ring seam: beyond the outermost soil point its σ holds
        pos_lo = q - frac                                        # slot of the point below
        if pos_lo < 0.0:                # behind the rearmost point (j_lo wrapped to the front)
            s_lo = sigma[i, j_hi]
            s_hi = s_lo
        else:
            s_lo = sigma[i, j_lo]
            s_hi = s_lo if pos_lo + 1.0 >= N else sigma[i, j_hi]
        sr = (1.0 - frac) * s_lo + frac * s_hi
        if not (sr > 0.0 and cs > cos_f):                        # the rim above the soil: none
            tau[i, j, 0] = 0.0
            tau[i, j, 1] = 0.0
            kappa[i, j] = 0.0
            continue
        if abs(th - th_old) > 0.5 * math.pi:                    # re-entered: a fresh band
            tt0, tl0, kap = 0.0, 0.0, 0.0
        else:
            tt0, tl0, kap = tau0[i, j, 0], tau0[i, j, 1], kappa0[i, j]
        v_j = rws - v_x * (cs * hc - sn * hs)                    # at the mid-step angle
        tau_f = coh + sr * tan_phi
        if grouser:
            tau_f += g_c + g_g * (r * (cs - cos_f) + 0.5 * h_g)
        kh = kh0 * min(max((th_f - d * th) / adth, 0.0), 1.0)
        tt = tt0 + kh * v_j
        tl = tl0 - kh * v_l
        tn = math.hypot(tt, tl)
        e0 = math.exp(-kap / K)
        yielding = tn > tau_f * (1.0 - e0)
        dk = 0.0
        e = e0
        if yielding:                    # elastic: Δκ = 0, no Newton
            c_q = tau_f * c_q0
            for _ in range(_NEWTON):
                gk = tn - k_s * dk - tau_f * (1.0 - e)
                step = gk / (k_s + tau_f * e / K)
                dk = max(dk + step, 0.0)
                e = e0 * math.exp(-dk / K)
                if c_q * step * step <= _NEWTON_RTOL * dk:
                    break
            dk = min(dk, tn / k_s)
        scale = 1.0 - k_s * dk / max(tn, 1e-300)
        t_t = tt * scale
        t_l = tl * scale
        tau[i, j, 0] = t_t
        tau[i, j, 1] = t_l
        kappa[i, j] = kap + dk
        rim[i, j, 1] = sr
        if yielding:
            Hp = tau_f * e / K
            k_st = k_s * Hp / (k_s + Hp)
        else:
            k_st = k_s
        ws, wt = w * sr, w * t_t
        S_sc += ws * cs
        S_ss += ws * sn
        S_tc += wt * cs
        S_ts += wt * sn
        S_t += wt
        S_l += t_l
        wk = wh * k_st
        wkc = wk * cs
        S_cc += wkc * cs
        S_c += wkc
        S_1 += wk

    # --- wrench (the Wong–Reece sums), damping, G
    rb = r * b
    if grouser:             # the band's stresses act on the tip circle r_s
        rsb = r_s * b
        F_t = rsb * S_tc - rb * S_ss
        F_n = rb * S_sc + rsb * S_ts
        T = rsb * r_s * S_t
    else:
        F_t = rb * (S_tc - S_ss)
        F_n = rb * (S_sc + S_ts)
        T = rb * r * S_t
    F_l = r * b * w * S_l
    on = 1.0 if contact else 0.0
    c_z = C[_C_DAMP] + 2.0 * C[_C_DRATIO] * math.sqrt(max(k_z, 0.0) * max(F_n, 0.0) / max(g, 1e-12))
    F_n_out = F_n - c_z * u_c[i, 2]
    pushing = F_n_out > 0.0 and contact
    lam[i, 0] = on * F_t
    lam[i, 1] = on * F_l
    lam[i, 2] = F_n_out if pushing else 0.0
    lam[i, 4] = on * (r * F_t - T)
    if grouser:             # ∂v_j/∂ω_l = r_s − r cos θ
        dFt_dvt = -rsb * S_cc
        dFt_dwl = rsb * (r_s * S_c - r * S_cc)
        dT_dvt = -rsb * r_s * S_c
        dT_dwl = rsb * r_s * (r_s * S_1 - r * S_c)
    else:
        dFt_dvt = -rb * S_cc
        dFt_dwl = rb * r * (S_c - S_cc)
        dT_dvt = -rb * r * S_c
        dT_dwl = rb * r * r * (S_1 - S_c)
    G[i, 0, 0] = dFt_dvt * on
    G[i, 0, 4] = dFt_dwl * on
    G[i, 4, 0] = (r * dFt_dvt - dT_dvt) * on
    G[i, 4, 4] = (r * dFt_dwl - dT_dwl) * on
    G[i, 1, 1] = -rb * S_1 * on
    G[i, 2, 2] = (-(c_z + h * k_z) if pushing else 0.0) * on
    ext[0, i] = th_f
    ext[1, i] = th_m
    ext[2, i] = sig_max
    ext[3, i] = c_z
    ext[4, i] = k_z
    ext[5, i] = z_new
    ext[6, i] = zeta_max


@_jit.njit(inline=True)
def _berm_step(q0, dq, R):
    """One step of a berm (module docstring, Front bulldozing): the elastic trial q0 + dq returned
    to |q| ≤ R, and whether it stayed elastic (then G carries its stiffness)."""
    q_tr = q0 + dq
    return min(max(q_tr, -R), R), -R < q_tr < R


@_jit.njit
def _front_berm(C, h, g, i, r, b, z_new, u_c, q0, bull, lam, G):
    """Front bulldozing of wheel ``i`` (module docstring, Front bulldozing): the berm's force
    q = clip(q0 − k_f h v_x, ±R_f(z⁺)) into ``bull[i]``, added to F_t (so r q to the moment at
    C) and, while it is elastic, −h k_f ∂v_x/∂(v_t, ω_l) to G."""
    d1 = C[_C_FB1] * b
    bg = C[_C_FB2] * g
    R = d1 * (C[_C_COH] + bg * z_new) * z_new
    k_f = d1 * (C[_C_COH] + bg * z_new) / C[_C_FBM]             # R_f / (m z): full at a travel m z
    v_x = u_c[i, 0] + r * u_c[i, 4]
    q, elastic = _berm_step(q0, -h * k_f * v_x, R)
    bull[i] = q
    lam[i, 0] += q
    lam[i, 4] += r * q
    if elastic:                        # ∂q/∂v_t = −h k_f, ∂q/∂ω_l = −h k_f r
        kh = h * k_f
        G[i, 0, 0] -= kh
        G[i, 0, 4] -= kh * r
        G[i, 4, 0] -= kh * r
        G[i, 4, 4] -= kh * r * r


@_jit.njit
def _side_berm(C, h, g, i, r, z_new, u_c, q0, bull_l, lam, G):
    """Side-wall bulldozing of wheel ``i`` (module docstring): F_b(z⁺) by Gauss–Legendre over
    [θ_r, θ_f], the berm's force q_l = clip(q0 − k_l h v_l, ±F_b) into ``bull_l[i]`` and F_l,
    and −h k_l to G[1, 1] while it is elastic."""
    zc = min(z_new, _Z_MAX * r)
    if zc <= 0.0:
        return
    cos_f = 1.0 - zc / r
    th_f = math.acos(cos_f)
    th_r = -C[_C_REAR] * th_f
    span = th_f - th_r
    c, k2 = C[_C_COH], C[_C_FB2] * g
    F = 0.0
    for k in range(_N_GL):
        th = th_r + span * C[_C_GLU + k]
        ct = math.cos(th)
        hh = r * (ct - cos_f)
        F += C[_C_GLW + k] * (c * hh + k2 * hh * hh) * (r - hh * ct)
    F *= C[_C_SB1] * span
    k_l = F / (C[_C_FBM] * zc)
    q, elastic = _berm_step(q0, -h * k_l * u_c[i, 1], F)
    bull_l[i] = q
    lam[i, 1] += q
    if elastic:
        G[i, 1, 1] -= h * k_l


@_jit.njit
def _advance_kernel(C, h, r, z, u, phi, psi, zeta, sigma, tau, kappa, z_r, z_u):
    """``advance`` after the prediction: registers the lattices and the sinkage
    with the end-of-step velocities ``u`` (nw, 6) and resets the points that crossed a ring seam,
    *in place* on the predicted ζ, σ (nw, N), τ (nw, M, 2), κ (nw, M).  Returns φ, ψ, z (nw,)
    and ``fresh`` (nw, N)."""
    nw, N = zeta.shape
    M = kappa.shape[1]
    if (r.shape[0] != nw or z.shape[0] != nw or u.shape[0] != nw or u.shape[1] != 6
            or phi.shape[0] != nw or psi.shape[0] != nw or sigma.shape[0] != nw
            or sigma.shape[1] != N or tau.shape[0] != nw or tau.shape[1] != M
            or kappa.shape[0] != nw or C.shape[0] != _C_SIZE):
        raise ValueError("elastoplastic kernel: problem and state shapes disagree")
    phi_out = np.empty(nw)
    psi_out = np.empty(nw)
    z_out = np.empty(nw)
    fresh = np.empty((nw, N), dtype=np.bool_)
    two_N = 2.0 / N
    w = math.pi / M
    for i in range(nw):
        omega = u[i, 4]
        v_x = u[i, 0] + r[i] * omega
        phi_i, psi_i, _ = _phase_step(phi[i], psi[i], v_x, omega, h, r[i], N, M)
        phi_out[i] = phi_i
        psi_out[i] = psi_i
        z_out[i] = max(z[i] - h * u[i, 2], 0.0)
        for j in range(N):
            fr = abs((-1.0 + two_N * _mod(j + phi_i, N)) - (-1.0 + two_N * _mod(j + phi[i], N))) > 1.0
            fresh[i, j] = fr
            if fr:
                zeta[i, j] = max(C[_C_ENTRY], _offset(z_r[i], z_u[i])[1])
                sigma[i, j] = 0.0
        for j in range(M):
            th = -0.5 * math.pi + w * _mod(j + psi_i, M)
            th_old = -0.5 * math.pi + w * _mod(j + psi[i], M)
            if abs(th - th_old) > 0.5 * math.pi:
                tau[i, j, 0] = 0.0
                tau[i, j, 1] = 0.0
                kappa[i, j] = 0.0
    return phi_out, psi_out, z_out, fresh


# ----------------------------------------------------------- LawKernel adapter (contact_laws.base)
# The state packed in one float array, per field and wheel-major: φ, z, ψ (nw); fresh (nw, N) as
# 0/1; δ, ζ, σ (nw, N); τ (nw, M, 2); κ (nw, M); the berms' forces q, q_l (nw).  ``prm`` is the constants vector, then N and M.

def _state_fields(nw: int, N: int, M: int):
    return (("phi", (nw,)), ("z", (nw,)), ("psi", (nw,)), ("fresh", (nw, N)), ("delta", (nw, N)),
            ("zeta", (nw, N)), ("sigma", (nw, N)), ("tau", (nw, M, 2)), ("kappa", (nw, M)),
            ("bull", (nw,)), ("bull_l", (nw,)))


@_jit.njit
def _state_views(st, nw, N, M):
    o = 0
    phi = st[o:o + nw]
    o += nw
    z = st[o:o + nw]
    o += nw
    psi = st[o:o + nw]
    o += nw
    fresh = st[o:o + nw * N].reshape(nw, N)
    o += nw * N
    delta = st[o:o + nw * N].reshape(nw, N)
    o += nw * N
    zeta = st[o:o + nw * N].reshape(nw, N)
    o += nw * N
    sigma = st[o:o + nw * N].reshape(nw, N)
    o += nw * N
    tau = st[o:o + 2 * nw * M].reshape(nw, M, 2)
    o += 2 * nw * M
    kappa = st[o:o + nw * M].reshape(nw, M)
    o += nw * M
    bull = st[o:o + nw]
    o += nw
    bull_l = st[o:o + nw]
    return phi, z, psi, fresh, delta, zeta, sigma, tau, kappa, bull, bull_l


@_jit.njit
def elastoplastic_evaluate(h, g, prm, tab, r, b, sc, inc, u_c, W, u_free, st, st_next, lam, G,
                           mask, target, uni):
    """``LawKernel.evaluate``: :func:`_predict_kernel` on the packed state; the predicted
    δ, ζ, σ, τ, κ go to ``st_next`` for :func:`elastoplastic_advance`."""
    nw = sc.shape[1]
    N, M = int(prm[_C_SIZE]), int(prm[_C_SIZE + 1])
    phi, z, psi, fresh_f, delta, zeta, sigma, tau, kappa, bull, bull_l = _state_views(st, nw, N, M)
    fresh = np.empty((nw, N), dtype=np.bool_)
    for i in range(nw):
        for k in range(N):
            fresh[i, k] = fresh_f[i, k] != 0.0
    res = _predict_kernel(prm[:_C_SIZE], h, g, r, b, sc[SC_Z], sc[SC_SLIP], inc, u_c, phi, z,
                          fresh, delta, zeta, psi, tau, kappa, bull, bull_l, sc[SC_ZR], sc[SC_ZU])
    copy2(lam, res[5])
    copy3(G, res[6])
    _, _, _, _, n_delta, n_zeta, n_sigma, n_tau, n_kappa, n_bull, n_bull_l = _state_views(st_next, nw,
                                                                                         N, M)
    copy2(n_delta, res[0])
    copy2(n_zeta, res[1])
    copy2(n_sigma, res[2])
    copy3(n_tau, res[3])
    copy2(n_kappa, res[4])
    copy1(n_bull, res[9])
    copy1(n_bull_l, res[10])
    return 0


@_jit.njit
def elastoplastic_advance(h, prm, tab, r, b, sc, inc, u_c, u_next, lam_applied, st, st_next):
    """``LawKernel.advance``: :func:`_advance_kernel` on the prediction left in ``st_next``."""
    nw = sc.shape[1]
    N, M = int(prm[_C_SIZE]), int(prm[_C_SIZE + 1])
    phi, _, psi, _, _, _, _, _, _, _, _ = _state_views(st, nw, N, M)
    n_phi, n_z, n_psi, n_fresh, _, n_zeta, n_sigma, n_tau, n_kappa, _, _ = _state_views(st_next, nw,
                                                                                       N, M)
    phi1, psi1, z1, fresh1 = _advance_kernel(prm[:_C_SIZE], h, r, sc[SC_Z], u_next, phi, psi,
                                             n_zeta, n_sigma, n_tau, n_kappa, sc[SC_ZR], sc[SC_ZU])
    copy1(n_phi, phi1)
    copy1(n_psi, psi1)
    copy1(n_z, z1)
    for i in range(nw):
        for k in range(N):
            n_fresh[i, k] = 1.0 if fresh1[i, k] else 0.0
    return 0


def _kernel_spec(law) -> LawKernel:
    N, M = law.n_soil, law.n_rim
    n_state = 5 + 4 * N + 3 * M      # floats per wheel
    return LawKernel(elastoplastic_evaluate, elastoplastic_advance, MODE_EXPLICIT,
                     np.concatenate([law._consts, [float(N), float(M)]]), np.zeros((1, 1)), n_state)
