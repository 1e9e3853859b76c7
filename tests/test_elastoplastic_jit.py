"""Issue 8: the compiled elastoplastic law (``_predict_kernel``, ``_advance_kernel``) against its
NumPy reference (``evaluate_numpy``, ``advance_numpy``).

Each check runs both paths on the same problem and the same state, and compares the forces, G,
the extras and the whole advanced state (δ, ζ, σ, φ, z, fresh on the soil lattice; τ, κ, ψ on the
rim lattice).  Differences are round-off: libm's asin, acos, exp and pow differ from NumPy's SIMD
versions in the last bit, and the sums run in another order.  They are measured against the
natural scale of each quantity (the largest force or G entry of the problem, the largest stress,
the wheel radius for compressions, K for the plastic shear slip): the shear return
τ = τ_tr (1 − k_s Δκ / |τ_tr|) cancels almost completely when the band slides, so a
stress's error relative to itself can be large when the stress is tiny, never relative to the
stress scale.  The lattice phases, the sinkage and the seam flags use no transcendental function
and are bit-identical.

Inputs: random valid problems with random histories (seeded), edge cases (out of contact,
standstill, skid, driving, large slip angle, reversing, spinning in place, the phase clip, z ≥ r,
every option of the law), and ContactProblems recorded from a real rocker–bogie run, replayed
through both paths for many steps (open loop) and run closed loop through the simulator.
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest

from contact_laws import _jit
from contact_laws.base import ContactProblem
from contact_laws.elastoplastic import ElastoplasticLaw
from contact_laws.kinematics import slip_angle, slip_ratio
from contact_laws.soil import get_soil
from rover_sim.scenario import build, load_scenario
from rover_sim.simulate import simulate

from .conftest import SCENARIOS

TOL = {
    # achieved on the development machine (Xeon, NumPy 2.4, numba 0.68), worst over this module:
    "force_rel": 1e-11,      # lam_w / force_scale (largest |lam_w| or r b π σ_max)   [1.5e-12]
    "G_rel": 1e-11,          # G, relative to its largest entry (+ 1 N·s/m)             [2.6e-12]
    "extras_rel": 1e-11,     # each extra channel, relative to its largest value        [3.1e-12]
    "stress_rel": 1e-12,     # σ, τ / (largest stress + 1 Pa + stiffness × length:
                             #         k_n r for σ, k_s K for τ)                        [6.5e-16]
    "length_rel": 1e-12,     # δ, ζ relative to r; κ relative to K                      [6.0e-15]
    "chain_rel": 1e-11,      # σ, τ, δ, ζ, κ as above along a 1200-step recorded run    [5.8e-15]
    "trace_abs": 1e-9,       # m, m/s, rad, -: closed-loop rover trace over 1 s         [1.6e-11]
    "trace_force_rel": 1e-10,  # wheel forces of that trace, relative to the largest    [1.5e-12]
}

pytestmark = pytest.mark.skipif(not _jit.ENABLED, reason="Numba not available or ROVER_SIM_JIT=0")

SOILS = ("dry_sand", "azimi_2013", "lunar_nominal")
OPTIONS = {                      # every option of the law, one at a time, off its default
    "default": {},
    "rear_ratio": {"rear_ratio": 0.4},
    "entry_precompaction": {"entry_precompaction": 0.004},
    "sharp_peak": {"peak_smoothing": 0.0},
    "damping": {"damping": 150.0, "damping_ratio": 0.0},
    "lattices": {"n_soil": 37, "n_rim": 53},
    "stiff_thin_zone": {"E": 60e6, "nu": 0.45, "zone_depth_ratio": 0.3, "shear_band": 0.02,
                        "remould_length": 1e-3},
}


# ------------------------------------------------------------------------------ comparison
def _scale(a, floor=0.0):
    return float(np.max(np.abs(a), initial=0.0)) + floor


def compare(law, P, S, u_next, what=""):
    """Both paths on (P, S, u_next); assert agreement; return the compiled and NumPy states."""
    oj = law.evaluate(P, S)
    Sj = law.advance(P, S, u_next, oj.lam_w)
    on = law.evaluate_numpy(P, S)
    Sn = law.advance_numpy(P, S, u_next, on.lam_w)
    check_output(oj, on, P, what)
    check_state(law, P, Sj, Sn, TOL["stress_rel"], TOL["length_rel"], what)
    return Sj, Sn


def force_scale(out, P):
    """The largest wrench component, or the rim's stress resultant r b π σ_max (a wrench is a
    difference of such sums: F_t of a stiff soil, F_n of a wheel rising out of it) [N]."""
    rb = np.broadcast_to(np.asarray(P.r, dtype=float) * np.asarray(P.b, dtype=float), (P.nw,))
    return max(_scale(out.lam_w), _scale(np.pi * rb * out.extras["sigma_max"])) + 1.0


def check_output(oj, on, P, what=""):
    assert oj.lam_w.shape == on.lam_w.shape and oj.G.shape == on.G.shape
    err = np.abs(oj.lam_w - on.lam_w).max(initial=0.0)
    assert err <= TOL["force_rel"] * force_scale(on, P), (what, "lam_w", err)
    err = np.abs(oj.G - on.G).max(initial=0.0)
    assert err <= TOL["G_rel"] * _scale(on.G, 1.0), (what, "G", err)
    assert set(oj.extras) == set(on.extras)
    for k, v in on.extras.items():
        err = np.abs(oj.extras[k] - v).max(initial=0.0)
        assert err <= TOL["extras_rel"] * _scale(v, 1e-300), (what, k, err)
    # exact zeros stay exact: the unused moments, the wheels out of contact
    assert np.array_equal(oj.lam_w == 0.0, on.lam_w == 0.0), what


def check_state(law, P, Sj, Sn, stress_rel, length_rel, what=""):
    r = np.broadcast_to(np.asarray(P.r, dtype=float), (P.nw,))[:, None]
    stress = max(_scale(Sn.sigma), _scale(Sn.tau)) + 1.0            # Pa
    for name in ("phi", "psi", "z", "fresh"):       # no transcendental function: bit-identical
        np.testing.assert_array_equal(getattr(Sj, name), getattr(Sn, name), err_msg=f"{what} {name}")
    # a stress is a stiffness times a difference of lengths (σ = k_n (δ − z_p), τ = k_s Δj^e):
    # the lengths' round-off times the stiffness is part of the stress scale (a stiff soil's σ
    # carries k_n r · 1e-16 of noise however small σ is)
    b = np.broadcast_to(np.asarray(P.b, dtype=float), (P.nw,))
    elastic = {"sigma": float(np.max(law.k_n(b) * r[:, 0])), "tau": law.k_s() * law.soil.K}
    for name in ("sigma", "tau"):
        err = np.abs(getattr(Sj, name) - getattr(Sn, name)).max()
        assert err <= stress_rel * (stress + elastic[name]), (what, name, err, stress)
    for name in ("delta", "zeta"):
        err = (np.abs(getattr(Sj, name) - getattr(Sn, name)) / r).max()
        assert err <= length_rel, (what, name, err)
    err = np.abs(Sj.kappa - Sn.kappa).max()
    assert err <= length_rel * law.soil.K, (what, "kappa", err)
    assert Sj.ready and Sj.nw == Sn.nw


# ------------------------------------------------------------------------- random problems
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


@pytest.mark.parametrize("option", sorted(OPTIONS))
@pytest.mark.parametrize("soil_name", SOILS)
def test_random_histories_match_numpy(soil_name, option):
    """Random problems and random histories (the state of the previous step, then a new
    problem now and then), both paths on every step."""
    rng = np.random.default_rng(zlib.crc32(f"{soil_name}/{option}".encode()))
    law = ElastoplasticLaw(soil=get_soil(soil_name), **OPTIONS[option])
    for trial in range(12):
        nw = int(rng.integers(1, 7))
        P = random_problem(rng, nw)
        S = law.initial_state(nw)
        for k in range(int(rng.integers(5, 60))):
            u_next = P.u_c + rng.normal(0.0, 0.01, P.u_c.shape)
            Sj, Sn = compare(law, P, S, u_next, f"{soil_name}/{option} trial {trial} step {k}")
            S = Sn if rng.random() < 0.5 else Sj          # either path's state is a valid state
            if rng.random() < 0.1:
                P = random_problem(rng, nw)               # a jump: new geometry and velocities
            else:                                          # a continuous history: sink, move on
                z = np.maximum(P.z - P.h * u_next[:, 2], 0.0)
                P = make_problem(P.h, P.r, P.b, z, u_next)


def _rolling(nw=1, r=0.15, b=0.1, z=0.03, v_x=0.2, omega=None, v_l=0.0, v_n=0.0, h=1e-3):
    omega = v_x / r if omega is None else omega
    u_c = np.tile([v_x - r * omega, v_l, v_n, 0.0, omega, 0.0], (nw, 1))
    return make_problem(h, np.full(nw, r), np.full(nw, b), np.full(nw, z), u_c)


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
    "phase_clip": dict(v_x=400.0, omega=-3000.0),             # |v| h > 0.45 r: clipped motion
}


@pytest.mark.parametrize("case", sorted(EDGE))
@pytest.mark.parametrize("option", ["default", "rear_ratio", "entry_precompaction", "sharp_peak"])
def test_edge_cases_match_numpy(case, option):
    """Each edge case held for 250 steps from virgin soil (when the wheel moves, soil and rim
    points cross the seams of their rings every ~20 steps and re-enter), both paths on every step
    from the same state."""
    law = ElastoplasticLaw(soil=get_soil("azimi_2013"), **OPTIONS[option])
    P = _rolling(nw=2, **EDGE[case])
    S = law.initial_state(2)
    for k in range(250):
        S, _ = compare(law, P, S, P.u_c, f"{case}/{option} step {k}")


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
    for k in range(300):
        S, _ = compare(law, P, S, u_c, f"mixed step {k}")


def test_compiled_path_leaves_inputs_and_state_untouched_and_is_deterministic():
    """The compiled advance reuses the arrays of the evaluate it follows; nothing the caller
    holds (problem, old state, the LawOutput) changes, and advance without the matching
    evaluate gives the same state bit for bit."""
    rng = np.random.default_rng(3)
    law = ElastoplasticLaw(soil=get_soil("dry_sand"))
    P = random_problem(rng, 4)
    S = law.initial_state(4)
    for _ in range(50):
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
    # the two paths' caches are separate: NumPy advance after a compiled evaluate recomputes
    law.evaluate(P, S)
    ref = law.advance_numpy(P, S, u_next, o.lam_w)
    check_state(law, P, new, ref, TOL["stress_rel"], TOL["length_rel"], "cache")


def test_inconsistent_shapes_are_refused():
    """The kernels read without bounds checks; a state of another wheel count, or a u_next of the
    wrong shape, is an error (as broadcasting makes it in the NumPy path), not a wild read."""
    law = ElastoplasticLaw(soil=get_soil("dry_sand"))
    P3, P2 = _rolling(nw=3), _rolling(nw=2)
    S3 = law.advance(P3, law.initial_state(3), P3.u_c, law.evaluate(P3, law.initial_state(3)).lam_w)
    with pytest.raises(ValueError):
        law.evaluate(P2, S3)
    with pytest.raises(ValueError):
        law.advance(P3, S3, P3.u_c[:2], np.zeros((3, 6)))
    with pytest.raises(ValueError):
        law.advance(P3, S3, P3.u_c[:, :5], np.zeros((3, 6)))


def test_dispatch_follows_the_flag(monkeypatch):
    """``_jit.ENABLED`` is read at call time: False selects the NumPy path bit for bit."""
    law = ElastoplasticLaw(soil=get_soil("dry_sand"))
    P = _rolling(nw=3, z=0.03, v_x=0.1, omega=1.2)
    S = law.initial_state(3)
    monkeypatch.setattr(_jit, "ENABLED", False)
    o = law.evaluate(P, S)
    np.testing.assert_array_equal(o.lam_w, law.evaluate_numpy(P, S).lam_w)
    new = law.advance(P, S, P.u_c, o.lam_w)
    ref = law.advance_numpy(P, S, P.u_c, o.lam_w)
    for k in ("delta", "zeta", "sigma", "tau", "kappa"):
        np.testing.assert_array_equal(getattr(new, k), getattr(ref, k))


# ---------------------------------------------------------------------- a real rover run
FLAT = SCENARIOS / "rocker_bogie_flat_sand.toml"
RUN_S = 1.2        # s: 0.5 s of settling, then the wheels spin up (the ramp to 0.8 rad/s)


class Recorder:
    """Wraps the simulator's law and records every (problem, u_next) it is given."""

    def __init__(self, law, numpy_path=False):
        self.law, self.numpy_path, self.steps = law, numpy_path, []

    def __getattr__(self, name):
        return getattr(self.law, name)

    def evaluate(self, P, S):
        return (self.law.evaluate_numpy if self.numpy_path else self.law.evaluate)(P, S)

    def advance(self, P, S, u_next, lam):
        self.steps.append((P, np.array(u_next, copy=True)))
        return (self.law.advance_numpy if self.numpy_path else self.law.advance)(P, S, u_next, lam)


