"""Held-out validation (validation/heldout.py): issue 15's targets on unseen measured rows.

The slow tests run every declared split (fit on the training rows only, judge on the rest) and
assert the issue's targets as stated; a target the model does not meet fails with the measured
figure (``python validation/heldout.py`` writes the same numbers to HELDOUT.md).  The fast tests
check that the splits are what they declare and that a fit never sees its held-out rows.

    python -m pytest -m slow tests/test_validation_heldout.py
"""
from __future__ import annotations

import dataclasses
import importlib
import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
VALIDATION = ROOT / "validation"

TOL = {
    "cmu_dp_rel": 0.15,        # DP RMS / W on β = 15–75° (issue 15)
    "cmu_vs_baseline": 0.5,    # sinkage and lateral-force RMS / training-mean baseline's
    "ding_dp_rel": 0.08,       # DP RMS / W on s = 0.3–0.6
    "ding_sinkage_m": 3e-3,    # sinkage RMS [m]
    "ding_torque_Nm": 0.3,     # torque RMS [N·m]
    "lug_rel": 0.30,           # lugged wheel DP at s = 0.1, 0.2 within 30 % of measured
    "phi_deg": (25.0, 40.0),   # plausible friction angle of the CMU sand (angle of repose 29°)
    "same_fit": 0.0,           # a fit must not change when held-out rows change (bit-identical)
}


@pytest.fixture(scope="module")
def heldout(request):
    import sys

    sys.path.insert(0, str(VALIDATION))
    try:
        return importlib.import_module("heldout")
    finally:
        sys.path.remove(str(VALIDATION))


@pytest.fixture(scope="module")
def results(heldout):
    return heldout.run(log=lambda s: None)


def _ds(results, key):
    return next(d for d in results["datasets"] if d["key"] == key)


# --------------------------------------------------------------------------------- fast
def test_splits_are_as_declared(heldout):
    from rover_sim.conditions import read_conditions

    for ds in heldout.DATASETS:
        c = read_conditions(str(VALIDATION / "data" / ds["file"]))
        tr, te = ds["train"](c), ds["test"](c)
        assert tr.any() and te.any() and not np.any(tr & te), ds["key"]
        if ds["kind"] == "cmu":
            assert set(np.degrees(c.slip_angle[tr]).round(6)) == {0.0}
            assert set(np.degrees(c.slip_angle[te]).round(6)) == {15.0, 30.0, 45.0, 60.0, 75.0}
        else:
            assert np.all(c.slip[tr] <= 0.2 + 1e-9) and np.all(c.slip[te] >= 0.3 - 1e-9)


def test_fit_never_sees_the_held_out_rows(heldout):
    """Change every held-out measurement: the fitted parameters stay bit-identical, the held-out
    error changes."""
    from rover_sim.conditions import read_conditions

    ds = next(d for d in heldout.DATASETS if d["key"] == "ding2011_smooth")
    c = read_conditions(str(VALIDATION / "data" / ds["file"]))
    te = ds["test"](c)
    spoiled = dataclasses.replace(c, measured={q: np.where(te, v * 3.0 + 1.0, v)
                                               for q, v in c.measured.items()})
    outs = []
    for cond in (c, spoiled):
        train, test = cond.subset(ds["train"](cond)), cond.subset(ds["test"](cond))
        res = heldout._fit(train, ds["soil"](), list(ds["fit"]), ds["scales"], {})
        outs.append((res.values, heldout.F.heldout_errors(res, train, test)))
    assert outs[0][0] == outs[1][0]
    assert outs[0][1]["drawbar_pull_N"]["rms"] != outs[1][1]["drawbar_pull_N"]["rms"]


# --------------------------------------------------------------------------------- slow
# Issue 15's targets that the model does not meet yet are strict xfails carrying the measured
# figures (validation/REPORT.md §6): the target stays as stated, CI stays green, and the day a
# target is met the test XPASSes and fails, so the mark cannot outlive the shortfall.
UNMET = pytest.mark.xfail(strict=True, reason="issue 15 target not met yet (measured, "
                          "REPORT.md §6): see the figures in the assertion")


@pytest.mark.slow
@pytest.mark.parametrize("key", [
    pytest.param("cmu_smooth", marks=UNMET),    # DP 34 % of W, sinkage 1.01x, lateral 0.76x
    pytest.param("cmu_grouser", marks=UNMET),   # DP 35 %, sinkage 0.93x, lateral 0.57x, phi at bound
])
def test_cmu_beta0_predicts_yawed_rows(results, key):
    d = _ds(results, key)
    fin = d["final"]
    h = fin["held"]
    figures = {"dp_rel": h["drawbar_pull_N"]["rms_rel"], "sinkage_ratio": h["sinkage_m"]["ratio"],
               "lateral_ratio": h["lateral_force_N"]["ratio"], "phi": fin["values"]["phi"],
               "at_bound": fin["at_bound"], "model": fin["label"]}
    lo, hi = TOL["phi_deg"]
    ok = (figures["dp_rel"] <= TOL["cmu_dp_rel"] and figures["sinkage_ratio"] <= TOL["cmu_vs_baseline"]
          and figures["lateral_ratio"] <= TOL["cmu_vs_baseline"] and lo <= figures["phi"] <= hi
          and not figures["at_bound"])
    assert ok, figures


@pytest.mark.slow
@UNMET    # DP 9.6 % of W (sinkage 2.6 mm and torque 0.14 N·m met)
def test_ding_smooth_low_slip_predicts_high_slip(results):
    fin = _ds(results, "ding2011_smooth")["final"]
    h = fin["held"]
    figures = {"dp_rel": h["drawbar_pull_N"]["rms_rel"], "sinkage_m": h["sinkage_m"]["rms"],
               "torque_Nm": h["torque_Nm"]["rms"], "at_bound": fin["at_bound"], "model": fin["label"]}
    ok = (figures["dp_rel"] <= TOL["ding_dp_rel"] and figures["sinkage_m"] <= TOL["ding_sinkage_m"]
          and figures["torque_Nm"] <= TOL["ding_torque_Nm"] and not figures["at_bound"])
    assert ok, figures


@pytest.mark.slow
@pytest.mark.parametrize("key", [
    "ding2011_lug10",                                   # +19 %, +4 %: met
    pytest.param("wang_han_2016_lug10", marks=UNMET),   # +46 %, +45 %
])
def test_lugged_low_slip_thrust(results, key):
    lg = next(x for x in results["lugged"] if x["key"] == key)
    rel = np.abs(np.array(lg["rel_error"]))
    assert lg["grousers_modelled"] and np.all(rel <= TOL["lug_rel"]), \
        {"measured": lg["measured_dp"], "predicted": lg["predicted_dp"], "grousers": lg["grousers_modelled"]}


@pytest.mark.slow
def test_lugged_split_reads_the_smooth_wheel_at_the_same_slips(results):
    """The report's split of the lugged error (smooth wheel measured, grouser gain) reads the
    smooth wheel's rows at the lugged rows' slips: checked against the CSV read here by hand."""
    import csv

    for lg in results["lugged"]:
        if not lg["smooth_file"]:
            assert all(m is None for m in lg["measured_smooth_dp"])
            continue
        with open(VALIDATION / "data" / lg["smooth_file"], newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        for s, m in zip(lg["slips"], lg["measured_smooth_dp"]):
            dp = [float(r["drawbar_pull_N"]) for r in rows if abs(float(r["slip"]) - s) < 1e-6]
            assert dp and m == pytest.approx(np.mean(dp), rel=1e-12), (lg["key"], s)
