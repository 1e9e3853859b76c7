"""Terrain with memory (rover_sim.deformable, issue 18): storage, geometry, mass balance, the
reloading law, multipass on the test bed and on the rover, berms, and continuing a run.

Each check is against something independent of the kernel it checks: a Python dict for the tile
map, hand geometry of the rim for the pressed cells, the exact mass balance, scipy ``quad`` of
Wong's reloading line for the law, the rigid terrain for a single pass, and the first pass for
the second.  The multipass ratios are printed (``pytest -s``) and listed in the README.
"""
from __future__ import annotations

import math
import os

import numpy as np
import pytest
from scipy import integrate

from contact_laws.soil import get_soil
from rover_sim import deformable as D
from rover_sim.deformable import DeformableTerrain, TerrainData
from rover_sim.scenario import build, load_scenario
from rover_sim.terrain import Flat
from rover_sim.trace import read_trace

from rover_sim.cli import main


def run_cli(argv):
    """``rover-sim ARGV`` in this process: (exit code, stdout, stderr); usable from a module
    fixture (capsys is per test)."""
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()

HERE = os.path.dirname(os.path.abspath(__file__))
SCEN = os.path.join(os.path.dirname(HERE), "scenarios")

TOL = {
    "volume_rel": 1e-12,     # mass balance Σ Δ² dh + Σ V_c over its scale: round-off only
    "geometry": 1e-12,       # m, pressed heights against the rim geometry written out here
    "bilinear": 1e-12,       # m, a plane sampled bilinearly
    "repose": 1e-9,          # m, a relaxed step above Δ tan α
    "law_quad": 1e-2,        # of the gross ∫|terms|: 8-point GL per branch vs quad (the reloading
    #                          line meets the fresh curve in a kink: measured 0.4 % at worst)
    "law_quad_32": 1e-3,     # the same with 32 points (measured 0.04 %): the rule converges
    "rigid_z": 1e-9,         # m, one pass on a deformable terrain vs the rigid one
    "rigid_f": 1e-6,         # N
}


def _terrain(**kw):
    kw.setdefault("cell", 0.02)
    return DeformableTerrain(Flat(), **kw)


# ------------------------------------------------------------------------------ storage
@pytest.mark.interp
def test_tiles_store_cells_as_a_dict_would():
    rng = np.random.default_rng(1)
    td = TerrainData(_terrain(), 1, capacity=2)       # tiny pool: it must grow
    ij = np.unique(np.concatenate([rng.integers(-10**6, 10**6, (300, 2)),
                                   rng.integers(-40, 40, (300, 2))]), axis=0)
    vals = rng.normal(size=(len(ij), 4))
    ref = {tuple(c): v for c, v in zip(ij.tolist(), vals)}
    td.load(ij, vals)
    got_ij, got = td.cells()
    assert len(got_ij) == len(ref)
    for c, v in zip(got_ij.tolist(), got):
        assert np.array_equal(ref[tuple(c)], v[:4]) and v[4] == 0.0     # j: none was loaded
    order = np.lexsort((got_ij[:, 1], got_ij[:, 0]))
    assert np.array_equal(order, np.arange(len(order)))
    tiles = {(i >> 4, j >> 4) for i, j in ij.tolist()}
    assert td.count == len(tiles)


@pytest.mark.interp
def test_memory_follows_touched_cells_not_extent():
    wh = _wheel_row(Cz=-0.01)
    sizes = []
    for half in (5.0, 500.0):                          # a 10 m and a 1 km map
        td = TerrainData(_terrain(extent=(-half, half, -half, half)), 1)
        for k in range(200):                          # drive 0.4 m
            wh[0, D.W_CX] = 0.002 * k
            td.press_rows(wh[:1])
        sizes.append((td.nbytes, td.count, len(td.cells()[0])))
    assert sizes[0] == sizes[1]


