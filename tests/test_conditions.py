"""Measured-conditions CSVs (rover_sim.conditions) and ``rover-sim wheel --conditions / --slip-angle``.

Predictions are checked against the steady-state solver called row by row by hand (the grouping
of rows into solver calls must not change an answer); bad files against the one-line contract.
"""
from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from contact_laws.bekker import steady_state
from contact_laws.soil import get_soil
from rover_sim.cli import main
from rover_sim.conditions import ConditionsError, predict, read_conditions

TOL = {
    "same_solver": 1e-12,      # relative: the same solver call, grouped or not
    "degrees": 1e-15,          # rad, deg → rad conversion
}

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(ROOT, "validation", "data")
SHARED = os.path.join(os.path.dirname(ROOT), "shared", "data")

GOOD = """id,radius_m,width_m,load_N,slip,slip_angle_deg,drawbar_pull_N,drawbar_pull_N_std,sinkage_m,note
a,0.1,0.08,40,0.2,0,3.0,0.5,0.01,first
b,0.1,0.08,40,-0.3,0,,,0.012,skid
c,0.1,0.08,40,0.2,20,2.0,,,yawed
d,0.15,0.1,60,0.5,-10,5.0,0.4,0.02,other wheel
"""


def _write(tmp_path, text, name="c.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_read_units_and_missing_cells(tmp_path):
    c = read_conditions(_write(tmp_path, GOOD))
    assert c.ids == ("a", "b", "c", "d")
    assert abs(c.slip_angle[2] - math.radians(20.0)) <= TOL["degrees"]
    assert np.isnan(c.measured["drawbar_pull_N"][1]) and c.measured["drawbar_pull_N"][3] == 5.0
    assert np.isnan(c.std["drawbar_pull_N"][2])
    assert c.quantities == ("drawbar_pull_N", "sinkage_m")
    assert np.all(c.grouser_height == 0.0) and len(c.sha256) == 64
    sub = c.subset(np.array([3, 0]))
    assert sub.ids == ("d", "a") and sub.load[0] == 60.0


def test_predict_equals_the_solver_row_by_row(tmp_path):
    c = read_conditions(_write(tmp_path, GOOD))
    soil = get_soil("dry_sand")
    p = predict(c, soil, {"bulldozing": True})
    for i in range(len(c)):
        ref = steady_state(soil, c.radius[i], c.width[i], c.load[i], [c.slip[i]],
                           beta=c.slip_angle[i], bulldozing=True)
        for q in ("sinkage_m", "drawbar_pull_N", "torque_Nm", "lateral_force_N"):
            assert p[q][i] == pytest.approx(ref[q][0], rel=TOL["same_solver"], abs=1e-300)
    # the slide is resisted: β > 0 gives F_l < 0 along l, β < 0 gives F_l > 0
    assert p["lateral_force_N"][2] < 0.0 < p["lateral_force_N"][3]


@pytest.mark.parametrize("text, field", [
    ("id,radius_m,width_m,load_N,slip\na,0.1,0.1,10,0\n", "slip_angle_deg"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg\na,0.1,0.1,ten,0,0\n", "load_N"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg\na,0.1,0.1,10,,0\n", "slip"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg\na,0.1,0.1,10,1.5,0\n", "slip"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg\na,-0.1,0.1,10,0.1,0\n", "radius_m"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg\na,0.1,0.1,10,0.1,90\n", "slip_angle_deg"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg\na,0.1,0.1,10,0.1,0\na,0.1,0.1,10,0.2,0\n", "id"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg,sinkage_m\na,0.1,0.1,10,0.1,0,x\n", "sinkage_m"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg,sinkage_m,sinkage_m_std\na,0.1,0.1,10,0.1,0,0.01,-1\n",
     "sinkage_m_std"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg,torque_Nm_std\na,0.1,0.1,10,0.1,0,1\n", "torque_Nm_std"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg,grouser_count\na,0.1,0.1,10,0.1,0,2.5\n", "grouser_count"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg\na,0.1,0.1,10,0.1\n", "row"),
    ("id,radius_m,width_m,load_N,slip,slip_angle_deg\n", "rows"),
])
def test_bad_files_name_file_and_field(tmp_path, text, field):
    path = _write(tmp_path, text)
    with pytest.raises(ConditionsError) as e:
        read_conditions(path)
    assert e.value.field == field and str(e.value).startswith(f"{path}: {field}: ")
    assert "\n" not in str(e.value)


def test_cli_wheel_conditions_keeps_ids(tmp_path, capsys):
    path = _write(tmp_path, GOOD)
    out = tmp_path / "pred.csv"
    assert main(["wheel", "--soil", "dry_sand", "--conditions", path, "-o", str(out)]) == 0
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    head = out.read_text().splitlines()[0].split(",")
    assert head[:5] == ["slip", "sinkage_m", "drawbar_pull_N", "torque_Nm", "normal_load_N"]
    assert [r["id"] for r in rows] == ["a", "b", "c", "d"]
    p = predict(read_conditions(path), get_soil("dry_sand"))   # the law's defaults: lateral on
    assert [float(r["drawbar_pull_N"]) for r in rows] == pytest.approx(p["drawbar_pull_N"], rel=1e-9)


def test_cli_wheel_slip_angle_rows(capsys):
    assert main(["wheel", "--soil", "dry_sand", "--radius", "0.1", "--width", "0.08", "--load", "40",
                 "--slip", "0.1,0.4", "--slip-angle", "0,15,30"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert len(rows) == 6
    ref = steady_state(get_soil("dry_sand"), 0.1, 0.08, 40.0, [0.1, 0.4], beta=math.radians(30))
    last = rows[-2:]
    assert [float(r["lateral_force_N"]) for r in last] == pytest.approx(ref["lateral_force_N"], rel=1e-9)
    assert [float(r["slip_angle_deg"]) for r in rows] == [0, 0, 15, 15, 30, 30]


@pytest.mark.parametrize("argv, field", [
    (["--conditions", "MISSING.csv"], "MISSING.csv: file"),
    (["--radius", "0.1", "--width", "0.1", "--load", "10", "--slip", "0.1", "--slip-angle", "95"],
     "--slip-angle"),
    (["--radius", "0.1", "--width", "0.1", "--slip", "0.1", "--slip-angle", "5"], "--load"),
])
def test_cli_wheel_bad_input_exit_2(tmp_path, capsys, argv, field):
    out = tmp_path / "x.csv"
    assert main(["wheel", "--soil", "dry_sand", *argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0] and not out.exists()


def test_cli_conditions_needs_bekker(tmp_path, capsys):
    path = _write(tmp_path, GOOD)
    assert main(["wheel", "--law", "coulomb", "--soil", "dry_sand", "--conditions", path]) == 2
    assert "--conditions" in capsys.readouterr().err


def test_converted_files_read_back():
    n = {}
    for f in sorted(os.listdir(DATA)):
        if f.endswith(".csv"):
            n[f] = len(read_conditions(os.path.join(DATA, f)))
    assert n["cmu_smooth.csv"] == n["cmu_grouser.csv"] == 54     # 63 rows minus β = 90°
    assert n["ding2011_smooth.csv"] == n["ding2011_lug10.csv"] == 6


@pytest.mark.skipif(not os.path.isdir(SHARED), reason="../shared/data not present")
def test_converter_reproduces_committed_files(tmp_path):
    subprocess.run([sys.executable, os.path.join(ROOT, "validation", "convert_data.py"),
                    "--out", str(tmp_path)], check=True, capture_output=True)
    for dirpath, _, files in os.walk(DATA):
        for f in files:
            rel = os.path.relpath(os.path.join(dirpath, f), DATA)
            assert (tmp_path / rel).read_bytes() == open(os.path.join(DATA, rel), "rb").read(), rel


def test_cmu_slip_along_heading_matches_file_at_beta_0():
    c = read_conditions(os.path.join(DATA, "cmu_smooth.csv"))
    with open(os.path.join(DATA, "cmu_smooth.csv"), newline="") as fh:
        slip_file = np.array([float(r["slip_file"]) for r in csv.DictReader(fh)])
    b0 = c.slip_angle == 0.0
    assert np.max(np.abs(c.slip[b0] - slip_file[b0])) < 2e-3     # the file rounds to 3 digits
    # locked wheels (V_ry = 0) at every β: s = −1; β = 60°, V_ry = 3.002, V_x = 9.994 mm/s by hand:
    # v_t = 9.994 cos 60° = 4.997, s = (3.002 − 4.997)/4.997
    locked = [i for i, n in enumerate(c.ids) if n.endswith("_v0")]
    assert len(locked) == 6 and np.all(c.slip[locked] == -1.0)
    i = c.ids.index("cmu_smooth_b60_v3")
    assert c.slip[i] == pytest.approx((3.002 - 4.997) / 4.997, abs=1e-6)


def test_cli_wheel_grousers(capsys):
    """With a law version that models grousers, --grouser-height/--grouser-count give the same rows
    as a conditions file with those columns (and differ from the smooth wheel); without one, exit 2
    naming the option."""
    from rover_sim.conditions import Conditions, solver_accepts

    argv = ["wheel", "--soil", "dry_sand", "--radius", "0.1", "--width", "0.08", "--load", "40",
            "--slip", "0.1,0.3", "--grouser-height", "0.01", "--grouser-count", "16"]
    rc = main(argv)
    out, err = capsys.readouterr()
    if not solver_accepts("grouser_height"):
        assert rc == 2 and "--grouser-height" in err
        return
    assert rc == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    one = np.ones(2)
    c = Conditions("x", ("a", "b"), 0.1 * one, 0.08 * one, 40 * one, np.array([0.1, 0.3]), 0 * one,
                   0.01 * one, 16 * one)
    p = predict(c, get_soil("dry_sand"))
    smooth = predict(dataclasses.replace(c, grouser_height=0 * one, grouser_count=0 * one),
                     get_soil("dry_sand"))
    assert [float(r["drawbar_pull_N"]) for r in rows] == pytest.approx(p["drawbar_pull_N"], rel=1e-9)
    assert np.all(p["drawbar_pull_N"] != smooth["drawbar_pull_N"])


def test_grouser_height_without_count_warns(tmp_path, capsys):
    text = ("id,radius_m,width_m,load_N,slip,slip_angle_deg,grouser_height_m\n"
            "a,0.1,0.08,40,0.2,0,0.005\n")
    path = _write(tmp_path, text)
    assert main(["wheel", "--soil", "dry_sand", "--conditions", path]) == 0
    err = capsys.readouterr().err
    assert "1 rows give grouser_height_m without grouser_count" in err
