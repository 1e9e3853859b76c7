"""Issue 4: the Bekker law inside the multibody dynamics, against its own steady-state solver.

The steady-state solver (:func:`contact_laws.bekker.steady_state`) finds the sinkage that carries
the load by a root finder on the Wong–Reece integrals; the dynamic test bed finds it by letting
the wheel sink under gravity until the soil carries it (DESIGN §5: no load balance inside the
dynamics).  Agreement between the two checks the law's wrench, its M_l convention, the contact
Jacobian and the integrator's multipliers together.
"""
from __future__ import annotations

import numpy as np
import pytest

from contact_laws import available_laws
from contact_laws.bekker import bekker_static_sinkage, steady_state
from rover_sim.scenario import load_scenario
from rover_sim.simulate import simulate
from rover_sim.testbed import run_to_steady

from .conftest import SCENARIOS

TOL = {
    "steady_rel": 0.02,      # dynamic test bed vs steady-state solver (issue 4)
    "torque_rel": 0.005,     # motor torque (spin multiplier) vs the law's T
    "rest_rel": 0.01,        # resting wheel vs the solver at s = 0
}

TESTBED = SCENARIOS / "single_wheel_slip_sweep.toml"


def _rig(scn):
    from rover_sim.scenario import build

    run_ = build(scn)

    sim, _, _ = run_.sim, run_.q0, run_.v0
    rig = run_.rig
    return rig["radius"], sim.contact.b[rig["wheel_index"]], rig["load_N"]


@pytest.mark.parametrize("slip", [0.1, 0.3, 0.5])
def test_dynamic_testbed_settles_to_steady_state_solver(slip):
    scn = load_scenario(TESTBED, [f"testbed.slip={slip}"])
    row = run_to_steady(scn)
    assert row.steady
    r, b, W = _rig(scn)
    ss = steady_state(scn.law.soil, r, b, W, [slip], rear_ratio=scn.law.rear_ratio,
                      lateral=scn.law.lateral)
    assert row.sinkage_m == pytest.approx(ss["sinkage_m"][0], rel=TOL["steady_rel"])
    assert row.normal_load_N == pytest.approx(W, rel=TOL["steady_rel"])
    scale = max(abs(ss["drawbar_pull_N"][0]), 0.05 * W)  # DP crosses zero near small slip
    assert abs(row.drawbar_pull_N - ss["drawbar_pull_N"][0]) <= TOL["steady_rel"] * scale
    assert row.torque_Nm == pytest.approx(ss["torque_Nm"][0], rel=TOL["steady_rel"])


def test_motor_torque_equals_law_torque_at_steady_state():
    """The spin constraint's multiplier (what the motor supplies) equals the law's T = r F_t − M_l
    once the wheel's angular acceleration has died out."""
    scn = load_scenario(TESTBED, ["testbed.slip=0.3", "sim.duration=4.0", "record.dt=0.001"])
    from rover_sim.scenario import build

    run_ = build(scn)

    sim, q0, v0 = run_.sim, run_.q0, run_.v0
    tr = simulate(sim, q0, v0, scn.sim.duration, record_every=1)
    iw = run_.rig["wheel_index"]
    i_spin = tr.row_names.index(f"velocity:{run_.rig['wheel_joint']}")
    last = tr["time"] > 3.0
    motor = tr["row_force"][last, i_spin].mean()
    law_T = tr["wheel_torque"][last, iw].mean()
    assert motor > 0
    assert motor == pytest.approx(law_T, rel=TOL["torque_rel"])


def test_resting_wheel_settles_to_solver_and_near_bekker_closed_form():
    """At rest (slip regularised to 0) the wheel sinks to the s = 0 steady state; Bekker's closed
    form z0 is 10–35 % shallower for Wong–Reece's forward-shifted stress peak (see
    tests/test_bekker.py::test_wong_reece_rest_sinkage_gap_to_bekker for the derivation)."""
    scn = load_scenario(TESTBED, ["testbed.slip=0.0", "testbed.speed=0.0"])
    from rover_sim.scenario import build

    run_ = build(scn)

    sim, q0, v0 = run_.sim, run_.q0, run_.v0
    tr = simulate(sim, q0, v0, 3.0, record_every=10)
    r, b, W = _rig(scn)
    z_dyn = tr["wheel_sinkage"][-1, 0]
    z_ss = steady_state(scn.law.soil, r, b, W, [0.0])["sinkage_m"][0]
    z0 = float(bekker_static_sinkage(W, r, b, scn.law.soil))
    assert z_dyn == pytest.approx(z_ss, rel=TOL["rest_rel"])
    assert 0.10 <= z_dyn / z0 - 1 <= 0.35


BUILT_IN = ["ideal_rolling", "visco_elastic", "coulomb", "bekker", "elastoplastic"]


@pytest.mark.parametrize("law", [n for n in BUILT_IN if n in available_laws()])
def test_rocker_bogie_drives_on_dry_sand_under_every_law(law):
    scn = load_scenario(SCENARIOS / "rocker_bogie_flat_sand.toml",
                        ["sim.duration=3.0", "record.dt=0.05"], law=law)
    from rover_sim.scenario import build

    run_ = build(scn)

    sim, q0, v0 = run_.sim, run_.q0, run_.v0
    tr = simulate(sim, q0, v0, scn.sim.duration, record_every=50)
    x = tr["base_position"][:, 0]
    assert x[-1] - x[0] > 0.02, f"{law}: the rover did not drive ({x[-1] - x[0]:.4f} m)"
    for ch in ("wheel_sinkage", "wheel_slip", "wheel_force", "wheel_torque"):
        assert np.all(np.isfinite(tr[ch]))
    last = tr["time"] > 2.0
    F_n = tr["wheel_force"][last, :, 2].mean(axis=0)
    assert np.all(F_n > 0), f"{law}: a wheel lost the ground on flat sand"
    # on average over the last second the wheels carry the rover's weight (Mars gravity here)
    W = sim.model.total_mass * sim.gravity
    assert F_n.sum() == pytest.approx(W, rel=0.05)