@pytest.mark.interp
def test_bilinear_reads_a_plane_exactly():
    td = TerrainData(_terrain(), 1)
    i, j = np.meshgrid(np.arange(-20, 20), np.arange(-20, 20), indexing="ij")
    ij = np.stack([i.ravel(), j.ravel()], 1)
    vals = np.zeros((len(ij), 4))
    vals[:, 0] = 1e-3 * ij[:, 0] - 2e-3 * ij[:, 1]
    vals[:, 1] = 5e-4 * ij[:, 1]
    td.load(ij, vals)
    rng = np.random.default_rng(2)
    for x, y in rng.uniform(-0.3, 0.3, (50, 2)):
        dh, zu = D._bilinear2(td.hk, td.hv, td.P, x, y, 0.02)
        assert abs(dh - (1e-3 * x / 0.02 - 2e-3 * y / 0.02)) < TOL["bilinear"]
        assert abs(zu - 5e-4 * y / 0.02) < TOL["bilinear"]


# ------------------------------------------------------------------------------ pressing
def _wheel_row(Cx=0.0, Cy=0.0, Cz=-0.01, r=0.15, b=0.10, k=4.1e5 / 0.1 + 4.1e5, n=0.8, on=1.0,
               push=0.0, direction=1.0):
    wh = np.zeros((1, D.N_W))
    wh[0, [D.W_CX, D.W_CY, D.W_CZ]] = Cx, Cy, Cz
    wh[0, [D.W_TX, D.W_TY, D.W_LX, D.W_LY]] = 1.0, 0.0, 0.0, 1.0
    wh[0, [D.W_TZ, D.W_NX, D.W_NY, D.W_NZ]] = 0.0, 0.0, 0.0, 1.0      # flat: n vertical
    wh[0, [D.W_R, D.W_B, D.W_K, D.W_N, D.W_ON, D.W_PUSH, D.W_DIR]] = r, b, k, n, on, push, direction
    return wh


@pytest.mark.interp
@pytest.mark.parametrize("kappa", [1.0, 0.4, 0.0])
def test_press_follows_the_rim_and_keeps_the_volume(kappa):
    cell, r, b, Cz, k, n = 0.02, 0.15, 0.10, -0.012, 8.2e6, 0.8
    k0, A_u = 2e8, 1e9                                # both terms of k_u = k_0 + A_u z_u
    td = TerrainData(_terrain(flow_fraction=kappa, avalanche_iterations=0), 1, k0=k0, A_u=A_u)
    td.press_rows(_wheel_row(Cz=Cz, r=r, b=b, k=k, n=n))
    ij, vals = td.cells()
    x, y = ij[:, 0] * cell, ij[:, 1] * cell
    under = (np.abs(x) < r) & (np.abs(y) <= b / 2)
    D_rim = -Cz - (r - np.sqrt(np.maximum(r * r - x * x, 0.0)))      # rim depth below the base
    pressed = under & (D_rim > 0)
    zu = D_rim[pressed]
    de = np.minimum(k * zu ** n / (k0 + A_u * zu), zu)               # Wong's rebound p_u / k_u
    assert np.all(de < 0.5 * zu)                                     # a rut is left
    assert np.allclose(vals[pressed, 1], zu, atol=TOL["geometry"], rtol=0)
    assert np.allclose(vals[pressed, 0], np.maximum(-zu, de - zu), atol=TOL["geometry"], rtol=0)
    assert np.allclose(vals[pressed, 2], k * zu ** n, rtol=1e-12)
    # nothing outside the patch but the rims changes; the rims only if soil is bulldozed
    rims = ~under & (np.abs(x) < r) & (np.abs(y) > b / 2) & (np.abs(y) <= b / 2 + 2 * cell)
    assert np.all(vals[~under & ~rims, 0] == 0.0)
    assert (np.all(vals[rims, 0] > 0.0) if kappa > 0 else np.all(vals[rims, 0] == 0.0))
    bal, scale = td.volume_balance()
    assert abs(bal) <= TOL["volume_rel"] * scale
    assert math.isclose(td.stats[D.S_MOVED], kappa * td.stats[D.S_PLASTIC], rel_tol=1e-12)


@pytest.mark.interp
def test_skidding_wheel_pushes_soil_ahead():
    td = TerrainData(_terrain(avalanche_iterations=0), 1, k0=2e8, A_u=0.0)
    td.press_rows(_wheel_row(Cz=-0.012, push=1.0))
    ij, vals = td.cells()
    x, y = ij[:, 0] * 0.02, ij[:, 1] * 0.02
    ahead = (x > 0.05) & (np.abs(y) <= 0.05) & (vals[:, 0] > 0)
    behind = (x < -0.05) & (np.abs(y) <= 0.05) & (vals[:, 0] > 0)
    assert ahead.any() and not behind.any()


