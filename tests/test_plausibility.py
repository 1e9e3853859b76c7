"""Real robot files driving, and the plausibility warnings of a run (rover_sim.plausibility).

Oracles: rolling without slip on a rigid floor (Coulomb stiction) moves the base by
``r ∫ ω dt`` along the rover's forward direction; a visco-elastic wheel at rest sinks
``z = W / (n k_n)``; a body falling freely under semi-implicit Euler drops
``g h² k (k + 1) / 2`` after k steps; the generator's own dimensions (tests/robots/make_robots.py).
"""
from __future__ import annotations

import json
import math
import pathlib
import sys

import numpy as np
import pytest

from rover_sim.cli import main
from rover_sim.plausibility import CHASSIS_MARGIN, SINK_FRACTION, Plausibility
from rover_sim.run import TraceRecorder, run
from rover_sim.scenario import build, load_scenario

ROBOTS = pathlib.Path(__file__).parent / "robots"
sys.path.insert(0, str(ROBOTS))
import make_robots as gen  # noqa: E402

SIX = ROBOTS / "sixwheel_drive.toml"
SIX_XACRO = ROBOTS / "sixwheel_xacro_drive.toml"
MIRROR = ROBOTS / "mirror4_drive.toml"

TOL = {
    "distance_rel": 2e-3,     # of r ∫ω dt: servo lag (gain 50 N·m·s/rad) and the contact's compliance
    "lateral": 1e-4,          # m: drift across the forward direction over the run
    "heading": 1e-4,          # rad: heading change over the run
    "rest_sinkage_rel": 1e-3,  # of W / (n k_n), after 3 s of damped settling
    "fall": 1e-9,             # m: the Euler free-fall drop, exact to rounding
}


def simulate(path, *overrides, plaus=True):
    scn = load_scenario(path, overrides)
    r = build(scn)
    rec, obs = TraceRecorder(), Plausibility()
    run(r, [rec, obs] if plaus else [rec])
    return r, rec.result(), obs


def yaw(q) -> float:
    x, y, z, w = q[3:7]
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def rim_travel(r_wheel: float, T: float, t0=0.2, t1=0.6, omega=2.0) -> float:
    """r ∫ω dt of the scenarios' ramp: 0 until t0, linear to ω at t1, then constant."""
    return r_wheel * omega * (0.5 * (t1 - t0) + (T - t1))


# ------------------------------------------------------------------------------- driving
@pytest.fixture(scope="module")
def six_run():
    return simulate(SIX)


def test_six_mesh_wheel_rover_drives_straight(six_run):
    r, tr, obs = six_run
    p, q = tr["base_position"], tr["q"]
    T = tr["time"][-1]
    assert abs((p[-1, 0] - p[0, 0]) / rim_travel(gen.WHEEL_R, T) - 1.0) < TOL["distance_rel"]
    assert abs(p[-1, 1] - p[0, 1]) < TOL["lateral"]
    assert abs(yaw(q[-1]) - yaw(q[0])) < TOL["heading"]
    assert obs.warnings == []


def test_xacro_rover_gives_the_same_trace(six_run):
    _, a, _ = six_run
    _, b, _ = simulate(SIX_XACRO)
    assert a.wheel_names == b.wheel_names
    for key in ("q", "v", "wheel_force", "wheel_sinkage"):
        np.testing.assert_array_equal(a[key], b[key])


def test_mirrored_axles_forward_minus_y_drive_forward():
    r, tr, obs = simulate(MIRROR)
    p, q = tr["base_position"], tr["q"]
    T = tr["time"][-1]
    travel = rim_travel(gen.M4_R, T)
    assert abs(-(p[-1, 1] - p[0, 1]) / travel - 1.0) < TOL["distance_rel"]  # along −y
    assert abs(p[-1, 0] - p[0, 0]) < TOL["lateral"]
    assert abs(yaw(q[-1]) - yaw(q[0])) < TOL["heading"]
    # every wheel spins in the sense that rolls it forward: its sign times the command
    signs = np.array([w.sign for w in r.sim.model.wheels])
    iv = [w.iv for w in r.sim.model.wheels]
    np.testing.assert_allclose(tr["v"][-1, iv] * signs, 2.0, rtol=1e-2)


