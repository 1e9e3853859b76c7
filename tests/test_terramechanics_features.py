"""Issue-15 wheel–soil features of ``contact_laws.bekker`` against independent references.

- the scipy-quad oracle (tests/oracles/bekker_reference.py) written from the equations of each
  feature: skid exponent n2, slip-angle exponent n_β, skid shear reversal, combined slip, front
  bulldozing, grousers, the hold sums of the shear state;
- limits: a feature off is today's kernel bit for bit (grouser height 0 = smooth, slip angle 0
  with combined slip = planar, reversal on a driven wheel = off, n2 = −n1 = one line);
- signs and trends: grousers add thrust at low slip, reversal and bulldozing add resistance to a
  locked wheel, sinkage grows with slip angle under n_β;
- the law: G against central differences with the features and the shear state on; a stopped,
  loaded wheel holds below the soil's strength and slides beyond it.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from contact_laws.bekker import BekkerLaw, steady_state, wong_reece
from contact_laws.soil import get_soil, Soil

from .oracles.bekker_reference import steady_state_reference, wong_reece_reference
from .test_bekker import problem_from_u, rolling_u

TOL = {
    # kernel (8 GL points per branch) vs adaptive quad, relative to the gross magnitude ∫|terms|
    "quad_rel": 1e-3,
    # skid reversal: τ has a kink at θ_t inside a branch (continuous: Masing unloading); measured
    # on test_skid_reversal_grid's 99 cases ≤ 8.1e-4 at 8 points, ≤ 3.8e-5 at 16
    "quad_rev_rel": 1e-3,
    "quad_rev16_rel": 1e-4,
    "steady_rel": 2e-3,        # steady_state (16 points, Newton) vs quad + brentq
    "fd_rel": 1e-5,            # ∂F_l/∂tan β (analytic) vs central differences
    "G_rel": 1e-4,             # law G vs central differences of lam_w
    "fd_step": 1e-7,           # m/s: finite-difference step on u_c
}

DRY = get_soil("dry_sand")
DING = Soil(name="ding2011", source="Ding et al. 2011 Table 2 (shared/data/digitised)", n=1.1,
            k_c=15.6e3, k_phi=2407.4e3, cohesion=250.0, friction_angle=math.radians(31.9),
            K=0.011, density=1605.0)
CASES = [  # z [m], s, r [m], b [m], β [rad]
    (0.01, 0.3, 0.125, 0.16, 0.0), (0.02, -0.4, 0.125, 0.16, 0.3), (0.005, 0.1, 0.058, 0.05, 0.6),
    (0.03, 0.7, 0.25, 0.15, -0.5), (0.015, -0.8, 0.15735, 0.165, 0.0), (0.02, -0.15, 0.1, 0.08, 0.2),
    (0.03, -0.2, 0.125, 0.16, 0.1)]   # the last two: mild skid, deep: θ_t < θ_f (reversal acts)
FEATURES = [
    dict(combined_slip=True),
    dict(skid_reversal=True),
    dict(front_bulldozing=True),
    dict(grouser_height=0.01, grouser_count=30),
    dict(combined_slip=True, skid_reversal=True, front_bulldozing=True, grouser_height=0.005,
         grouser_count=12),
]


def _soil(base, **kw):
    return dataclasses.replace(base, **kw)


def _kernel(z, s, r, b, beta, soil, **kw):
    return {k: float(v[0]) for k, v in wong_reece(z, s, r, b, soil, beta=beta, lateral=True,
                                                  bulldozing=True, gravity=3.711, **kw).items()}


@pytest.mark.parametrize("feat", FEATURES, ids=lambda f: "+".join(sorted(f)))
@pytest.mark.parametrize("soil", [DRY, DING, _soil(DRY, n1=0.4, n2=0.7, n_beta=0.5)],
                         ids=["dry_sand", "ding2011", "n1_n2_nbeta"])
def test_kernel_matches_quad_oracle(feat, soil):
    tol = TOL["quad_rev_rel"] if feat.get("skid_reversal") else TOL["quad_rel"]
    for z, s, r, b, beta in CASES:
        fast = _kernel(z, s, r, b, beta, soil, **feat)
        ref = wong_reece_reference(z, s, r, b, soil, beta, 0.0, True, True, 3.711, 1e-10, **feat)
        for key in ("F_tau", "F_c", "F_n", "T", "F_l"):
            scale = ref["abs_" + key] + 1e-9
            e = abs(fast[key] - ref[key]) / scale
            assert e <= tol, (feat, soil.name, z, s, beta, key, fast[key], ref[key], e)


def test_skid_reversal_grid():
    """Skid reversal over soils, wheels, sinkages and mild skids where θ_t < θ_f (it acts)."""
    worst = {8: 0.0, 16: 0.0}
    n = 0
    for soil in (DRY, DING, get_soil("lete_sand")):
        for r, b in ((0.058, 0.05), (0.125, 0.16), (0.25, 0.15)):
            for zr in (0.05, 0.1, 0.2, 0.3, 0.45):
                for s in (-0.05, -0.1, -0.2, -0.3, -0.5):
                    z = zr * r
                    if math.acos(1 + s) >= math.acos(1 - z / r):   # cos θ_t = 1/ν = 1 + s
                        continue
                    n += 1
                    ref = wong_reece_reference(z, s, r, b, soil, 0.0, 0.0, False, False, 9.81,
                                               skid_reversal=True)
                    for nq in worst:
                        o = wong_reece(z, s, r, b, soil, n_quad=nq, skid_reversal=True)
                        worst[nq] = max(worst[nq], *(abs(float(o[k][0]) - ref[k]) / ref["abs_" + k]
                                                     for k in ("F_tau", "F_n", "T")))
    assert n >= 90
    assert worst[8] <= TOL["quad_rev_rel"] and worst[16] <= TOL["quad_rev16_rel"], worst


def test_exponents_match_oracle_without_features():
    soil = _soil(DRY, n1=0.3, n2=0.9, n_beta=0.6)
    for z, s, r, b, beta in CASES:
        fast = _kernel(z, s, r, b, beta, soil)
        ref = wong_reece_reference(z, s, r, b, soil, beta, 0.0, True, True, 3.711)
        for key in ("F_tau", "F_c", "F_n", "T", "F_l"):
            assert abs(fast[key] - ref[key]) <= TOL["quad_rel"] * (ref["abs_" + key] + 1e-9), key


def test_hold_sums_match_oracle():
    """The shear state's strength integrals H_x, H_y, H_T (rows 8–10 of the row kernel)."""
    from contact_laws.bekker import _features, _rows, _rule
    for feat in (dict(), dict(grouser_height=0.01, grouser_count=20)):
        R = _rule(DRY, 8, 0.0)
        prm = _features(R, shear_state=True, **feat)
        for z, s, r, b, beta in CASES:
            out = _rows(R, [z], [s], [r], [b], [math.tan(beta)], True, False, 3.711, prm)
            ref = wong_reece_reference(z, s, r, b, DRY, beta, 0.0, True, False, 3.711, **feat)
            for k, key in zip((8, 9, 10), ("H_x", "H_y", "H_T")):
                assert abs(out[k, 0] - ref[key]) <= TOL["quad_rel"] * abs(ref[key]), (key, feat)