@pytest.mark.interp
def test_avalanche_relaxes_loose_soil_to_the_angle_of_repose():
    cell, alpha = 0.02, math.radians(30.0)
    td = TerrainData(_terrain(repose_angle=alpha, avalanche_iterations=50, avalanche_every=1), 1)
    td.load(np.array([[2, 0], [3, 0]]), np.array([[0.06, 0, 0, 0], [0.03, 0, 0, 0]]))
    # a wheel in the air moving towards +x: it only relaxes its box behind its approach
    # (cells 1 … 7 along x: the box starts at i = 1, the approach beyond x = 0.14 m is left alone)
    wh = _wheel_row(Cx=0.12, Cz=0.5, direction=1.0)
    bal0, _ = td.volume_balance()                     # the pile's volume
    for _ in range(200):
        td.press_rows(wh)
    ij, vals = td.cells()
    H = {tuple(c): h for c, h in zip(ij.tolist(), vals[:, 0])}
    lim = cell * math.tan(alpha)
    for (i, j), h in H.items():
        for nb in ((i + 1, j), (i, j + 1)):
            if nb in H and 1 < i < 7 and abs(j) < 6:      # inside the relaxed part of the box
                assert abs(h - H[nb]) <= lim + TOL["repose"]
    bal, scale = td.volume_balance()
    assert abs(bal - bal0) <= TOL["volume_rel"] * scale
    assert max(H.values()) < 0.06                       # the pile did spread


@pytest.mark.interp
def test_an_intact_wall_below_the_rankine_height_stands():
    """A 3 cm rut wall of intact soil (dh ≤ 0) stands if the cohesion holds a cut that high;
    without cohesion it slumps."""
    cell = 0.02
    wall = np.array([[i, j] for i in range(-4, 5) for j in range(-4, 5)])
    vals = np.zeros((len(wall), 4))
    vals[wall[:, 1] <= 0, 0] = -0.03                  # a rut for j ≤ 0
    for h_c, stands in ((0.1, True), (0.0, False)):
        td = TerrainData(_terrain(avalanche_iterations=20, avalanche_every=1), 1, h_c=h_c)
        td.load(wall, vals)
        td.press_rows(_wheel_row(Cz=0.5, direction=0.0))
        _, got = td.cells()
        assert np.array_equal(got[:, 0], vals[:, 0]) == stands
    assert D.critical_height(1000.0, math.radians(30), 1600.0, 9.81) == pytest.approx(
        4 * 1000.0 / (1600.0 * 9.81) * math.tan(math.radians(60)), rel=1e-12)


# ------------------------------------------------------------------------------ the law
def _reload_reference(z, s, r, b, soil, z_r, z_u):
    """F_n, F_c of Wong–Reece with σ = max(k dⁿ, Wong's reloading line) (contact_laws.bekker,
    "Repetitive loading"), written from the equations and integrated by quad."""
    kv = soil.k_c / b + soil.k_phi
    n = soil.n
    k_u = soil.unload_k0 + soil.unload_A_u * z_u
    th_f = math.acos(1.0 - z / r)
    th_m = (soil.c1 + soil.c2 * s) * th_f
    th_r = 0.0

    def sig_front(th):
        d = r * (math.cos(th) - math.cos(th_f))
        D_ = d + z_r
        rel = kv * D_ ** n if D_ > z_u else max(kv * z_u ** n - k_u * (z_u - D_), 0.0)
        return max(kv * max(d, 0.0) ** n, rel)

    def sig(th):
        if th >= th_m:
            return sig_front(th)
        return sig_front(th_f - (th - th_r) * (th_f - th_m) / (th_m - th_r))

    def tau(th):
        j = r * ((th_f - th) - (1 - s) * (math.sin(th_f) - math.sin(th)))
        return (soil.cohesion + sig(th) * math.tan(soil.friction_angle)) * (1 - math.exp(-j / soil.K))

    q = lambda f: sum(integrate.quad(f, a, c, limit=200, epsabs=0, epsrel=1e-10)[0]
                      for a, c in ((th_r, th_m), (th_m, th_f)))
    F_n = r * b * q(lambda t: sig(t) * math.cos(t) + tau(t) * math.sin(t))
    F_c = r * b * q(lambda t: sig(t) * math.sin(t))
    gross = r * b * q(lambda t: abs(sig(t)) + abs(tau(t)))
    return F_n, F_c, gross


