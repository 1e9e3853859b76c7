"""``rover-sim fit`` (rover_sim.fit): recovery of known parameters, uncertainties, bounds, held-out
errors, the fitted soil file, and bad input.

The synthetic data are made by the same law (the steady-state solver) from a known soil, with
Gaussian noise of 2 % of each value (plus a small floor) whose σ is written in the ``_std``
columns; a correct fit must land within a few of its reported σ of the truth, and the residual
variance must come out near 1 (the weights are the true σ).
"""
from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pytest

from contact_laws.soil import get_soil, load_soil_file
from rover_sim import fit as F
from rover_sim.cli import main
from rover_sim.conditions import predict, read_conditions

TOL = {
    "z_sigma": 3.0,            # |fitted − true| ≤ 3 σ for each parameter (2 % noise, one draw)
    "sigma_rel_max": 0.25,     # σ / value: the data must pin the parameters down (cohesion, the
                               # weakest, measured 15 %; k_phi 8 %, n 2 %, φ 1 %, K 1 %)
    "s2": (0.6, 1.5),          # residual variance with the true σ as weights (m ≈ 90 values)
    "noise_free_rel": 2e-4,    # noise-free data: parameters back to this relative error
    "noise": 0.02,             # relative noise of the synthetic data (the 2 %)
}

TRUTH = dataclasses.replace(get_soil("dry_sand"), n=1.0, k_c=0.0, k_phi=2.0e6, cohesion=500.0,
                            friction_angle=math.radians(31.0), K=0.012)
# the start: the truth's fixed values (k_c, c1, c2 ...), the fitted ones away from the truth
START = dataclasses.replace(TRUTH, n=1.1, k_phi=1.53e6, cohesion=1040.0,
                            friction_angle=math.radians(28.0), K=0.025)


def _conditions(tmp_path, noise: float, seed: int = 3, name: str = "syn.csv", n_slip: int = 10,
                loads=(30.0, 45.0, 60.0), amp: float = 1.0) -> str:
    """A conditions file measured on TRUTH: DP, sinkage, torque, ``noise`` (relative) with its σ
    given in the _std columns; ``amp`` scales the noise drawn but not the σ written."""
    rows = [(f"r{k}", 0.1, 0.08, W, s) for k, (W, s) in
            enumerate((W, s) for W in loads for s in np.linspace(-0.5, 0.8, n_slip))]
    head = "id,radius_m,width_m,load_N,slip,slip_angle_deg"
    plain = tmp_path / ("plain_" + name)
    plain.write_text(head + "\n" + "".join(f"{i},{r},{b},{W},{s:.6f},0\n" for i, r, b, W, s in rows))
    c = read_conditions(str(plain))
    p = predict(c, TRUTH)
    rng = np.random.default_rng(seed)
    qs = ("drawbar_pull_N", "sinkage_m", "torque_Nm")
    lines = [head + "," + ",".join(f"{q},{q}_std" for q in qs)]
    for i, (rid, r, b, W, s) in enumerate(rows):
        cells = []
        for q in qs:
            floor = 1e-5 if q == "sinkage_m" else 0.002 * W * (r if q == "torque_Nm" else 1.0)
            sd = noise * abs(p[q][i]) + floor
            cells += [f"{p[q][i] + (amp * rng.normal() * sd if noise else 0.0):.12g}", f"{sd:.6g}"]
        lines.append(f"{rid},{r},{b},{W},{s:.6f},0," + ",".join(cells))
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return str(path)


NAMES = "k_phi,phi,K,n,cohesion"


def _start(names: str):
    """START for the parameters ``names``, the truth for every other value."""
    keep = {"n": "n", "k_phi": "k_phi", "cohesion": "cohesion", "phi": "friction_angle", "K": "K"}
    return dataclasses.replace(TRUTH, **{keep[n]: getattr(START, keep[n]) for n in names.split(",")},
                               K_y=START.K if "K" in names else TRUTH.K_y)


def test_recovers_synthetic_parameters_within_its_uncertainty(tmp_path):
    cond = read_conditions(_conditions(tmp_path, TOL["noise"]))
    specs = F.parse_params(NAMES, START)
    res = F.fit(cond, START, specs, weights="std")
    assert res.success and not res.at_bound and res.n_unfit == 0
    lo, hi = TOL["s2"]
    assert lo <= res.s2 <= hi
    for s in specs:
        true, got, sd = s.from_soil(TRUTH), res.values[s.name], res.sigma[s.name]
        assert sd > 0.0
        assert abs(got - true) <= TOL["z_sigma"] * sd, (s.name, true, got, sd)
        assert sd <= TOL["sigma_rel_max"] * abs(true), (s.name, sd)


def test_noise_free_data_give_the_truth_back(tmp_path):
    cond = read_conditions(_conditions(tmp_path, 0.0, n_slip=6))
    specs = F.parse_params("k_phi,phi,K", START)
    res = F.fit(cond, dataclasses.replace(TRUTH, k_phi=1.0e6, friction_angle=math.radians(25), K=0.03),
                specs, weights="std")
    for s in specs:
        assert res.values[s.name] == pytest.approx(s.from_soil(TRUTH), rel=TOL["noise_free_rel"])