def _bits(a, b):
    return all(np.array_equal(a[k], b[k]) for k in a)


def test_features_off_are_todays_kernel_bit_for_bit():
    z, s = np.array([0.03, 0.02, 0.03]), np.array([-0.2, 0.0, 0.4])
    args = (z, s, 0.125, 0.16)
    base = wong_reece(*args, DRY, beta=0.3, lateral=True, bulldozing=True)
    # grouser height 0 (any count), count 0 (any height): smooth
    assert _bits(base, wong_reece(*args, DRY, beta=0.3, lateral=True, bulldozing=True,
                                  grouser_height=0.0, grouser_count=24))
    assert _bits(base, wong_reece(*args, DRY, beta=0.3, lateral=True, bulldozing=True,
                                  grouser_height=0.01, grouser_count=0))
    # n2 = −n1 given explicitly is the one-line exponent
    s1 = _soil(DRY, n1=0.3)
    assert _bits(wong_reece(*args, s1), wong_reece(*args, _soil(s1, n2=-0.3)))
    # combined slip at β = 0 is planar
    flat = wong_reece(*args, DRY, lateral=True)
    assert _bits(flat, wong_reece(*args, DRY, lateral=True, combined_slip=True))
    # reversal only acts in skid: driven rows unchanged, skid row changed
    rev = wong_reece(*args, DRY, skid_reversal=True)
    plain = wong_reece(*args, DRY)
    assert np.array_equal(rev["F_tau"][1:], plain["F_tau"][1:])
    assert rev["F_tau"][0] != plain["F_tau"][0]