@pytest.mark.parametrize("z, z_r, z_u", [(0.02, 0.025, 0.03), (0.01, 0.028, 0.03), (0.03, 0.0, 0.0),
                                         (0.015, 0.01, 0.03)])
def test_bekker_reloading_line_against_quad(z, z_r, z_u):
    from contact_laws.bekker import _rows, _rule

    soil = get_soil("lete_sand")
    r, b, s = 0.15, 0.10, 0.2
    F_n, F_c, gross = _reload_reference(z, s, r, b, soil, z_r, z_u)
    for nq, tol in ((8, TOL["law_quad"]), (32, TOL["law_quad_32"])):
        out = _rows(_rule(soil, nq, 0.0), z, s, r, b, 0.0, False, False, 9.81, z_r=z_r, z_u=z_u)
        assert abs(out[3, 0] - F_n) <= tol * gross
        assert abs(out[1, 0] - F_c) <= tol * gross


def test_virgin_history_is_the_textbook_law_bit_for_bit():
    from contact_laws.bekker import _rows, _rule

    soil = get_soil("dry_sand")
    R = _rule(soil, 8, 0.0)
    z = np.linspace(0.001, 0.05, 7)
    s, r, b, tb = (np.full(7, v) for v in (0.3, 0.2, 0.15, 0.1))
    a = _rows(R, z, s, r, b, tb, True, True, 9.81)
    b_ = _rows(R, z, s, r, b, tb, True, True, 9.81, z_r=np.zeros(7), z_u=np.zeros(7))
    assert np.array_equal(a, b_)


# ------------------------------------------------------------------------------ runs
def _trace(tmp_path, name, scenario, *args):
    out = str(tmp_path / f"{name}.npz")
    code, _, err = run_cli(["run", scenario, "-o", out, *args])
    assert code == 0, err
    return read_trace(out), out


def _late(tr, key, frac=0.6):
    m = tr["time"] > frac * tr["time"][-1]
    return tr[key][m].mean(axis=0)


def test_one_pass_on_flat_ground_is_todays_contact(tmp_path):
    sc = os.path.join(SCEN, "single_wheel_multipass.toml")
    de, _ = _trace(tmp_path, "de", sc, "--set", "sim.duration=2.0")
    ri, _ = _trace(tmp_path, "ri", sc, "--set", "sim.duration=2.0", "--set", "terrain.deformable=false")
    assert np.max(np.abs(de["wheel_sinkage"] - ri["wheel_sinkage"])) <= TOL["rigid_z"]
    assert np.max(np.abs(de["wheel_force"] - ri["wheel_force"])) <= TOL["rigid_f"]
    assert np.max(np.abs(de["wheel_torque"] - ri["wheel_torque"])) <= TOL["rigid_f"]
    assert de["terrain_dh"].min() < -2e-3                  # and it did leave a rut


def test_multipass_on_the_test_bed(tmp_path):
    """Second pass over the first pass's rut, same load and slip (Wong's repetitive loading):
    less sinkage below the surface met, a rut deepened by less than the first pass dug it, and
    less motion resistance R = T/r − DP.  Sign as the multipass literature has it (Wong, Theory
    of Ground Vehicles §2.4; Holm 1969, J. Terramechanics 6(3)); the sizes are reported."""
    sc = os.path.join(SCEN, "single_wheel_multipass.toml")
    p1, f1 = _trace(tmp_path, "pass1", sc)
    p2, _ = _trace(tmp_path, "pass2", sc, "--terrain-from", f1)
    r = 0.15
    z1, z2 = _late(p1, "wheel_sinkage")[0], _late(p2, "wheel_sinkage")[0]
    R1 = _late(p1, "wheel_torque")[0] / r - _late(p1, "wheel_force")[0, 0]
    R2 = _late(p2, "wheel_torque")[0] / r - _late(p2, "wheel_force")[0, 0]
    centre = lambda tr: (tr["terrain_ij"][:, 1] == 0) & (tr["terrain_ij"][:, 0] > 5) & \
        (tr["terrain_ij"][:, 0] < 20)
    zu1 = p1["terrain_zu"][centre(p1)].mean()
    zu2 = p2["terrain_zu"][centre(p2)].mean()
    print(f"\nmultipass (test bed, lete_sand, 164.8 N, s = 0.2): sinkage {1e3 * z1:.1f} -> "
          f"{1e3 * z2:.1f} mm ({z2 / z1:.2f}), rut {1e3 * zu1:.1f} mm deepened by "
          f"{1e3 * (zu2 - zu1):.1f} mm ({(zu2 - zu1) / zu1:.2f}), motion resistance {R1:.2f} -> "
          f"{R2:.2f} N ({R2 / R1:.2f})")
    assert z2 < 0.9 * z1
    assert 0.0 < zu2 - zu1 < 0.8 * zu1
    assert R2 < R1