def run_flat(duration, numpy_path=False):
    scn = load_scenario(FLAT, [f"sim.duration={duration}"], law="elastoplastic")
    sim, q0, v0 = build(scn)
    rec = Recorder(sim.law, numpy_path)
    sim.law = rec
    trace = simulate(sim, q0, v0, duration, record_every=10)
    return rec, trace


@pytest.fixture(scope="module")
def flat_run():
    return run_flat(RUN_S)


def test_recorded_run_replayed_through_both_paths(flat_run):
    """The ContactProblems of a real rocker–bogie run (six wheels, settling, then spinning up),
    replayed open loop through both paths from the same initial state: forces and G agree at
    every step, the whole state at every step and after the last."""
    rec, _ = flat_run
    law = rec.law
    assert len(rec.steps) >= 1000 and rec.steps[0][0].nw == 6
    Sj = Sn = law.initial_state(6)
    soil_seams = 0
    for k, (P, u_next) in enumerate(rec.steps):
        oj, on = law.evaluate(P, Sj), law.evaluate_numpy(P, Sn)
        check_output(oj, on, P, f"step {k}")
        Sj = law.advance(P, Sj, u_next, oj.lam_w)
        Sn = law.advance_numpy(P, Sn, u_next, on.lam_w)
        check_state(law, P, Sj, Sn, TOL["chain_rel"], TOL["chain_rel"], f"step {k}")
        soil_seams += int(Sn.fresh.sum())
    # the run did what it is meant to exercise: contact, shear, both lattices through their seams
    assert np.all(Sn.z > 0.01) and np.all(Sn.kappa.max(axis=1) > 0.0)
    assert soil_seams > 0 and np.all(np.minimum(Sn.psi, law.n_rim - Sn.psi) > 2.0)
    check_state(law, rec.steps[-1][0], Sj, Sn, TOL["stress_rel"], TOL["length_rel"], "final")


def test_closed_loop_run_matches_numpy_law(flat_run):
    """The same scenario with the law on its NumPy path, same integrator: the trajectories
    differ by round-off only (the law feeds back through the dynamics for 1 s)."""
    _, tr_j = flat_run
    _, tr_n = run_flat(1.0, numpy_path=True)
    n = len(tr_n["time"])
    for ch in ("q", "v", "wheel_sinkage", "wheel_slip"):
        err = np.abs(tr_j[ch][:n] - tr_n[ch]).max()
        assert err <= TOL["trace_abs"], (ch, err)
    force = np.abs(tr_j["wheel_force"][:n] - tr_n["wheel_force"]).max()
    assert force <= TOL["trace_force_rel"] * np.abs(tr_n["wheel_force"]).max(), force