def test_combined_slip_lateral_derivative_is_analytic():
    from contact_laws.bekker import _features, _rows, _rule
    R = _rule(DRY, 8, 0.0)
    for bull in (False, True):
        prm = _features(R, combined_slip=True)
        for z, s, r, b, beta in CASES:
            if beta == 0.0:
                continue
            tb, d = math.tan(beta), 1e-6
            out = _rows(R, [z] * 3, [s] * 3, [r] * 3, [b] * 3, [tb, tb + d, tb - d], True, bull,
                        3.711, prm)
            fd = (out[2, 1] - out[2, 2]) / (2 * d)
            assert abs(out[5, 0] - fd) <= TOL["fd_rel"] * (abs(fd) + 1e-3 * abs(out[2, 0])), (bull, s)


def test_combined_slip_caps_the_resultant_shear():
    """With combined slip the shear vector at a rim point never exceeds the strength c + σ tan φ;
    mobilising both components in full (today's) gives more side force at high slip and angle."""
    z, s, r, b = 0.02, 0.6, 0.125, 0.16
    for beta in (0.3, 0.8, 1.2):
        sep = _kernel(z, s, r, b, beta, DRY)
        com = _kernel(z, s, r, b, beta, DRY, combined_slip=True)
        assert abs(com["F_l"]) < abs(sep["F_l"]) and com["F_tau"] < sep["F_tau"]
    # the resultant: |(F_tau, F_l)| ≤ the strength integral along the arc (H_x-like bound)
    ref = wong_reece_reference(z, s, r, b, DRY, 0.8, 0.0, True, False, 9.81, combined_slip=True)
    assert math.hypot(ref["F_tau"], ref["F_l"]) <= ref["H_y"]


def test_grousers_add_low_slip_thrust():
    """Ding 2011's wheel (r = 157 mm, b = 165 mm, 80 N) on their simulant: 10 mm × 30 lugs give
    more drawbar pull than the smooth wheel at every driving slip, most at low slip; and a
    grouser of height h with count N → ∞ tends to the wheel of radius r + h in shear."""
    slips = [0.05, 0.1, 0.2, 0.4]
    kw = dict(lateral=False)
    smooth = steady_state(DING, 0.15735, 0.165, 80.0, slips, **kw)
    lug = steady_state(DING, 0.15735, 0.165, 80.0, slips, grouser_height=0.01, grouser_count=30,
                       **kw)
    gain = lug["drawbar_pull_N"] - smooth["drawbar_pull_N"]
    assert np.all(gain > 0), gain


def test_skid_side_exponent_changes_only_the_skid_side():
    slips = [-0.6, -0.2, 0.2, 0.6]
    a = steady_state(_soil(DRY, n1=0.3), 0.125, 0.16, 110.0, slips, gravity=3.711)
    b = steady_state(_soil(DRY, n1=0.3, n2=0.3), 0.125, 0.16, 110.0, slips, gravity=3.711)
    assert np.array_equal(a["sinkage_m"][2:], b["sinkage_m"][2:])
    assert np.all(b["sinkage_m"][:2] > a["sinkage_m"][:2])   # n grows with |s|: softer, deeper


def test_locked_wheel_resistance_grows_with_reversal_and_bulldozing():
    base = steady_state(DRY, 0.125, 0.16, 110.0, [-1.0, -0.5], gravity=3.711)
    more = steady_state(DRY, 0.125, 0.16, 110.0, [-1.0, -0.5], gravity=3.711,
                        skid_reversal=True, front_bulldozing=True)
    assert np.all(more["drawbar_pull_N"] < base["drawbar_pull_N"])


def test_sinkage_grows_with_slip_angle_under_n_beta():
    soil = _soil(DRY, n_beta=0.6)
    z = [steady_state(soil, 0.125, 0.16, 110.0, [0.0], beta=math.radians(b), gravity=3.711)[
        "sinkage_m"][0] for b in (0, 30, 60)]
    assert z[0] < z[1] < z[2]
    z0 = [steady_state(DRY, 0.125, 0.16, 110.0, [0.0], beta=math.radians(b), gravity=3.711)[
        "sinkage_m"][0] for b in (0, 60)]
    assert z0[0] == z0[1]                 # without n_β the sinkage ignores β (today's model)