def test_cells_accumulate_the_rims_slip_as_shear_displacement(tmp_path):
    """At 20 % slip the rim slips over the soil at |v_t| = s/(1 − s) · v (DESIGN §3: v = (1 − s)
    rω, v_t = v − rω); a cell on the centre line is under the rim while the wheel travels the
    front chord x_f = √(2 r z) and, behind the bottom, the chord x_r = √(2 r δ_e) over which the
    soil rebounds against the rim (δ_e = p_max / k_u), so it holds
    j ≈ |v_t| (x_f + x_r) / v = s/(1 − s) · (x_f + x_r)."""
    sc = os.path.join(SCEN, "single_wheel_multipass.toml")
    tr, _ = _trace(tmp_path, "shear", sc)
    s, r, z = 0.2, 0.15, _late(tr, "wheel_sinkage")[0]
    ij, j = tr["terrain_ij"], tr["terrain_j"]
    centre = (ij[:, 1] == 0) & (ij[:, 0] > 8) & (ij[:, 0] < 20)     # the steady part of the strip
    d_e = tr["terrain_pmax"][centre].mean() / get_soil("lete_sand").unload_k0   # k_u constant
    expect = s / (1 - s) * (math.sqrt(2 * r * z) + math.sqrt(2 * r * d_e))
    got = j[centre].mean()
    print(f"\nshear displacement of the cells: {1e3 * got:.2f} mm, s/(1-s) (x_f + x_r) = {1e3 * expect:.2f} mm")
    assert abs(got - expect) <= 0.2 * expect


def test_multipass_with_the_elastoplastic_law(tmp_path):
    """The elastoplastic law reads the history too: soil entering its window is hardened to the
    depth it was pressed to, so the second pass sinks less below the surface it meets."""
    sc = os.path.join(SCEN, "single_wheel_multipass.toml")
    args = ("--law", "elastoplastic", "--set", "sim.duration=3.0")
    p1, f1 = _trace(tmp_path, "ep1", sc, *args)
    p2, _ = _trace(tmp_path, "ep2", sc, *args, "--terrain-from", f1)
    z1, z2 = _late(p1, "wheel_sinkage")[0], _late(p2, "wheel_sinkage")[0]
    print(f"\nmultipass (elastoplastic, test bed, lete_sand, s = 0.2): sinkage {1e3 * z1:.1f} -> "
          f"{1e3 * z2:.1f} mm ({z2 / z1:.2f})")
    assert z2 < 0.9 * z1