def test_fewer_rows_than_parameters_fit_when_values_are_enough(tmp_path):
    """Each row's quantities are separate observations: three rows measuring DP, sinkage and
    torque (nine values) fix four parameters; noise-free data give the truth back."""
    cond = read_conditions(_conditions(tmp_path, 0.0, n_slip=3, loads=(45.0,)))
    assert len(cond) == 3
    specs = F.parse_params("k_phi,phi,K,n", START)
    res = F.fit(cond, _start("k_phi,phi,K,n"), specs, weights="std", starts=3)
    for s in specs:
        assert res.values[s.name] == pytest.approx(s.from_soil(TRUTH), rel=TOL["noise_free_rel"])


def test_uncertainty_scales_with_the_noise(tmp_path):
    """σ is scaled by the residual variance, not taken from the weights: the same draw of noise
    at 4× the amplitude, the σ columns unchanged, must report ≈ 4× the σ (3×–5×: the fit is
    nonlinear, so not exactly 4)."""
    start = _start("k_phi,phi,K")
    specs = F.parse_params("k_phi,phi,K", start)
    sig = []
    for amp, name in ((1.0, "a.csv"), (4.0, "b.csv")):
        cond = read_conditions(_conditions(tmp_path, 0.01, name=name, n_slip=6, amp=amp))
        sig.append(F.fit(cond, start, specs, weights="std").sigma)
    for k in ("k_phi", "phi", "K"):
        assert 3.0 <= sig[1][k] / sig[0][k] <= 5.0, (k, sig[1][k] / sig[0][k])


def test_parameter_held_by_a_bound_is_flagged(tmp_path):
    cond = read_conditions(_conditions(tmp_path, 0.0, n_slip=6))
    specs = F.parse_params("k_phi,phi", START, bounds=["phi=15:25"])   # the truth, 31°, is outside
    res = F.fit(cond, _start("k_phi,phi"), specs, weights="std")
    assert res.at_bound == {"phi": "upper"}
    assert res.values["phi"] == pytest.approx(25.0, abs=0.5)


def test_sinkage_offset_is_recovered(tmp_path):
    path = _conditions(tmp_path, 0.0, n_slip=6)
    text = open(path).read().splitlines()
    head = text[0].split(",")
    k = head.index("sinkage_m")
    shifted = [text[0]] + [",".join(c if j != k else f"{float(c) + 0.004:.12g}"
                                    for j, c in enumerate(line.split(","))) for line in text[1:]]
    open(path, "w").write("\n".join(shifted) + "\n")
    res = F.fit(read_conditions(path), TRUTH, F.parse_params("k_phi,sinkage_offset", TRUTH), weights="std")
    assert res.values["sinkage_offset"] == pytest.approx(0.004, abs=2e-6)
    assert res.values["k_phi"] == pytest.approx(TRUTH.k_phi, rel=1e-3)
    z_model = np.median(res.predictions["sinkage_m"]) - 0.004
    assert 0.004 < z_model and res.warnings == []      # a datum smaller than the model's sinkage
    assert not res.datum_dominates


def test_a_datum_larger_than_the_models_sinkage_is_warned_of(tmp_path):
    """An offset of 1.5 times the median sinkage: the measured sinkage is then mostly datum,
    which the fit recovers (so the data are consistent) and says."""
    path = _conditions(tmp_path, 0.0, n_slip=6)
    text = open(path).read().splitlines()
    k = text[0].split(",").index("sinkage_m")
    z = np.array([float(line.split(",")[k]) for line in text[1:]])
    off = 1.5 * float(np.median(z))
    open(path, "w").write("\n".join([text[0]] + [",".join(c if j != k else f"{float(c) + off:.12g}"
                                                 for j, c in enumerate(line.split(",")))
                                         for line in text[1:]]) + "\n")
    res = F.fit(read_conditions(path), TRUTH, F.parse_params("k_phi,sinkage_offset", TRUTH), weights="std")
    assert res.values["sinkage_offset"] == pytest.approx(off, rel=1e-3)
    assert len(res.warnings) == 1 and "exceeds the model's own median sinkage" in res.warnings[0]
    assert res.datum_dominates
    assert "warning: sinkage_offset" in F.summary_text(res, read_conditions(path))


def test_holdout_split_and_baseline(tmp_path):
    cond = read_conditions(_conditions(tmp_path, TOL["noise"], n_slip=6))
    tr, te = F.holdout_split(cond, 0.25, 7)
    tr2, te2 = F.holdout_split(cond, 0.25, 7)
    assert te.ids == te2.ids and len(te) == round(0.25 * len(cond))
    assert not set(tr.ids) & set(te.ids) and len(tr) + len(te) == len(cond)
    res = F.fit(tr, _start("k_phi,phi,K"), F.parse_params("k_phi,phi,K", START), weights="std")
    held = F.heldout_errors(res, tr, te)
    q = "drawbar_pull_N"
    base = np.sqrt(np.mean((np.mean(tr.measured[q]) - te.measured[q]) ** 2))
    assert held[q]["baseline_rms"] == pytest.approx(base, rel=1e-12)
    pred = predict(te, res.soil, res.options)[q]
    assert held[q]["rms"] == pytest.approx(np.sqrt(np.mean((pred - te.measured[q]) ** 2)), rel=1e-12)
    assert held[q]["ratio"] < 0.2       # the same law on unseen rows beats the mean by far