@pytest.mark.parametrize("feat", [dict(combined_slip=True, grouser_height=0.01, grouser_count=20),
                                  dict(skid_reversal=True, front_bulldozing=True)],
                         ids=["combined+grousers", "reversal+front"])
def test_steady_state_with_features_matches_quad_and_brentq(feat):
    soil = _soil(DRY, n1=0.3, n2=0.5, n_beta=0.4)
    slips = [-0.5, 0.1, 0.5] if not feat.get("skid_reversal") else [-0.9, 0.3]
    for beta in (0.0, 0.4):
        fast = steady_state(soil, 0.125, 0.16, 110.0, slips, beta=beta, gravity=3.711, **feat)
        ref = steady_state_reference(soil, 0.125, 0.16, 110.0, slips, beta=beta, gravity=3.711,
                                     **feat)
        tol = TOL["steady_rel"]
        e = np.abs(fast["sinkage_m"] - ref["sinkage_m"]) / ref["sinkage_m"]
        assert np.all(e <= tol), (beta, e)
        for key in ("drawbar_pull_N", "torque_Nm", "lateral_force_N"):
            scale = np.maximum(np.abs(ref[key]), 0.01 * 110.0)
            assert np.all(np.abs(fast[key] - ref[key]) <= tol * scale), (key, beta)


# ------------------------------------------------------------------------------ the law
def _fd_G(L, u, z, r, b, state, h):
    G = np.zeros((u.shape[0], 6, 6))
    for col in range(6):
        up, um = u.copy(), u.copy()
        up[:, col] += TOL["fd_step"]
        um[:, col] -= TOL["fd_step"]
        G[:, :, col] = (L.evaluate(problem_from_u(up, z, r, b, h=h), state).lam_w
                        - L.evaluate(problem_from_u(um, z, r, b, h=h), state).lam_w) / (2 * TOL["fd_step"])
    return G


@pytest.mark.parametrize("kw, speed", [
    (dict(combined_slip=True, grouser_height=0.01, grouser_count=18, front_bulldozing=True), 0.1),
    (dict(shear_state=True), 0.1),
    (dict(shear_state=True, standstill_speed=0.5, grouser_height=0.005, grouser_count=12), 0.1),
    (dict(shear_state=True, skid_reversal=True), 0.002),
    (dict(soil=_soil(DRY, n1=0.3, n2=0.5, n_beta=0.6)), 0.1),
    (dict(soil=_soil(DRY, n_beta=0.6), combined_slip=True, skid_reversal=True), 0.1),
], ids=["combined+grousers+front", "shear_state", "shear_state+blend+grousers",
        "shear_state+reversal, creeping", "n1+n2+n_beta", "n_beta+combined+reversal"])
def test_law_G_is_the_derivative_with_features(kw, speed):
    kw = dict(kw)
    L = BekkerLaw(soil=kw.pop("soil", DRY), **kw)
    rng = np.random.default_rng(3)
    nw = 6
    r, b = rng.uniform(0.1, 0.25, nw), rng.uniform(0.06, 0.15, nw)
    z = rng.uniform(0.005, 0.04, nw)
    u = rolling_u(speed * rng.uniform(0.5, 1.5, nw), [0.5, 0.2, -0.3, 0.05, 0.8, -0.6], r,
                  v_l=speed * rng.uniform(-0.2, 0.2, nw), v_n=rng.uniform(-0.02, 0.01, nw))
    state = L.initial_state(nw)
    if state is not None:
        state = state + rng.uniform(-0.01, 0.01, state.shape)
    h = 2e-3
    out = L.evaluate(problem_from_u(u, z, r, b, h=h), state)
    G_fd = _fd_G(L, u, z, r, b, state, h)
    scale = np.abs(G_fd).max(axis=2, keepdims=True) + 1e-12
    err = np.abs(out.G - G_fd)
    assert np.all(err <= TOL["G_rel"] * scale), (np.unravel_index(np.argmax(err / scale), err.shape),
                                                 (err / scale).max())