@pytest.mark.parametrize("name", ["rocker_bogie_slope_20deg", "rocker_bogie_rough_terrain"])
def test_one_pass_on_a_slope_is_todays_contact(tmp_path, name):
    """A sloped base: the rim is pressed into the slope in the wheel's own plane (t, n), so the
    cells just outside a settling wheel's patch stay untouched and it sees the base.  Without
    bulldozing: this rover slides down the 20° slope as it settles, and the soil a skidding wheel
    pushes ahead of itself is rightly in its way.  The height map (not a plane) is read in Python
    between the two terrain kernels."""
    sc = os.path.join(SCEN, f"{name}.toml")
    args = ("--set", "sim.duration=0.4")
    de, _ = _trace(tmp_path, "sde", sc, *args, "--set", "terrain.deformable=true", "--set",
                   "terrain.flow_fraction=0.0")
    ri, _ = _trace(tmp_path, "sri", sc, *args)
    # one pass lasts until a wheel first leaves the soil it pressed: a wheel that bounces meets
    # its own rut on the deformable terrain (rightly), and whether one bounces on the rough
    # terrain hangs on round-off (a one-ulp change of M flips a lift-off at t = 0.26 s)
    on = de["wheel_in_contact"] | ri["wheel_in_contact"]
    left = np.flatnonzero(np.any(on[:-1] & ~(de["wheel_in_contact"][1:] & ri["wheel_in_contact"][1:]),
                                 axis=1))
    k = left[0] + 1 if left.size else len(on)
    assert np.all(on[:k].any(axis=0))                 # every wheel touched within the window
    assert np.max(np.abs(de["wheel_sinkage"][:k] - ri["wheel_sinkage"][:k])) <= TOL["rigid_z"]
    assert np.max(np.abs(de["wheel_force"][:k] - ri["wheel_force"][:k])) <= TOL["rigid_f"]
    assert de["terrain_zu"].max() > 0.0


def test_compare_checks_the_deformed_surface(tmp_path):
    from rover_sim.testing import compare_traces

    sc = os.path.join(SCEN, "single_wheel_multipass.toml")
    _, f1 = _trace(tmp_path, "a", sc, "--set", "sim.duration=0.5")
    _, f2 = _trace(tmp_path, "b", sc, "--set", "sim.duration=0.5", "--set", "terrain.cell=0.025")
    same = compare_traces(f1, f1)
    assert same.passed and any(r.channel == "terrain_dh" and r.n_samples > 0 for r in same.series)
    other = compare_traces(f1, f2, channels=["terrain_dh"])
    assert not other.passed          # another grid leaves another surface


@pytest.fixture(scope="module")
def rover_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rover")
    sc = os.path.join(SCEN, "rocker_bogie_multipass.toml")
    de, f = _trace(tmp, "de", sc)
    ri, _ = _trace(tmp, "ri", sc, "--set", "terrain.deformable=false")
    return de, ri, f


def _in_ruts(tr, travel=0.7):
    """Samples after the rover has travelled ``travel`` m: the middle wheels are then in the front
    wheels' ruts (0.65 m ahead of them) and the rear wheels in the middle ones' (0.55 m)."""
    X = tr["base_position"][:, 0] - tr["base_position"][0, 0]
    return X > travel


def test_rover_rear_wheels_sink_less_and_drive_easier(rover_runs):
    de, ri, _ = rover_runs
    names = [str(n) for n in de["wheel_names"]]
    m_de, m_ri = _in_ruts(de), _in_ruts(ri)
    assert m_de.sum() > 100
    z = dict(zip(names, de["wheel_sinkage"][m_de].mean(0)))
    z_ri = dict(zip(names, ri["wheel_sinkage"][m_ri].mean(0)))
    for side in ("left", "right"):
        assert z[f"{side}_middle_wheel"] < 0.9 * z[f"{side}_front_wheel"]
        assert z[f"{side}_rear_wheel"] < 0.9 * z[f"{side}_front_wheel"]
        for pos in ("middle", "rear"):
            assert z[f"{side}_{pos}_wheel"] < 0.9 * z_ri[f"{side}_{pos}_wheel"]
    T_de = de["wheel_torque"][m_de].mean(0).sum()
    T_ri = ri["wheel_torque"][m_ri].mean(0).sum()
    print(f"\nrover multipass: sinkage {({k: round(1e3 * float(v), 1) for k, v in z.items()})} mm; "
          f"total drive torque {T_de:.2f} vs rigid-history {T_ri:.2f} N·m ({T_de / T_ri:.2f})")
    assert T_de < T_ri


def test_rover_run_keeps_the_soil_volume(rover_runs):
    de, _, _ = rover_runs
    A = float(de["terrain_cell_m"]) ** 2
    bal = A * de["terrain_dh"].sum() + de["terrain_vc"].sum()
    scale = A * np.abs(de["terrain_dh"]).sum() + de["terrain_vc"].sum()
    assert abs(bal) <= TOL["volume_rel"] * 10 * scale
    assert de["terrain_dh"].max() > 0 > de["terrain_dh"].min()
    counts = de["terrain_snap_count"]
    assert counts.sum() == len(de["terrain_snap_dh"]) == len(de["terrain_snap_ij"])
    assert np.all(np.diff(de["terrain_snap_time"]) > 0)
    assert np.array_equal(de["terrain_snap_ij"][-counts[-1]:], de["terrain_ij"])


