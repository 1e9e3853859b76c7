"""``[record] law_extras = true``: the law's per-wheel diagnostics (``LawOutput.extras``) in the
trace as ``law_<name>`` channels (rover_sim.run.TraceRecorder, rover_sim.trace).

Checked against closed forms of the channels the trace already has, not against the law: the
entry angle of a wheel at sinkage z⁺ is θ_f = arccos(1 − z⁺/r), z⁺ = z − h v_n the sinkage the
law predicts for the step's end (within one step's travel of the trace's z); Wong–Reece's maximum-stress angle
is θ_m = (c1 + c2 s) θ_f for the slip s the law saw (the trace's ``wheel_slip``, where the
standstill blend is off); a wheel out of contact has θ_f = 0.
"""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from rover_sim.trace import TraceError, read_trace, write_trace
from tests.cli_helpers import ROOT, run_cli

TOL = {
    "theta_f": 1e-12,     # rad: the same arccos of the same sinkage, written twice
    "ratio": 1e-12,       # θ_m/θ_f − (c1 + c2 s)
    "one_step_z": 5e-4,   # m: z⁺ − z = −h v_n, one 1 ms step of a wheel sinking < 0.5 m/s
}
MAIN = os.path.join(ROOT, "scenarios", "rocker_bogie_flat_sand.toml")
C1, C2 = 0.43, 0.32       # contact_laws.soil defaults; mars_regolith keeps them


def _trace(tmp_path, capsys, *sets, law=None):
    out = tmp_path / "t.npz"
    args = ["run", MAIN, "-o", out, "--set", "sim.duration=1.0"]
    for s in sets:
        args += ["--set", s]
    if law:
        args += ["--law", law]
    rc, _, err = run_cli(capsys, *args)
    assert rc == 0, err
    return read_trace(str(out)), out


def test_bekker_extras_follow_the_wong_reece_geometry(tmp_path, capsys):
    tr, _ = _trace(tmp_path, capsys, "record.law_extras=true")
    nw = tr["wheel_names"].shape[0]
    names = {k for k in tr if k.startswith("law_")}
    assert names == {"law_theta_f", "law_theta_m", "law_standstill_factor",
                     "law_damping_coefficient", "law_sinkage_predicted"}
    assert all(tr[k].shape == (tr["time"].shape[0], nw) for k in names)
    z, r = tr["wheel_sinkage"], 0.125                     # the rover's wheels, r 0.125 m
    on = tr["wheel_in_contact"]
    th_f = tr["law_theta_f"]
    assert on.sum() > 0.5 * on.size
    z_p = tr["law_sinkage_predicted"]     # z⁺ = z − h v_n: the stresses are the step's end's
    assert np.max(np.abs(z_p[on] - z[on])) <= TOL["one_step_z"]
    assert np.max(np.abs(th_f[on] - np.arccos(1.0 - z_p[on] / r))) <= TOL["theta_f"]
    assert np.all(th_f[~on] == 0.0)
    ok = on & (tr["law_standstill_factor"] == 1.0) & (th_f > 0.0)
    assert ok.sum() >= 100                     # the wheels driving (the first 0.5 s they stand)
    ratio = tr["law_theta_m"][ok] / th_f[ok]
    expect = np.clip(C1 + C2 * tr["wheel_slip"][ok], 0.01, 0.99)
    assert np.max(np.abs(ratio - expect)) <= TOL["ratio"]


def test_extras_are_opt_in_and_elastoplastic_has_its_own(tmp_path, capsys):
    tr, _ = _trace(tmp_path, capsys)
    assert not any(k.startswith("law_") for k in tr)
    tr, _ = _trace(tmp_path, capsys, "record.law_extras=true", law="elastoplastic")
    names = {k for k in tr if k.startswith("law_")}
    assert {"law_theta_f", "law_sigma_max", "law_stiffness_z"} <= names
    on = tr["wheel_in_contact"]
    assert np.all(tr["law_sigma_max"][on] > 0.0)


def test_a_law_channel_of_the_wrong_shape_is_refused(tmp_path, capsys):
    tr, _ = _trace(tmp_path, capsys, "record.law_extras=true")
    arrays = {k: v for k, v in tr.items() if k != "meta"}
    arrays["law_theta_f"] = arrays["law_theta_f"][:, :2]
    bad = tmp_path / "bad.npz"
    with pytest.raises(TraceError, match="law_theta_f: shape"):   # nothing half-written ...
        write_trace(str(bad), arrays, tr["meta"])
    assert not bad.exists()
    np.savez(bad, meta=json.dumps(tr["meta"]), **arrays)             # ... nor read
    with pytest.raises(TraceError, match="law_theta_f: shape"):
        read_trace(str(bad))