def test_the_forward_key_decides_where_positive_drives():
    _, tr, _ = simulate(MIRROR, "model.forward=+y")
    dy = tr["base_position"][-1, 1] - tr["base_position"][0, 1]
    assert abs(dy / rim_travel(gen.M4_R, tr["time"][-1]) - 1.0) < TOL["distance_rel"]


def test_left_and_right_wheels_mean_what_they_say():
    """Left slower than right turns the rover to its left: counter-clockwise, yaw increasing."""
    scn = load_scenario(MIRROR, ["sim.duration=1.5"])
    raw_right = {"kind": "speed", "joints": "right_wheels", "times": [0.0, 0.2, 0.6],
                 "values": [0.0, 0.0, 3.0], "gain": 50.0, "limit": 20.0}
    from rover_sim.scenario import scenario_from_dict

    raw = dict(scn.raw)
    raw["commands"] = [dict(raw["commands"][0], joints="left_wheels", values=[0.0, 0.0, 1.0]), raw_right]
    scn = scenario_from_dict(raw, str(MIRROR))
    r = build(scn)
    rec = TraceRecorder()
    run(r, [rec])
    q = rec.result()["q"]
    assert yaw(q[-1]) - yaw(q[0]) > 0.05


# ------------------------------------------------------------------------------- warnings
def test_sinkage_beyond_half_the_radius_warns_with_the_rest_sinkage():
    k_n = 800.0   # N/m: W / (4 k_n) = 0.0797 m > r/2 = 0.06 m
    r, tr, obs = simulate(MIRROR, "contact.law=visco_elastic", f"contact.params.k_n={k_n}",
                          "contact.params.d_n=300.0", "sim.duration=3.0", "commands[0].values=[0,0,0]")
    W = r.sim.model.total_mass * 9.81
    z_rest = W / (4 * k_n)
    assert z_rest > SINK_FRACTION * gen.M4_R
    np.testing.assert_allclose(tr["wheel_sinkage"][-1], z_rest, rtol=TOL["rest_sinkage_rel"])
    sink = [w for w in obs.warnings if w["kind"] == "sinkage"]
    assert sorted(w["subject"] for w in sink) == sorted(tr.wheel_names)
    for w in sink:
        assert w["value"] >= z_rest * (1 - TOL["rest_sinkage_rel"])
        assert f"beyond half its radius ({SINK_FRACTION * gen.M4_R:.4f} m)" in w["message"]
    # stiff enough that the rest sinkage is a tenth of the radius: no warning
    _, tr2, obs2 = simulate(MIRROR, "contact.law=visco_elastic", "contact.params.k_n=5000.0",
                            "contact.params.d_n=300.0", "sim.duration=1.0", "commands[0].values=[0,0,0]")
    assert not [w for w in obs2.warnings if w["kind"] == "sinkage"]


def test_chassis_below_the_surface_warns_from_the_first_record():
    """Started 0.3 m into the ground with no contact forces (no wheel law, no body contact: with
    it the start is raised until no body is below): the chassis box's bottom is
    0.3 − (r + 0.10 − 0.06) = 0.14 m below at t = 0, and falls freely from there."""
    sink = 0.3
    r, tr, obs = simulate(MIRROR, "contact.law=null", "model.body_contact=false",
                          f"initial.sink={sink}", "sim.duration=0.2",
                          "commands[0].values=[0,0,0]", "record.dt=0.001")
    below = sink - (gen.M4_R + 0.10 - gen.M4_CHASSIS[2] / 2)
    ch = [w for w in obs.warnings if w["kind"] == "chassis"]
    assert len(ch) == 1 and ch[0]["t"] == 0.0 and "base_link" in ch[0]["subject"]
    assert abs(ch[0]["first_value"] - below) < TOL["fall"]
    h, k = r.sim.h, len(tr["time"]) - 1     # the last record is q_k
    g = r.sim.gravity
    assert abs(ch[0]["value"] - (below + g * h * h * k * (k + 1) / 2)) < TOL["fall"]
    assert below > CHASSIS_MARGIN


