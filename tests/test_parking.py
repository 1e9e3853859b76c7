"""Parking on a slope with ``bekker`` (issue 15, acceptance "Parking").

The rocker–bogie of ``scenarios/rocker_bogie_slope_20deg.toml`` (Mars gravity, dry sand,
φ = 28°) with every wheel on ``hold`` (spin locked by a joint row).  With the shear state
(``shear_state = true``: the contact patch's shear displacement is law state) the soil under a
stopped wheel works as a Janosi–Hanamoto spring that saturates at the soil's strength, so:

- on 20° (tan 20° = 0.36 < tan 28° = 0.53) the rover settles and then creeps < 1 mm/min;
- on 34° (steeper than the soil's friction angle) it slides;
- without the shear state (today's law) it creeps on 20° (the issue measured 129 mm/min).

The independent reference is the soil's own strength: whether the slope angle is below or above
the friction angle (the patch strength is c A + W tan φ, A the patch area, here c = 1 kPa on a
~6 cm² patch is a few per cent of W tan φ).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from rover_sim.run import TraceRecorder, run
from rover_sim.scenario import build, scenario_from_dict

TOL = {
    "creep_mm_per_min": 1.0,     # the acceptance: after settling, less than 1 mm/min
    "settled_after_s": 15.0,     # s: the creep is measured from here to the end (20 s)
    "settle_travel_m": 0.05,     # a held rover moves a few K (K = 2.5 cm) before it holds
    "slide_mm_per_min": 10.0,    # beyond the strength, or without the state: clearly moving
}
SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "rocker_bogie_slope_20deg.toml"


def _parked(angle_deg: float, duration: float, shear_state: bool, law: str = "bekker",
            params: dict | None = None):
    raw = tomllib.loads(SCENARIO.read_text())
    raw["terrain"]["angle_deg"] = angle_deg
    raw["commands"] = [{"kind": "hold", "joints": "wheels", "value": 0.0}]
    raw["sim"]["duration"] = duration
    raw["record"] = {"dt": 0.5}
    if law != "bekker":
        raw["contact"] = {"law": law, "params": dict(params or {})}
    elif shear_state:
        # a 5 cm/s blend: the wheels hand over from the rolling law to the patch spring above
        # creep speeds, so the hold builds within a few seconds (README, "Contact laws")
        raw["contact"]["params"] = {"shear_state": True, "standstill_speed": 0.05}
    r = build(scenario_from_dict(raw, str(SCENARIO)))
    rec = TraceRecorder()
    run(r, [rec])
    return rec.trace["time"], rec.trace["base_position"]


def _rate_mm_per_min(t, p, t0):
    i0 = int(np.searchsorted(t, t0))
    return np.linalg.norm(p[-1] - p[i0]) / (t[-1] - t[i0]) * 60e3


@pytest.mark.slow
def test_held_rover_holds_on_20deg_with_shear_state():
    t, p = _parked(20.0, 20.0, True)
    rate = _rate_mm_per_min(t, p, TOL["settled_after_s"])
    travel = np.linalg.norm(p[-1] - p[0])
    assert rate < TOL["creep_mm_per_min"], rate
    assert travel < TOL["settle_travel_m"], travel


@pytest.mark.slow
def test_held_rover_slides_where_the_soil_cannot_hold():
    assert math.tan(math.radians(34.0)) > math.tan(math.radians(28.0))   # dry sand's φ
    t, p = _parked(34.0, 8.0, True)
    assert _rate_mm_per_min(t, p, 4.0) > TOL["slide_mm_per_min"]
    assert np.linalg.norm(p[-1] - p[0]) > TOL["settle_travel_m"]


@pytest.mark.slow
def test_without_shear_state_the_held_rover_creeps():
    t, p = _parked(20.0, 8.0, False)
    assert _rate_mm_per_min(t, p, 4.0) > TOL["slide_mm_per_min"]


@pytest.mark.slow
def test_elastoplastic_holds_by_construction():
    """elastoplastic keeps its rim shear band as state (its docstring): the same held rover on
    20° comes to rest without any switch (measured: 29 mm of base displacement, then no motion);
    with the front berm as state too (``front_bulldozing``) it holds after less travel (17 mm)."""
    t, p = _parked(20.0, 10.0, False, law="elastoplastic")
    assert _rate_mm_per_min(t, p, 5.0) < TOL["creep_mm_per_min"]
    tb, pb = _parked(20.0, 10.0, False, law="elastoplastic", params={"front_bulldozing": True})
    assert _rate_mm_per_min(tb, pb, 5.0) < TOL["creep_mm_per_min"]
    assert np.linalg.norm(pb[-1] - pb[0]) < np.linalg.norm(p[-1] - p[0])