def test_reloading_a_saved_terrain_is_bit_for_bit(rover_runs):
    de, _, f = rover_runs
    scn = load_scenario(os.path.join(SCEN, "rocker_bogie_multipass.toml"),
                        [f"terrain.from_trace={f}"])
    r = build(scn)
    td = r.sim.create_data().terrain
    ij, vals = td.cells()
    assert np.array_equal(ij, de["terrain_ij"])
    for k, name in enumerate(("terrain_dh", "terrain_zu", "terrain_pmax", "terrain_vc",
                              "terrain_j")):
        assert np.array_equal(vals[:, k], de[name])


def test_skid_turn_leaves_berms(tmp_path):
    tr, _ = _trace(tmp_path, "berms", os.path.join(SCEN, "four_wheel_skid_turn_berms.toml"),
                   "--set", "sim.duration=4.0")
    ij, dh, zu = tr["terrain_ij"], tr["terrain_dh"], tr["terrain_zu"]
    rut = {tuple(c) for c in ij[zu > 0].tolist()}
    berm = ij[dh > 2e-3]
    assert len(berm) > 20
    # berms lie beside ruts: within three cells of a pressed cell
    near = [any((i + a, j + c) in rut for a in range(-3, 4) for c in range(-3, 4))
            for i, j in berm.tolist()]
    assert np.mean(near) > 0.95
    A = float(tr["terrain_cell_m"]) ** 2
    bal = A * dh.sum() + tr["terrain_vc"].sum()
    assert abs(bal) <= 1e-10 * (A * np.abs(dh).sum() + tr["terrain_vc"].sum())


def test_kind_deformable_is_a_flat_base_with_the_layer(tmp_path):
    """DESIGN §6 lists kind = "deformable": a flat base with deformable = true."""
    sc = tmp_path / "kd.toml"
    text = open(os.path.join(SCEN, "rocker_bogie_multipass.toml")).read()
    new = text.replace('kind = "flat"\ndeformable = true', 'kind = "deformable"')
    assert new != text and "deformable = true" not in new
    sc.write_text(new)
    scn = load_scenario(str(sc))
    assert scn.terrain.kind == "flat" and scn.terrain.deformable


# ------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("sets, field", [
    (["terrain.cell=0.05"], "terrain.cell"),
    (["terrain.deformable=true", "terrain.extent=[1, 0, 0, 1]"], "terrain.extent"),
    (["terrain.deformable=true", "terrain.cell=0"], "terrain.cell"),
    (["terrain.deformable=true", "terrain.cell=0.001"], "terrain.cell"),   # too small for the wheels
    (["terrain.deformable=true", "terrain.from_trace=nowhere.npz"], "terrain.from_trace"),
])
def test_bad_deformable_keys_exit_2(tmp_path, sets, field):
    args = ["check", os.path.join(SCEN, "rocker_bogie_flat_sand.toml")]
    for s in sets:
        args += ["--set", s]
    code, out, err = run_cli(args)
    assert code == 2 and field in err and len(err.strip().splitlines()) == 1


def test_terrain_from_a_trace_without_terrain_exits_2(tmp_path):
    sc = os.path.join(SCEN, "single_wheel_multipass.toml")
    _, f = _trace(tmp_path, "rigid", sc, "--set", "sim.duration=0.05", "--set",
                  "terrain.deformable=false")
    out = str(tmp_path / "never.npz")
    code, _, err = run_cli(["run", sc, "--terrain-from", f, "-o", out])
    assert code == 2 and "terrain.from_trace" in err and f in err
    assert len(err.strip().splitlines()) == 1 and not os.path.exists(out)
    _, f2 = _trace(tmp_path, "deform", sc, "--set", "sim.duration=0.05")
    code, _, err = run_cli(["run", sc, "--terrain-from", f2, "--set", "terrain.cell=0.01", "-o", out])
    assert code == 2 and "terrain_cell_m" in err and not os.path.exists(out)