def test_joint_past_its_urdf_limit_warns():
    """A pivot started at 0.7 rad against its ±0.5 rad limit: past it by 0.2 rad at t = 0."""
    r, tr, obs = simulate(SIX, "initial.joints.front_left_pivot=0.7", "sim.duration=0.05")
    lim = [w for w in obs.warnings if w["kind"] == "joint_limit"]
    assert [w["subject"] for w in lim] == ["front_left_pivot"]
    assert lim[0]["t"] == 0.0 and abs(lim[0]["first_value"] - 0.2) < 1e-12
    assert "[-0.5, 0.5]" in lim[0]["message"]


def test_wheels_that_never_touch_warn_at_the_end():
    """The middle wheels given r = 0.05 m hang 6 cm above the floor on the corner wheels."""
    wheels = ", ".join(f'{{link = "{n}_wheel"' + (', radius = 0.05}' if n.startswith("middle") else "}")
                       for n in gen.WHEELS)
    r, tr, obs = simulate(SIX, f"model.wheels=[{wheels}]", "sim.duration=0.5")
    none = [w for w in obs.warnings if w["kind"] == "no_load"]
    assert sorted(w["subject"] for w in none) == ["middle_left_wheel", "middle_right_wheel"]
    assert not tr["wheel_in_contact"][:, [1, 4]].any()


def test_short_runs_do_not_call_a_wheel_unloaded():
    """Shorter than 2 √(2 r / g): a wheel may still be falling onto the ground."""
    wheels = ", ".join(f'{{link = "{n}_wheel"' + (', radius = 0.05}' if n.startswith("middle") else "}")
                       for n in gen.WHEELS)
    _, _, obs = simulate(SIX, f"model.wheels=[{wheels}]", "sim.duration=0.15")
    assert not [w for w in obs.warnings if w["kind"] == "no_load"]


def test_cli_prints_counts_and_stores_the_warnings(tmp_path, capsys):
    out = tmp_path / "t.npz"
    rc = main(["run", str(MIRROR), "--set", "contact.law=null", "--set", "model.body_contact=false",
               "--set", "initial.sink=0.3",
               "--set", "sim.duration=0.1", "-o", str(out)])
    stdout, err = capsys.readouterr()
    assert rc == 0, err
    lines = err.strip().splitlines()
    from rover_sim.trace import read_trace

    meta = read_trace(out)["meta"]
    kinds = sorted(w["kind"] for w in meta["warnings"])
    assert len(lines) == len(kinds) and all(ln.startswith("rover-sim: warning: ") for ln in lines)
    # 0.3 m into the ground, no contact forces; the start-time check names initial.sink > r
    assert kinds == ["chassis", "scenario"] + ["sinkage"] * 4
    assert f"  warnings      {len(kinds)} " in stdout
    with np.load(out) as z:  # plain JSON: no NaN or Infinity anywhere in the meta
        json.loads(str(z["meta"]), parse_constant=lambda c: pytest.fail(f"meta holds {c}"))


def test_clean_run_prints_nothing_on_stderr(tmp_path, capsys):
    rc = main(["run", str(SIX), "--set", "sim.duration=0.3", "--no-trace"])
    stdout, err = capsys.readouterr()
    assert rc == 0 and err == ""
    assert "  warnings      0" in stdout
    for name in gen.WHEELS:
        assert f"wheel {name}_wheel" in stdout and f"r {gen.WHEEL_R:.4f} m  b {gen.WHEEL_B:.4f} m" in stdout