def test_cli_fit_writes_a_soil_file_that_reads_back(tmp_path, capsys):
    data = _conditions(tmp_path, TOL["noise"], n_slip=6)
    out, png = tmp_path / "fitted.toml", tmp_path / "fit.png"
    assert main(["fit", data, "--soil", "dry_sand", "--fit", "k_phi,phi,K", "--weights", "std",
                 "-o", str(out), "--plot", str(png), "--holdout", "0.2", "--seed", "1"]) == 0
    text = out.read_text()
    cond = read_conditions(data)
    train, _ = F.holdout_split(cond, 0.2, 1)
    assert f"# data sha256: {cond.sha256}" in text and "# command: rover-sim fit" in text
    assert "held-out rows" in text and "per point" in text and "# date: " in text
    soil = load_soil_file(str(out))
    res = F.fit(train, get_soil("dry_sand"), F.parse_params("k_phi,phi,K", START), weights="std")
    assert soil.k_phi == pytest.approx(res.values["k_phi"], rel=1e-9)
    assert math.degrees(soil.friction_angle) == pytest.approx(res.values["phi"], rel=1e-9)
    assert png.stat().st_size > 10_000
    assert "baseline" in capsys.readouterr().out


def _bad(tmp_path, capsys, argv, expect):
    out = tmp_path / "fitted.toml"
    rc = main(["fit", *argv, "--soil", "dry_sand", "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    for e in expect:
        assert e in err[0], err[0]
    assert not out.exists()
    assert "Traceback" not in err[0]


def test_bad_data_exit_2_one_line(tmp_path, capsys):
    good = _conditions(tmp_path, 0.0, n_slip=6)
    lines = open(good).read().splitlines()
    missing = tmp_path / "missing.csv"
    missing.write_text("\n".join(",".join(c for j, c in enumerate(line.split(",")) if j != 3)
                                 for line in lines) + "\n")
    _bad(tmp_path, capsys, [str(missing), "--fit", "k_phi"], [str(missing), "load_N", "missing"])
    nonnum = tmp_path / "nonnum.csv"
    nonnum.write_text("\n".join([lines[0], lines[1].replace(",0.1,", ",zero,", 1)] + lines[2:]) + "\n")
    _bad(tmp_path, capsys, [str(nonnum), "--fit", "k_phi"], [str(nonnum), "radius_m", "not a number"])
    few = tmp_path / "few.csv"
    head = "id,radius_m,width_m,load_N,slip,slip_angle_deg,sinkage_m"
    few.write_text(head + "\na,0.1,0.08,40,0.1,0,0.01\nb,0.1,0.08,40,0.3,0,0.012\n")
    _bad(tmp_path, capsys, [str(few), "--fit", "k_phi,phi,K"], [str(few), "rows", "too few"])
    _bad(tmp_path, capsys, [good, "--fit", "k_phi,zeta"], ["--fit", "zeta", "unknown parameter"])
    _bad(tmp_path, capsys, [good, "--fit", "k_phi", "--bound", "k_phi=5:1"], ["--bound", "k_phi"])
    _bad(tmp_path, capsys, [str(tmp_path / "nope.csv"), "--fit", "k_phi"], ["nope.csv", "file"])
    noq = tmp_path / "noq.csv"
    noq.write_text("id,radius_m,width_m,load_N,slip,slip_angle_deg\na,0.1,0.08,40,0.1,0\n")
    _bad(tmp_path, capsys, [str(noq), "--fit", "k_phi"], [str(noq), "columns"])
    _bad(tmp_path, capsys, [good, "--fit", "k_phi", "--law", "coulomb"], ["--law"])


def test_converted_cmu_fit_runs_and_reports(tmp_path, capsys):
    """The committed CMU file through the CLI (β = 0 rows only: a file of its own)."""
    src = os.path.join(os.path.dirname(os.path.dirname(__file__)), "validation", "data", "cmu_smooth.csv")
    lines = open(src).read().splitlines()
    b0 = tmp_path / "b0.csv"
    b0.write_text("\n".join([lines[0]] + [l for l in lines[1:] if "_b0_" in l]) + "\n")
    out = tmp_path / "cmu.toml"
    assert main(["fit", str(b0), "--soil", "dry_sand", "--fit", "k_phi,phi,K,sinkage_offset",
                 "-o", str(out)]) == 0
    assert "sinkage datum offset" in out.read_text()
    # from dry sand's moduli the fit ends where the datum carries the sinkage (README, Validation)
    assert "exceeds the model's own median sinkage" in capsys.readouterr().err