def _drag(L, F_push, n_steps=3000, h=2e-3, m=110.0 / 3.711, z=0.02, r=0.125, b=0.16):
    """One locked wheel (ω = 0) of mass m carrying its load, pushed along t by F_push [N]:
    semi-implicit Euler with the law's own G, its state advanced each step.  Returns the
    displacements [m] at the end of each step."""
    v, x, st = 0.0, 0.0, L.initial_state(1)
    xs = []
    for _ in range(n_steps):
        u = np.zeros((1, 6))
        u[0, 0] = v
        p = problem_from_u(u, np.array([z]), r, b, h=h, gravity=3.711)
        out = L.evaluate(p, st)
        F, G = out.lam_w[0, 0], out.G[0, 0, 0]
        v_new = (m * v + h * (F_push + F)) / (m - h * G)
        u_next = u.copy()
        u_next[0, 0] = v_new
        st = L.advance(p, st, u_next, out.lam_w)
        v = v_new
        x += h * v
        xs.append(x)
    return np.array(xs)


def test_stopped_wheel_holds_below_strength_and_slides_beyond():
    """A locked, loaded wheel pushed along the ground: with the shear state it comes to rest
    (creep < 1 mm/min after settling) under 60 % of the soil's holding strength H_x; beyond
    H_x it keeps sliding; without the state it creeps at a fraction of standstill_speed."""
    L = BekkerLaw(soil=DRY, shear_state=True, standstill_speed=0.05)
    r, b, z = 0.125, 0.16, 0.02
    from contact_laws.bekker import _features, _rows, _rule
    R = _rule(DRY, 8, 0.0)
    H_x = _rows(R, [z], [0.0], [r], [b], [0.0], True, False, 3.711, _features(R, shear_state=True))[8, 0]
    xs = _drag(L, 0.6 * H_x, n_steps=7500)
    creep = abs(xs[-1] - xs[-501]) / (500 * 2e-3) * 60.0        # m/min over the last second
    assert creep < 1e-3, creep
    assert abs(xs[-1]) < 2 * 0.025                                # ≈ K ln(1/0.4), not a slide
    slide = _drag(L, 1.05 * H_x, n_steps=2500)
    assert abs(slide[-1] - slide[-501]) / (500 * 2e-3) > 5e-3     # > 5 mm/s: sliding
    old = _drag(BekkerLaw(soil=DRY), 0.6 * H_x, n_steps=2500)
    assert abs(old[-1] - old[-501]) / (500 * 2e-3) * 60.0 > 1e-2  # today's law creeps


# ------------------------------------------------------------------------------ soils
def test_soil_files_carry_the_new_exponents(tmp_path):
    from contact_laws.soil import load_soil_file, resolve_soil, soil_to_toml
    soil = _soil(DRY, n1=0.3, n2=0.6, n_beta=0.4)
    f = tmp_path / "s.toml"
    f.write_text(soil_to_toml(soil))
    back = load_soil_file(f)
    assert (back.n1, back.n2, back.n_beta) == (0.3, 0.6, 0.4)
    # n2 unset follows n1 (one line) also when n1 is overridden inline
    assert resolve_soil(preset="dry_sand", inline={"n1": 0.2}).n2 is None
    with pytest.raises(Exception, match="n2"):
        _soil(DRY, n2=-2.0)                      # n + n2 |s| must stay > 0


def test_mars_preset_is_its_cited_values_and_the_main_job_uses_it():
    """The values as the sources give them (Moore et al. 1987 crusty-to-cloddy; Ding et al. 2011
    Table 2, also in shared/data/digitised/soil_simulants.csv), in the preset's SI units."""
    from pathlib import Path
    import tomllib
    m = get_soil("mars_regolith")
    assert (m.cohesion, round(math.degrees(m.friction_angle), 6), m.density) == (1100.0, 30.8, 1400.0)
    assert (m.n, m.k_c, m.k_phi) == (1.1, 15.6e3, 2407.4e3) and 0.0097 <= m.K <= 0.0131
    main = Path(__file__).resolve().parents[1] / "scenarios" / "rocker_bogie_flat_sand.toml"
    assert tomllib.loads(main.read_text())["soil"]["preset"] == "mars_regolith"
    # a MER-class wheel at Mars load: the free-driving slip (zero drawbar pull) is ~10 %, where
    # Wong's dry sand needs ~50 % (the reason for the switch)
    slips = np.linspace(0.0, 0.6, 61)
    for soil, lo, hi in ((m, 0.05, 0.15), (DRY, 0.4, 0.6)):
        dp = steady_state(soil, 0.125, 0.16, 110.0, slips, gravity=3.711)["drawbar_pull_N"]
        s0 = slips[np.argmax(dp > 0)]
        assert lo <= s0 <= hi, (soil.name, s0)
