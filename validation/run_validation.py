#!/usr/bin/env python3
r"""Single-wheel validation of rover_sim's soil laws: writes ``validation/REPORT.md``, its PNG plots
and ``validation/results.json`` (every number of the report, and the checks with their bounds).

    python validation/run_validation.py                 # regenerate the report (≈ 2–4 min on 2 cores)
    python validation/run_validation.py --out /tmp/v    # somewhere else (the slow test does this)

Cases (sources in the report; no number here is read off a figure):

1. Bekker's closed forms (static sinkage z0, compaction resistance R_c) for eight soil presets
   against the Wong–Reece steady-state solver (``contact_laws.bekker.steady_state``) and the
   dynamic test bed (``rover_sim.testbed.run_to_steady``, the multibody rig).
2. Wong & Reece (1967) test conditions, compact and loose sand (their Table 1, as transcribed in
   a public re-implementation); no measured values are publicly available, so model-only curves.
3. Seed 000's comparison soil and wheel (Azimi et al. 2013): ``bekker`` steady state and dynamic,
   ``elastoplastic`` dynamic.
4. Ishigami et al. (2007): Toyoura sand, their wheel, drawbar pull and sinkage against slip and
   the side force against slip angle, steady state and the dynamic rig with a yawed wheel.
5. The measured CMU single-wheel data (``../shared/data``): one soil per wheel fitted by least
   squares (k_φ, φ, K) on the β = 0 rows, then each law's trends against the measured ones.
6. Held-out validation (``validation/heldout.py``): declared training splits of the CMU and
   digitised data, errors on the unseen rows against the training-mean baseline, an ablation of
   the law's features, and issue 15's targets (reported, met or not; not among the checks).

The checks at the end compare numbers against stated bounds; ``tests/test_validation.py`` runs
this script (slow marker) and fails when any check fails.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import dataclasses
import datetime as _dt
import json
import math
import os
import shutil
import sys
import tempfile
import time
from typing import Any, Callable, Sequence

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
if ROOT not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, ROOT)

from contact_laws.bekker import (bekker_compaction_resistance, bekker_static_sinkage,  # noqa: E402
                                 steady_state, wong_reece)
from contact_laws.soil import PRESETS, Soil, soil_to_mapping  # noqa: E402
from rover_sim.trace import json_default  # noqa: E402

DATA = os.environ.get("ROVER_SIM_CMU_DATA") or os.path.join(
    os.path.dirname(ROOT), "shared", "data", "cmu_3d_terramechanics_singlewheel_summary.csv")
COMMAND = "python validation/run_validation.py"
LB, INCH = 4.4482216152605, 0.0254           # N per lbf, m per inch
PSI, PCI = LB / INCH ** 2, LB / INCH ** 3      # Pa per psi, N/m³ per lbf/in³

SOURCES = {
    "wong_table": "Wong, *Theory of Ground Vehicles* (4th ed. 2008), terrain-values table (Bekker/LLL "
                  "data), as listed in DESIGN §5 and `rover-sim soils`",
    "bekker": "Bekker, *Theory of Land Locomotion* (1956); closed forms as in Wong, op. cit. §4.2",
    "wr1967": "Wong & Reece 1967, 'Prediction of rigid wheel performance based on the analysis of "
              "soil-wheel stresses, Part I', J. Terramechanics 4(1) 81–98",
    "madsen": "github.com/jcmadsen/pyTerramechanics, `plot_WongReece.py` and `WongReece.py` (J. Madsen "
              "2013): Table 1 of Wong & Reece 1967 transcribed as code (commented block 'use the "
              "constants from Table 1 to validate procedure'); also the Azimi 2013 Table II soil",
    "azimi": "Azimi, Kövecses & Angeles 2013, IEEE T-RO 29(5) (seed 000); soil and wheel as given "
             "in the project brief and DESIGN, confirmed by the transcription of their Table II in "
             "jcmadsen/pyTerramechanics",
    "ishigami": "Ishigami, Miwa, Nagatani & Yoshida 2007, 'Terramechanics-based model for steering "
                "maneuver of planetary exploration rovers on loose soil', J. Field Robotics 24(3) "
                "233–250; soil table via the `toyoura_sand` preset; k_x = 0.043β + 0.036, "
                "k_y = 0.020β + 0.013 (β in rad), a0 = 0.40, a1 = 0.15 as in the public "
                "re-implementations (e.g. github.com/mmbaxter484/Mars-Terrain-Simulator "
                "`terramechanics_model.m`)",
    "ishigami2004": "Yoshida & Ishigami, 'Steering characteristics of a rigid wheel for "
                    "exploration on loose soil', IEEE/RSJ IROS 2004, pp. 3995–4000, abstract: 'the lateral force decreases "
                    "according to the increment of the slip ratio and increases according to the "
                    "increment of the slip angle', confirmed by their experiments",
    "cmu": "CMU Robomechanics Lab, github.com/robomechanics/3d-terramechanics "
           "(`raw-data-processing/all_smooth_data.mat`, `all_grouser_data.mat`), summarised in "
           "`../shared/data/cmu_3d_terramechanics_singlewheel_summary.csv` (3 trials per row, "
           "averaged); provenance and caveats in `../shared/data/README.md`",
}


# =============================================================================== dynamic rig
_OLD_WHEEL_ORIGIN = '''    <child link="wheel"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>'''


def _yawed_urdf(yaw_rad: float, directory: str) -> str:
    """The test-bed URDF with the wheel yawed about z by ``yaw_rad`` (slip angle on the rig)."""
    from rover_sim.testbed import TESTBED_URDF

    src = open(TESTBED_URDF, encoding="utf-8").read()
    if _OLD_WHEEL_ORIGIN not in src:  # pragma: no cover - the rig URDF changed
        raise RuntimeError("validation: cannot find the wheel joint origin in the test-bed URDF")
    path = os.path.join(directory, f"rig_yaw_{yaw_rad:.6f}.urdf")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(src.replace(_OLD_WHEEL_ORIGIN, _OLD_WHEEL_ORIGIN.replace('rpy="0 0 0"',
                                                                          f'rpy="0 0 {yaw_rad!r}"')))
    return path


def dyn_job(job: dict[str, Any]) -> dict[str, Any]:
    """One dynamic test-bed run (a process-pool worker).  Without yaw: run to steady state
    (``run_to_steady``); with a yawed wheel: a fixed duration, the last quarter averaged (the
    steady-state detector does not watch the lateral force)."""
    from rover_sim.integrator import SimulationDiverged
    from rover_sim.scenario import build, scenario_from_dict
    from rover_sim.simulate import simulate
    from rover_sim.testbed import TESTBED_URDF, run_to_steady

    t0 = time.perf_counter()
    yaw = math.radians(job.get("yaw_deg", 0.0))
    tmp = tempfile.mkdtemp(prefix="rs-validation-")
    try:
        urdf = _yawed_urdf(yaw, tmp) if yaw else TESTBED_URDF
        slip = job["slip"]
        if yaw:  # the rig's slip is along the rail; the wheel's is along its heading (v_t = V cos β)
            slip = 1.0 - (1.0 - slip) / math.cos(yaw) if slip >= 0 else slip
        raw = {"name": "validation", "model": {"urdf": urdf, "wheel_radius": job["r"],
                                               "wheel_width": job["b"]},
               "terrain": {"kind": "flat"}, "soil": dict(job["soil"]),
               "contact": {"law": job["law"], "params": dict(job.get("params") or {})},
               "sim": {"dt": job.get("dt", 1e-3), "duration": job.get("max_time", 20.0),
                       "gravity": 9.81},
               "testbed": {"speed": job.get("speed", 0.1), "load_N": job["W"],
                           "max_time": job.get("max_time", 20.0), "slip": float(slip),
                           "tol": job.get("tol", 0.003)}}
        scn = scenario_from_dict(raw, "validation rig", tmp)
        out = {"key": job["key"], "ok": True}
        try:
            if not yaw:
                row = run_to_steady(scn)
                out.update(sinkage_m=row.sinkage_m, drawbar_pull_N=row.drawbar_pull_N,
                           torque_Nm=row.torque_Nm, normal_load_N=row.normal_load_N,
                           lateral_force_N=0.0, steady=bool(row.steady), time_s=row.time_s)
            else:
                run_ = build(scn)
                sim, q0, v0 = run_.sim, run_.q0, run_.v0
                dur = job.get("duration", 3.0)
                tr = simulate(sim, q0, v0, dur, 10)
                late = tr["time"] >= 0.75 * dur
                F = tr["wheel_force"][late, 0]
                out.update(sinkage_m=float(tr["wheel_sinkage"][late, 0].mean()),
                           drawbar_pull_N=float(F[:, 0].mean()), torque_Nm=float(tr["wheel_torque"][late, 0].mean()),
                           normal_load_N=float(F[:, 2].mean()), lateral_force_N=float(np.abs(F[:, 1]).mean()),
                           slip=float(tr["wheel_slip"][late, 0].mean()),
                           slip_angle_deg=float(np.degrees(np.abs(tr["wheel_slip_angle"][late, 0])).mean()),
                           steady=True, time_s=dur)
        except SimulationDiverged as exc:
            out.update(ok=False, error=str(exc))
        out["wall_s"] = time.perf_counter() - t0
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run_jobs(jobs: Sequence[dict[str, Any]], n_proc: int) -> dict[str, dict[str, Any]]:
    if n_proc <= 1:
        return {j["key"]: dyn_job(j) for j in jobs}
    with cf.ProcessPoolExecutor(max_workers=n_proc) as ex:
        return {r["key"]: r for r in ex.map(dyn_job, jobs)}


def soil_map(soil: Soil) -> dict[str, Any]:
    m = soil_to_mapping(soil)
    m.pop("extras", None)
    return m


# ====================================================================== 1. Bekker closed forms
BEKKER_SOILS = ["dry_sand", "sandy_loam", "clayey_soil", "lete_sand", "snow", "lunar_nominal",
                "toyoura_sand", "azimi_2013"]
BEKKER_WHEEL = (0.15, 0.10)        # r, b [m]: the project's test-bed wheel


def _bekker_load(name: str) -> float:
    return 30.0 if name == "snow" else 100.0   # snow cannot carry 100 N within z ≤ r on this wheel


def _front_only(soil: Soil) -> Soil:
    """Bekker's own stress model inside Wong–Reece: peak at the bottom (θ_m → 0.01 θ_f, no rear
    branch to speak of), no shear (c = 0, φ → 0.001 rad)."""
    return dataclasses.replace(soil, c1=0.01, c2=0.0, cohesion=0.0, friction_angle=1e-3, n1=0.0)


def bekker_jobs() -> list[dict]:
    r, b = BEKKER_WHEEL
    return [dict(key=f"bekker/{n}", law="bekker", soil={"preset": n}, r=r, b=b, W=_bekker_load(n),
                 slip=0.0) for n in BEKKER_SOILS]


def bekker_case(dyn: dict[str, dict]) -> dict[str, Any]:
    from scipy import special

    r, b = BEKKER_WHEEL
    rows = []
    for name in BEKKER_SOILS:
        soil, W = PRESETS[name], _bekker_load(name)
        n = soil.n
        z0 = float(bekker_static_sinkage(W, r, b, soil))
        I_n = 0.5 * special.beta(0.5, n + 1)   # ∫₀¹ (1 − u²)^n du, the exact parabola factor
        z_par = (W / ((soil.k_c + b * soil.k_phi) * math.sqrt(2 * r) * I_n)) ** (2 / (2 * n + 1))
        fo = _front_only(soil)
        z_fo = float(steady_state(fo, r, b, W, [0.0])["sinkage_m"][0])
        ss = steady_state(soil, r, b, W, [0.0])
        z_wr = float(ss["sinkage_m"][0])
        k_fo = wong_reece(z_fo, 0.0, r, b, fo, n_quad=64)
        k_wr = wong_reece(z_wr, 0.0, r, b, soil, n_quad=64)
        d = dyn[f"bekker/{name}"]
        rows.append(dict(
            soil=name, n=n, W_N=W, z0_m=z0, z_par_m=z_par, z_front_only_m=z_fo, z_wr_m=z_wr,
            z_dyn_m=d["sinkage_m"], z0_over_D=z0 / (2 * r),
            Rc_closed_z0_N=float(bekker_compaction_resistance(z0, b, soil)),
            Rc_closed_front_N=float(bekker_compaction_resistance(z_fo, b, soil)),
            Fc_front_only_N=float(k_fo["F_c"][0]),
            Rc_closed_wr_N=float(bekker_compaction_resistance(z_wr, b, soil)),
            Fc_wr_N=float(k_wr["F_c"][0]),
            dp_wr_N=float(ss["drawbar_pull_N"][0]), dp_dyn_N=d["drawbar_pull_N"],
            T_wr_Nm=float(ss["torque_Nm"][0]), T_dyn_Nm=d["torque_Nm"], dyn_steady=d["steady"]))
    return {"wheel": {"r_m": r, "b_m": b}, "rows": rows}


# ================================================================== 2. Wong & Reece (1967)
def _wr_soil(name: str, c_psi, phi_deg, k1_psi, k2_pci, n, K_in, b_in, c1, c2=0.32) -> Soil:
    """Reece's σ = (k1 + k2 b)(z/b)^n as Bekker's (k_c/b + k_φ) z^n for this width b:
    k_c = k1 b^(1−n), k_φ = k2 b^(1−n) (exact for the one width the soil is used with)."""
    b = b_in * INCH
    return Soil(name=name, source=SOURCES["wr1967"] + "; Table 1 via " + SOURCES["madsen"],
                n=n, k_c=k1_psi * PSI * b ** (1 - n), k_phi=k2_pci * PCI * b ** (1 - n),
                cohesion=c_psi * PSI, friction_angle=math.radians(phi_deg), K=K_in * INCH, c1=c1,
                c2=c2, density=1600.0,
                notes="Reece-form k1, k2 converted for this wheel's width; density not given")


WR_CASES = {  # name: (soil args, wheel radius in, width in, load lbf); c1 as in the transcription
    "compact_sand": (dict(c_psi=0.10, phi_deg=33.3, k1_psi=20.0, k2_pci=2.5, n=0.47, K_in=1.5,
                          b_in=6.0, c1=0.43), 24.7, 6.0, 2006.0),
    "loose_sand": (dict(c_psi=0.12, phi_deg=31.1, k1_psi=0.0, k2_pci=2.0, n=1.15, K_in=1.5,
                        b_in=12.0, c1=0.18), 24.7, 12.0, 2085.0),
}
WR_SLIPS = np.round(np.linspace(0.0, 0.8, 17), 3)
WR_DYN_SLIPS = (0.1, 0.228, 0.5)


def wr_jobs() -> list[dict]:
    out = []
    for name, (sa, r_in, b_in, W_lb) in WR_CASES.items():
        soil = _wr_soil(name, **sa)
        for s in WR_DYN_SLIPS:
            out.append(dict(key=f"wr/{name}/bekker/{s}", law="bekker", soil=soil_map(soil),
                            r=r_in * INCH, b=b_in * INCH, W=W_lb * LB, slip=s, speed=0.2,
                            max_time=20.0))
    return out


def wr_case(dyn: dict[str, dict]) -> dict[str, Any]:
    out = {}
    for name, (sa, r_in, b_in, W_lb) in WR_CASES.items():
        soil = _wr_soil(name, **sa)
        r, b, W = r_in * INCH, b_in * INCH, W_lb * LB
        ss = steady_state(soil, r, b, W, WR_SLIPS)
        out[name] = dict(
            conditions=dict(r_m=r, b_m=b, W_N=W, r_in=r_in, W_lbf=W_lb, **sa,
                            k_c_SI=soil.k_c, k_phi_SI=soil.k_phi, cohesion_Pa=soil.cohesion,
                            K_m=soil.K),
            slip=WR_SLIPS.tolist(), sinkage_m=ss["sinkage_m"].tolist(),
            dp_over_W=(ss["drawbar_pull_N"] / W).tolist(), T_over_Wr=(ss["torque_Nm"] / (W * r)).tolist(),
            theta_f_deg=np.degrees(ss["theta_f"]).tolist(),
            dyn=[dict(slip=s, **{k: dyn[f"wr/{name}/bekker/{s}"][k] for k in
                                  ("sinkage_m", "drawbar_pull_N", "torque_Nm", "steady", "ok")})
                 for s in WR_DYN_SLIPS])
    return out


# ========================================================================= 3. seed 000
SEED_SLIPS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
SEED_WHEEL = (0.15, 0.10, 164.808)   # r, b [m], W [N]: D = 0.30 m; W ≈ 165 N, the rig's own weight


def seed_jobs() -> list[dict]:
    r, b, W = SEED_WHEEL
    return [dict(key=f"seed/{law}/{s}", law=law, soil={"preset": "azimi_2013"}, r=r, b=b, W=W,
                 slip=s, speed=0.1, max_time=20.0) for law in ("bekker", "elastoplastic")
            for s in SEED_SLIPS]


def seed_case(dyn: dict[str, dict]) -> dict[str, Any]:
    r, b, W = SEED_WHEEL
    soil = PRESETS["azimi_2013"]
    fine = np.round(np.linspace(0.0, 0.7, 15), 3)
    ss = steady_state(soil, r, b, W, fine)
    at = steady_state(soil, r, b, W, list(SEED_SLIPS))
    rows = []
    for i, s in enumerate(SEED_SLIPS):
        row = dict(slip=s, z_wr_m=float(at["sinkage_m"][i]), dp_wr_N=float(at["drawbar_pull_N"][i]),
                   T_wr_Nm=float(at["torque_Nm"][i]))
        for law in ("bekker", "elastoplastic"):
            d = dyn[f"seed/{law}/{s}"]
            row.update({f"z_{law}_m": d.get("sinkage_m"), f"dp_{law}_N": d.get("drawbar_pull_N"),
                        f"T_{law}_Nm": d.get("torque_Nm"), f"steady_{law}": d.get("steady"),
                        f"ok_{law}": d["ok"], f"time_{law}_s": d.get("time_s")})
        rows.append(row)
    return dict(wheel=dict(r_m=r, b_m=b, W_N=W), soil=soil_map(soil), rows=rows,
                curve=dict(slip=fine.tolist(), sinkage_m=ss["sinkage_m"].tolist(),
                           dp_N=ss["drawbar_pull_N"].tolist(), T_Nm=ss["torque_Nm"].tolist()))


# ========================================================================= 4. Ishigami 2007
ISH_WHEEL = (0.09, 0.11, 64.68)
ISH_BETAS = np.arange(0, 46, 5)
ISH_SLIPS_B = (0.1, 0.3, 0.5)
ISH_DYN = [("bekker", 0), ("bekker", 10), ("bekker", 20), ("bekker", 30), ("elastoplastic", 10),
           ("elastoplastic", 30)]
ISH_DYN_SLIP = 0.3


def _ishigami_K(soil: Soil, beta_rad: float) -> Soil:
    return dataclasses.replace(soil, K=0.043 * beta_rad + 0.036, K_y=0.020 * beta_rad + 0.013)


def ish_jobs() -> list[dict]:
    r, b, W = ISH_WHEEL
    return [dict(key=f"ish/{law}/{bd}", law=law, soil={"preset": "toyoura_sand"}, r=r, b=b, W=W,
                 slip=ISH_DYN_SLIP, yaw_deg=float(bd), speed=0.1, duration=3.0 if law == "bekker" else 5.0)
            for law, bd in ISH_DYN]


def ish_case(dyn: dict[str, dict]) -> dict[str, Any]:
    r, b, W = ISH_WHEEL
    soil = PRESETS["toyoura_sand"]
    slips = np.round(np.linspace(0.0, 0.9, 19), 3)
    s0 = steady_state(soil, r, b, W, slips)
    lat: dict[str, Any] = {}
    for s in ISH_SLIPS_B:
        fixed, varK = [], []
        for bd in ISH_BETAS:
            beta = math.radians(float(bd))
            o = steady_state(soil, r, b, W, [s], beta=beta, lateral=True, bulldozing=False)
            fixed.append(abs(float(o["lateral_force_N"][0])))
            o2 = steady_state(_ishigami_K(soil, beta), r, b, W, [s], beta=beta, lateral=True)
            varK.append(abs(float(o2["lateral_force_N"][0])))
        lat[str(s)] = dict(fixed_K=fixed, ishigami_K=varK)
    bull = []
    for bd in ISH_BETAS:
        o = steady_state(soil, r, b, W, [ISH_DYN_SLIP], beta=math.radians(float(bd)), lateral=True,
                         bulldozing=True)
        bull.append(abs(float(o["lateral_force_N"][0])))
    dyn_rows = []
    for law, bd in ISH_DYN:
        d = dyn[f"ish/{law}/{bd}"]
        o = steady_state(soil, r, b, W, [ISH_DYN_SLIP], beta=math.radians(bd), lateral=True)
        dyn_rows.append(dict(law=law, beta_deg=bd, ok=d["ok"], F_l_dyn_N=d.get("lateral_force_N"),
                             F_l_ss_N=abs(float(o["lateral_force_N"][0])), z_dyn_m=d.get("sinkage_m"),
                             z_ss_m=float(o["sinkage_m"][0]), slip_dyn=d.get("slip"),
                             beta_dyn_deg=d.get("slip_angle_deg")))
    return dict(wheel=dict(r_m=r, b_m=b, W_N=W), soil=soil_map(soil),
                slip=slips.tolist(), sinkage_m=s0["sinkage_m"].tolist(),
                dp_N=s0["drawbar_pull_N"].tolist(), T_Nm=s0["torque_Nm"].tolist(),
                betas_deg=ISH_BETAS.tolist(), lateral=lat, lateral_bulldozing_s03=bull, dyn=dyn_rows)


# ================================================================ 5. measured CMU single wheel
CMU_WHEEL = (0.0625, 0.05)        # r, b [m] (README: r 0.058–0.0625 m; 125 mm is the outer diameter)
CMU_FIT_RANGE = (-0.55, 0.95)     # slips used in the fit
CMU_FIXED = dict(n=1.0, k_c=0.0, cohesion=0.0, c1=0.43, c2=0.32, density=1330.0)
CMU_SCALES = dict(dp_N=0.5, sinkage_mm=2.0)   # residual scales: DP trial std; sinkage datum caveat


def cmu_rows() -> list[dict[str, Any]]:
    if not os.path.isfile(DATA):
        raise SystemExit(f"validation: {DATA}: measured data not found (set ROVER_SIM_CMU_DATA)")
    with open(DATA, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for r in rows:
        d = {k: (r[k] if k == "wheel" else float(r[k])) for k in r}
        out.append(d)
    return out


def _cmu_soil(wheel: str, lg_kphi: float, phi_deg: float, lg_K: float) -> Soil:
    return Soil(name=f"cmu_{wheel}_fit", source="least-squares fit to " + SOURCES["cmu"],
                n=CMU_FIXED["n"], k_c=CMU_FIXED["k_c"], k_phi=10 ** lg_kphi,
                cohesion=CMU_FIXED["cohesion"], friction_angle=math.radians(phi_deg), K=10 ** lg_K,
                c1=CMU_FIXED["c1"], c2=CMU_FIXED["c2"], density=CMU_FIXED["density"],
                notes="fitted k_phi, phi, K; n, k_c, c, c1, c2 fixed (validation/REPORT.md)")


def _wheel_slip(row: dict) -> float:
    """Slip along the wheel's heading: v_t = V_x cos β against the rim speed V_ry (DESIGN §3)."""
    vt, vr = row["Vx_mm_s"] * math.cos(math.radians(row["beta_deg"])), row["Vry_mm_s"]
    if vr >= vt:
        return (vr - vt) / vr if vr > 0 else 0.0
    return (vr - vt) / vt


def cmu_fit(rows: list[dict], wheel: str) -> dict[str, Any]:
    from scipy.optimize import least_squares

    r, b = CMU_WHEEL
    d = [x for x in rows if x["wheel"] == wheel and x["beta_deg"] == 0.0
         and CMU_FIT_RANGE[0] <= x["slip"] <= CMU_FIT_RANGE[1]]

    def model(p):
        soil = _cmu_soil(wheel, *p)
        z, dp = [], []
        for x in d:
            o = steady_state(soil, r, b, x["W_N"], [x["slip"]])
            z.append(o["sinkage_m"][0] * 1e3)
            dp.append(o["drawbar_pull_N"][0])
        return np.nan_to_num(np.array(z), nan=r * 1e3), np.nan_to_num(np.array(dp), nan=-100.0)

    zm = np.array([x["sinkage_mm"] for x in d])
    dpm = np.array([x["DP_N"] for x in d])

    def resid(p):
        z, dp = model(p)
        dz = (z - zm) - np.mean(z - zm)        # the sinkage datum is uncertain: a free offset
        return np.concatenate(((dp - dpm) / CMU_SCALES["dp_N"], dz / CMU_SCALES["sinkage_mm"]))

    p0, lo, hi = [6.0, 30.0, -2.0], [4.0, 20.0, -4.0], [9.0, 45.0, -1.0]
    fit = least_squares(resid, p0, bounds=(lo, hi), x_scale=[1.0, 10.0, 1.0])
    z, dp = model(fit.x)
    return dict(wheel=wheel, lg_kphi=float(fit.x[0]), phi_deg=float(fit.x[1]), lg_K=float(fit.x[2]),
                k_phi=float(10 ** fit.x[0]), K_m=float(10 ** fit.x[2]), cost=float(fit.cost),
                n_rows=len(d), rms_dp_N=float(np.sqrt(np.mean((dp - dpm) ** 2))),
                sinkage_offset_mm=float(np.mean(zm - z)), at_bound=bool(np.any(np.isclose(fit.x, lo)) or
                                                                      np.any(np.isclose(fit.x, hi))))


def cmu_jobs(rows: list[dict], fits: dict[str, dict]) -> list[dict]:
    r, b = CMU_WHEEL
    jobs = []
    for wheel, f in fits.items():
        soil = soil_map(_cmu_soil(wheel, f["lg_kphi"], f["phi_deg"], f["lg_K"]))
        sat = [x for x in rows if x["wheel"] == wheel and x["beta_deg"] == 0.0 and x["slip"] > 0.85]
        mu = sat[0]["DP_N"] / sat[0]["W_N"]
        f["coulomb_mu"] = mu
        for x in rows:
            if x["wheel"] != wheel or x["beta_deg"] != 0.0:
                continue
            for law, params in (("elastoplastic", {}), ("coulomb", {"mu": mu})):
                jobs.append(dict(key=f"cmu/{wheel}/{law}/{x['slip']}", law=law, soil=soil, r=r, b=b,
                                 W=x["W_N"], slip=x["slip"], params=params, speed=0.05, max_time=20.0))
    return jobs


def cmu_case(rows: list[dict], fits: dict[str, dict], dyn: dict[str, dict]) -> dict[str, Any]:
    r, b = CMU_WHEEL
    out: dict[str, Any] = {"wheel": {"r_m": r, "b_m": b}, "fixed": CMU_FIXED, "fit_range": CMU_FIT_RANGE,
                           "scales": CMU_SCALES}
    for wheel, f in fits.items():
        soil = _cmu_soil(wheel, f["lg_kphi"], f["phi_deg"], f["lg_K"])
        d0 = [x for x in rows if x["wheel"] == wheel and x["beta_deg"] == 0.0]
        tab = []
        for x in d0:
            o = steady_state(soil, r, b, x["W_N"], [x["slip"]])
            row = dict(slip=x["slip"], W_N=x["W_N"], dp_meas_N=x["DP_N"], dp_std_N=x["DP_std_N"],
                       z_meas_mm=x["sinkage_mm"], z_std_mm=x["sinkage_std_mm"],
                       dp_bekker_N=float(o["drawbar_pull_N"][0]), z_bekker_mm=float(o["sinkage_m"][0] * 1e3))
            for law in ("elastoplastic", "coulomb"):
                dd = dyn[f"cmu/{wheel}/{law}/{x['slip']}"]
                row[f"dp_{law}_N"] = dd.get("drawbar_pull_N")
                row[f"z_{law}_mm"] = None if dd.get("sinkage_m") is None else dd["sinkage_m"] * 1e3
                row[f"ok_{law}"] = dd["ok"]
            tab.append(row)
        lat = []
        for x in rows:
            if x["wheel"] != wheel or x["Vry_nom_mm_s"] not in (10.0, 40.0) or x["beta_deg"] >= 89.0:
                continue
            sw = _wheel_slip(x)
            o = steady_state(soil, r, b, x["W_N"], [sw], beta=math.radians(x["beta_deg"]),
                             lateral=True, bulldozing=True)
            lat.append(dict(beta_deg=x["beta_deg"], Vry_nom_mm_s=x["Vry_nom_mm_s"], slip_data=x["slip"],
                            slip_wheel=sw, W_N=x["W_N"], Flat_meas_N=x["Flat_N"],
                            Flat_bekker_N=abs(float(o["lateral_force_N"][0]))))
        out[wheel] = dict(fit=f, soil=soil_map(soil), beta0=tab, lateral=lat, trends=_trends(tab))
    return out


def _trends(tab: list[dict]) -> dict[str, dict[str, float]]:
    """Per source: sinkage change from s≈0 to s = −0.5 and to s = 0.9 (mm), the slip of the
    smallest sinkage, and the drawbar-pull saturation ratio (DP(0.9) − DP(0.5)) / (DP(0.5) − DP(0))."""
    s = np.array([t["slip"] for t in tab])
    i0, im, ip, ih = (int(np.argmin(np.abs(s - v))) for v in (0.0, -0.5, 0.9, 0.5))
    out = {}
    for src, zk, dk in (("measured", "z_meas_mm", "dp_meas_N"), ("bekker", "z_bekker_mm", "dp_bekker_N"),
                        ("elastoplastic", "z_elastoplastic_mm", "dp_elastoplastic_N"),
                        ("coulomb", "z_coulomb_mm", "dp_coulomb_N")):
        z = np.array([np.nan if t[zk] is None else t[zk] for t in tab], float)
        dp = np.array([np.nan if t[dk] is None else t[dk] for t in tab], float)
        rise = dp[ih] - dp[i0]
        out[src] = dict(dz_skid_mm=float(z[im] - z[i0]), dz_drive_mm=float(z[ip] - z[i0]),
                        slip_of_min_sinkage=float(s[int(np.nanargmin(z))]) if np.isfinite(z).any() else math.nan,
                        dp_saturation=float((dp[ip] - dp[ih]) / rise) if abs(rise) > 1e-9 else math.nan,
                        dp_rms_fit_N=float(np.sqrt(np.nanmean([(t[dk] - t["dp_meas_N"]) ** 2 for t in tab
                                                              if t[dk] is not None and
                                                              CMU_FIT_RANGE[0] <= t["slip"] <= CMU_FIT_RANGE[1]]))),
                        dp_at_locked_N=float(dp[int(np.argmin(s))]))
    return out


# ===================================================================================== checks
def checks(res: dict[str, Any]) -> list[dict[str, Any]]:
    """Each check: what, the bound, the value, pass/fail.  The bounds are stated where they come
    from (a known gap of a closed form, the solver's own tolerance, a published claim)."""
    out: list[dict[str, Any]] = []

    def add(name, value, ok, bound, why):
        out.append(dict(name=name, value=value, bound=bound, passed=bool(ok), why=why))

    rows = res["bekker"]["rows"]
    g_par = [abs(x["z_front_only_m"] / x["z_par_m"] - 1) - 0.5 * x["z0_over_D"] for x in rows]
    add("Bekker σ in Wong–Reece vs closed form (exact parabola factor): |z/z_par − 1| − 0.5 z0/D",
        max(g_par), max(g_par) <= 0.005, "≤ 0.005",
        "circle vs Bekker's parabola: first order in z0/D, coefficient ≤ 0.5 (tests/test_bekker.py "
        "circle_coef); 0.005 for the sliver of rear branch left by θ_m = 0.01 θ_f")
    gap = [x["z_wr_m"] / x["z0_m"] - 1 for x in rows]
    add("Wong–Reece (s = 0) sinkage vs Bekker z0: z_WR/z0 − 1", [min(gap), max(gap)],
        0.10 <= min(gap) and max(gap) <= 0.35, "in [0.10, 0.35]",
        "the stress peak at θ_m = c1 θ_f carries less load than Bekker's bottom peak (known gap)")
    rc = [abs(x["Fc_front_only_N"] / x["Rc_closed_front_N"] - 1) for x in rows]
    add("compaction resistance: r b ∫σ sinθ of the Bekker σ vs closed-form R_c at that sinkage",
        max(rc), max(rc) <= 0.02, "≤ 2 %",
        "R_c is exact for the front-only σ; the residual 1 % rear branch (θ_m = 0.01 θ_f) remains")
    dz = [abs(x["z_dyn_m"] / x["z_wr_m"] - 1) for x in rows]
    add("dynamic test bed vs steady-state solver, sinkage at s = 0 (8 soils)", max(dz), max(dz) <= 0.01,
        "≤ 1 %", "the multibody rig must settle where the solver says (same law)")
    ddp = [abs(x["dp_dyn_N"] - x["dp_wr_N"]) / x["W_N"] for x in rows]
    add("dynamic test bed vs steady-state solver, drawbar pull at s = 0, / W", max(ddp),
        max(ddp) <= 0.01, "≤ 0.01 W", "same")
    wr = res["wong_reece"]
    e = []
    for name, c in wr.items():
        for d in c["dyn"]:
            i = c["slip"].index(d["slip"]) if d["slip"] in c["slip"] else None
            if i is None:
                zs = float(np.interp(d["slip"], c["slip"], c["sinkage_m"]))
            else:
                zs = c["sinkage_m"][i]
            e.append(abs(d["sinkage_m"] / zs - 1) if d["ok"] else math.inf)
    add("Wong & Reece conditions: dynamic rig vs solver sinkage (1.25 m wheels, 9 kN)", max(e),
        max(e) <= 0.02, "≤ 2 %", "the rig carries a 9 kN load on a 1.25 m wheel like the solver")
    sd = res["seed000"]["rows"]
    b_ok = [max(abs(x["z_bekker_m"] / x["z_wr_m"] - 1), abs(x["dp_bekker_N"] - x["dp_wr_N"]) / 164.808)
            for x in sd if x["ok_bekker"]]
    add("seed 000: bekker dynamic vs steady (max of sinkage rel., DP/W)", max(b_ok),
        len(b_ok) == len(sd) and max(b_ok) <= 0.01, "≤ 0.01", "same law, steady state")
    ez = [x["z_elastoplastic_m"] / x["z_wr_m"] - 1 for x in sd if x["ok_elastoplastic"]]
    edp = [abs(x["dp_elastoplastic_N"] - x["dp_wr_N"]) / 164.808 for x in sd if x["ok_elastoplastic"]]
    eT = [abs(x["T_elastoplastic_Nm"] / x["T_wr_Nm"] - 1) for x in sd if x["ok_elastoplastic"] and x["slip"] >= 0.1]
    add("seed 000: elastoplastic vs Wong–Reece sinkage, z_EP/z_WR − 1", [min(ez), max(ez)],
        len(ez) == len(sd) and -0.02 <= min(ez) and max(ez) <= 0.15, "in [−0.02, 0.15]",
        "seed 000 claims agreement with Wong–Reece at steady state; the law's peak smoothing "
        "adds +2…5 % (its docstring), the rest is its flow-zone discretisation")
    add("seed 000: elastoplastic vs Wong–Reece drawbar pull, |ΔDP|/W", max(edp), max(edp) <= 0.03,
        "≤ 0.03", "same claim")
    add("seed 000: elastoplastic vs Wong–Reece torque (s ≥ 0.1), |ΔT|/T", max(eT), max(eT) <= 0.05,
        "≤ 5 %", "same claim")
    ish = res["ishigami"]
    fl = ish["lateral"]
    inc = all(np.all(np.diff(fl[s]["fixed_K"]) > 0) for s in fl)
    add("Ishigami: side force rises with slip angle (β = 0…45°, s = 0.1, 0.3, 0.5)", inc, inc, "monotonic",
        "published trend (Yoshida & Ishigami 2004, abstract)")
    dec = all(fl["0.1"]["fixed_K"][i] >= fl["0.3"]["fixed_K"][i] >= fl["0.5"]["fixed_K"][i]
              for i in range(1, len(ish["betas_deg"])))
    add("Ishigami: side force falls with slip ratio at fixed β", dec, dec, "monotonic",
        "published trend (Yoshida & Ishigami 2004, abstract)")
    dl = [abs(d["F_l_dyn_N"] - d["F_l_ss_N"]) / ish["wheel"]["W_N"] for d in ish["dyn"]
          if d["law"] == "bekker" and d["ok"]]
    add("Ishigami: dynamic yawed rig vs solver side force (bekker), / W", max(dl), max(dl) <= 0.01,
        "≤ 0.01 W", "the contact frame, slip angle and lateral shear through the multibody path")
    for wheel in ("smooth", "grouser"):
        c = res["cmu"][wheel]
        tm, tb = c["trends"]["measured"], c["trends"]["bekker"]
        add(f"CMU {wheel}: measured sinkage lowest near s = 0, rising on both sides",
            [tm["dz_skid_mm"], tm["dz_drive_mm"]], tm["dz_skid_mm"] > 0 and tm["dz_drive_mm"] > 0,
            "> 0 both", "the data README's description (sanity of the data as read)")
        add(f"CMU {wheel}: fitted φ physically plausible", c["fit"]["phi_deg"],
            25.0 <= c["fit"]["phi_deg"] <= 40.0 and not c["fit"]["at_bound"], "25–40°, not at a bound",
            "the sand's angle of repose is 29° (data README)")
        add(f"CMU {wheel}: bekker drawbar pull RMS error over the fit range", tb["dp_rms_fit_N"],
            tb["dp_rms_fit_N"] <= 2.5, "≤ 2.5 N", "≈ 0.1 W; the skid rows dominate the error")
        add(f"CMU {wheel}: bekker drawbar pull saturates (DP(0.9)−DP(0.5)) / (DP(0.5)−DP(0))",
            tb["dp_saturation"], tb["dp_saturation"] <= 0.5, "≤ 0.5",
            f"measured {tm['dp_saturation']:.2f}")
        add(f"CMU {wheel}: bekker sinkage rises on the driving side, z(0.9) − z(0)", tb["dz_drive_mm"],
            tb["dz_drive_mm"] > 0, "> 0", f"measured {tm['dz_drive_mm']:.1f} mm")
        te = c["trends"]["elastoplastic"]
        add(f"CMU {wheel}: elastoplastic drawbar pull RMS error over the fit range", te["dp_rms_fit_N"],
            te["dp_rms_fit_N"] <= 3.0, "≤ 3 N", "same soil as bekker; no refit")
    return out


# ===================================================================================== plots
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str) -> None:
    from rover_sim.trace import atomic_write

    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=100, format="png"), suffix=".png")


def plots(res: dict[str, Any], out_dir: str) -> list[str]:
    plt = _plt()
    names = []

    def emit(fig, name: str) -> None:
        _save(fig, os.path.join(out_dir, name))
        plt.close(fig)
        names.append(name)

    # 1 Bekker closed forms
    rows = res["bekker"]["rows"]
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True)
    x = np.arange(len(rows))
    for k, (key, lab) in enumerate((("z0_m", "Bekker closed form z0"),
                                    ("z_front_only_m", "solver, Bekker σ (no shear, peak at bottom)"),
                                    ("z_wr_m", "solver, Wong–Reece s = 0"),
                                    ("z_dyn_m", "dynamic test bed, s = 0"))):
        ax[0].bar(x + (k - 1.5) * 0.2, [r_[key] * 1e3 for r_ in rows], 0.2, label=lab)
    ax[0].set_xticks(x, [r_["soil"] for r_ in rows], rotation=30, ha="right")
    ax[0].set_ylabel("sinkage [mm]")
    ax[0].set_yscale("log")
    ax[0].legend(fontsize=8)
    ax[0].set_title("static sinkage, r = 0.15 m, b = 0.10 m (W = 100 N; snow 30 N)")
    for k, (key, lab) in enumerate((("Rc_closed_z0_N", "closed-form R_c(z0)"),
                                    ("Fc_front_only_N", "r b ∫σ sinθ, Bekker σ"),
                                    ("Fc_wr_N", "r b ∫σ sinθ, Wong–Reece"),
                                    ("dp_dyn_N", "−DP, dynamic test bed s = 0"))):
        vals = [(-r_[key] if key == "dp_dyn_N" else r_[key]) for r_ in rows]
        ax[1].bar(x + (k - 1.5) * 0.2, vals, 0.2, label=lab)
    ax[1].set_xticks(x, [r_["soil"] for r_ in rows], rotation=30, ha="right")
    ax[1].set_ylabel("resistance [N]")
    ax[1].legend(fontsize=8)
    ax[1].set_title("compaction resistance")
    emit(fig, "bekker_closed_form.png")

    # 2 Wong & Reece
    wr = res["wong_reece"]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    for name, c in wr.items():
        s = np.array(c["slip"])
        for a, key, lab, f in ((ax[0], "dp_over_W", "DP / W", 1.0), (ax[1], "T_over_Wr", "T / (W r)", 1.0),
                               (ax[2], "sinkage_m", "sinkage [cm]", 100.0)):
            line, = a.plot(s, np.array(c[key]) * f, label=f"{name.replace('_', ' ')} (steady)")
            W, r = c["conditions"]["W_N"], c["conditions"]["r_m"]
            dv = {"dp_over_W": [d["drawbar_pull_N"] / W for d in c["dyn"]],
                  "T_over_Wr": [d["torque_Nm"] / (W * r) for d in c["dyn"]],
                  "sinkage_m": [d["sinkage_m"] * 100 for d in c["dyn"]]}[key]
            a.plot([d["slip"] for d in c["dyn"]], dv, "o", color=line.get_color(), label=f"{name.replace('_', ' ')} (dynamic rig)")
            a.set_xlabel("slip")
            a.set_ylabel(lab)
            a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle("Wong & Reece (1967) Table 1 conditions: model only (no public measured values)")
    emit(fig, "wong_reece_1967.png")

    # 3 seed 000
    sd = res["seed000"]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    cu = sd["curve"]
    for a, key, ck, lab, f in ((ax[0], "dp", "dp_N", "drawbar pull [N]", 1), (ax[1], "T", "T_Nm", "torque [N·m]", 1),
                               (ax[2], "z", "sinkage_m", "sinkage [mm]", 1e3)):
        a.plot(cu["slip"], np.array(cu[ck]) * f, "k-", label="bekker steady state (Wong–Reece)")
        for law, mk in (("bekker", "s"), ("elastoplastic", "o")):
            unit = {"dp": "N", "T": "Nm", "z": "m"}[key]
            a.plot([r_["slip"] for r_ in sd["rows"]], [r_[f"{key}_{law}_{unit}"] * f for r_ in sd["rows"]], mk,
                   mfc="none", label=f"{law}, dynamic test bed")
        a.set_xlabel("slip")
        a.set_ylabel(lab)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle("seed 000 comparison soil (c 234 Pa, φ 30°, k_φ 4.1e5, n 0.8, K 13 mm), D 0.30 m, b 0.10 m, W 164.8 N")
    emit(fig, "seed000.png")

    # 4 Ishigami
    ish = res["ishigami"]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    ax[0].plot(ish["slip"], ish["dp_N"], label="drawbar pull [N]")
    ax[0].plot(ish["slip"], np.array(ish["sinkage_m"]) * 1e3, label="sinkage [mm]")
    ax[0].plot(ish["slip"], np.array(ish["T_Nm"]) * 10, label="torque × 10 [N·m]")
    ax[0].set_xlabel("slip")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3)
    ax[0].set_title("β = 0, steady state")
    for s, lat in ish["lateral"].items():
        line, = ax[1].plot(ish["betas_deg"], lat["fixed_K"], label=f"s = {s}, K, K_y fixed")
        ax[1].plot(ish["betas_deg"], lat["ishigami_K"], "--", color=line.get_color(),
                   label=f"s = {s}, K(β), K_y(β) (Ishigami)")
    ax[1].plot(ish["betas_deg"], ish["lateral_bulldozing_s03"], ":", color="k", label="s = 0.3, + side-wall bulldozing")
    ax[1].set_xlabel("slip angle β [deg]")
    ax[1].set_ylabel("side force [N]")
    ax[1].legend(fontsize=7)
    ax[1].grid(alpha=0.3)
    ax[1].set_title("side force vs slip angle (steady state)")
    for law, mk in (("bekker", "s"), ("elastoplastic", "o")):
        dd = [d for d in ish["dyn"] if d["law"] == law and d["ok"]]
        ax[2].plot([d["beta_deg"] for d in dd], [d["F_l_dyn_N"] for d in dd], mk, mfc="none",
                   label=f"{law}, dynamic rig (yawed wheel)")
    ax[2].plot(ish["betas_deg"], ish["lateral"]["0.3"]["fixed_K"], "k-", label="bekker steady state")
    ax[2].set_xlabel("slip angle β [deg]")
    ax[2].set_ylabel("side force [N]")
    ax[2].legend(fontsize=8)
    ax[2].grid(alpha=0.3)
    ax[2].set_title(f"s = {ISH_DYN_SLIP}")
    fig.suptitle("Ishigami et al. (2007): Toyoura sand, r 0.09 m, b 0.11 m, W 64.68 N (model only)")
    emit(fig, "ishigami_2007.png")

    # 5 CMU
    for wheel in ("smooth", "grouser"):
        c = res["cmu"][wheel]
        t = c["beta0"]
        s = np.array([x["slip"] for x in t])
        fig, ax = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
        ax[0].errorbar(s, [x["dp_meas_N"] for x in t], [x["dp_std_N"] for x in t], fmt="ko", label="measured")
        for law, st in (("bekker", "-"), ("elastoplastic", "--"), ("coulomb", ":")):
            ax[0].plot(s, [x[f"dp_{law}_N"] for x in t], st, label=law)
        ax[0].axvspan(CMU_FIT_RANGE[0], 0.95, color="0.9", zorder=0, label="fit range")
        ax[0].set_xlabel("slip")
        ax[0].set_ylabel("drawbar pull [N]")
        ax[0].legend(fontsize=8)
        ax[0].grid(alpha=0.3)
        i0 = int(np.argmin(np.abs(s)))
        zm = np.array([x["z_meas_mm"] for x in t])
        ax[1].errorbar(s, zm - zm[i0], [x["z_std_mm"] for x in t], fmt="ko", label="measured")
        for law, st in (("bekker", "-"), ("elastoplastic", "--"), ("coulomb", ":")):
            z = np.array([np.nan if x[f"z_{law}_mm"] is None else x[f"z_{law}_mm"] for x in t])
            ax[1].plot(s, z - z[i0], st, label=law)
        ax[1].set_xlabel("slip")
        ax[1].set_ylabel("sinkage − sinkage at s ≈ 0 [mm]")
        ax[1].legend(fontsize=8)
        ax[1].grid(alpha=0.3)
        for nom, mk in ((10.0, "o"), (40.0, "^")):
            L = [x for x in c["lateral"] if x["Vry_nom_mm_s"] == nom]
            line, = ax[2].plot([x["beta_deg"] for x in L], [x["Flat_meas_N"] for x in L], "k" + mk,
                               mfc="none", label=f"measured, V_ry {nom:g} mm/s")
            ax[2].plot([x["beta_deg"] for x in L], [x["Flat_bekker_N"] for x in L], "-" if nom == 10 else "--",
                       label=f"bekker (+bulldozing), V_ry {nom:g} mm/s")
        ax[2].set_xlabel("slip angle β [deg]")
        ax[2].set_ylabel("lateral force [N]")
        ax[2].legend(fontsize=7)
        ax[2].grid(alpha=0.3)
        f = c["fit"]
        fig.suptitle(f"CMU single wheel, {wheel}: fitted k_φ = {f['k_phi']:.3g} N/m³, φ = {f['phi_deg']:.1f}°, "
                     f"K = {f['K_m'] * 1e3:.1f} mm (n = 1, c = 0); coulomb μ = {f['coulomb_mu']:.3f}")
        emit(fig, f"cmu_{wheel}.png")
    return names


# ===================================================================================== report
def _f(x, fmt=".3g"):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return format(x, fmt)


def report(res: dict[str, Any], pngs: list[str], heldout_lines: Sequence[str] = ()) -> str:
    L: list[str] = []
    meta = res["meta"]
    L += ["# rover_sim single-wheel validation", "",
          f"Regenerate: `{COMMAND}` (from the repository root; writes this file, `results.json` and "
          f"the PNGs next to it). Generated {meta['date']} with rover_sim {meta['versions']['rover_sim']}, "
          f"numpy {meta['versions']['numpy']}, scipy {meta['versions']['scipy']}, pinocchio "
          f"{meta['versions'].get('pinocchio', '?')}; {meta['runtime_s']:.0f} s on {meta['jobs']} process(es). "
          "Checked by `tests/test_validation.py` (slow marker)."
          + (f" This rendering reused the dynamic test-bed runs of an earlier run "
             f"(`--reuse-dynamic {meta['reused_from']}`); everything else was recomputed."
             if meta.get("reused_from") else ""), "",
          "Nothing in this report was read off a figure: every published number below is a parameter "
          "or a test condition from a table (or its public transcription), or a measured value from a "
          "data file. Where no measured values are publicly available (Wong & Reece 1967, Ishigami 2007) "
          "the curves are model-only and say so.", ""]
    nc = sum(c["passed"] for c in res["checks"])
    L += [f"## Headline ({nc} of {len(res['checks'])} checks pass)", ""]
    L += _headline(res)
    L += ["", "## Checks", "", "| check | value | bound | why | |", "|---|---|---|---|---|"]
    for c in res["checks"]:
        v = c["value"]
        vs = ", ".join(_f(x) for x in v) if isinstance(v, list) else (str(v) if isinstance(v, bool) else _f(v))
        L.append(f"| {c['name']} | {vs} | {c['bound']} | {c['why']} | {'pass' if c['passed'] else '**FAIL**'} |")

    # 1
    b = res["bekker"]
    L += ["", "## 1. Bekker's closed forms against the steady-state solver and the dynamic test bed", "",
          f"Wheel r = {b['wheel']['r_m']} m, b = {b['wheel']['b_m']} m, load 100 N (snow 30 N: it cannot "
          "carry 100 N within z ≤ r), s = 0. Soils: the presets (" + SOURCES["wong_table"] + "; lunar, "
          "Toyoura and seed-000 sets as cited by `rover-sim soils`). Closed forms: " + SOURCES["bekker"] + ":",
          "", "    z0 = [3W / ((3 − n)(k_c + b k_φ)√D)]^(2/(2n+1)),   R_c = b (k_c/b + k_φ) z^(n+1)/(n+1)", "",
          "z_par uses the exact ∫₀¹(1 − u²)ⁿ du instead of Bekker's 1 − n/3 (equal for n = 1). "
          "'Bekker σ' runs the solver with Bekker's own stress model (peak at the bottom, θ_m = 0.01 θ_f, "
          "no shear): its sinkage differs from z_par only by the circle-vs-parabola approximation "
          "(first order in z0/D). Full Wong–Reece at s = 0 sinks "
          f"{min(r_['z_wr_m'] / r_['z0_m'] for r_ in b['rows']) * 100 - 100:.0f}–"
          f"{max(r_['z_wr_m'] / r_['z0_m'] for r_ in b['rows']) * 100 - 100:.0f} % deeper than z0: the peak at "
          "θ_m = c1 θ_f (c1 = 0.43) squeezes the front profile onto [0, θ_m], which carries less load "
          "(the known gap, quantified in tests/test_bekker.py). The dynamic test bed (multibody rig, "
          "`bekker` law) settles on the solver's answer.", "",
          "| soil | n | W [N] | z0 [mm] | z_par [mm] | Bekker σ [mm] | Wong–Reece [mm] | dynamic [mm] | z_WR/z0 | R_c(z0) [N] | ∫σ sinθ, Bekker σ / R_c | ∫σ sinθ, WR / R_c(z_WR) | DP s=0 solver / dynamic [N] |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r_ in b["rows"]:
        L.append(f"| {r_['soil']} | {r_['n']:g} | {r_['W_N']:g} | {r_['z0_m'] * 1e3:.2f} | {r_['z_par_m'] * 1e3:.2f} | "
                 f"{r_['z_front_only_m'] * 1e3:.2f} | {r_['z_wr_m'] * 1e3:.2f} | {r_['z_dyn_m'] * 1e3:.2f} | "
                 f"{r_['z_wr_m'] / r_['z0_m']:.3f} | {r_['Rc_closed_z0_N']:.2f} | "
                 f"{r_['Fc_front_only_N'] / r_['Rc_closed_front_N']:.4f} | {r_['Fc_wr_N'] / r_['Rc_closed_wr_N']:.3f} | "
                 f"{r_['dp_wr_N']:.2f} / {r_['dp_dyn_N']:.2f} |")
    L += ["", "![Bekker closed forms](bekker_closed_form.png)"]

    # 2
    L += ["", "## 2. Wong & Reece (1967) test conditions (model only)", "",
          "Source of the conditions: " + SOURCES["wr1967"] + ", Table 1, as transcribed in " + SOURCES["madsen"] +
          ". We found no public copy of the paper's measured drawbar pull, torque or sinkage values "
          "(its Figs. 8–11 are not reproduced in any public material we could search), so the curves "
          "below are the model's prediction for the published conditions, not a comparison. Reece's "
          "pressure–sinkage σ = (k1 + k2 b)(z/b)ⁿ is converted to Bekker's form for each wheel's width "
          "(k_c = k1 b^(1−n), k_φ = k2 b^(1−n)); 1 lbf = 4.448 N, 1 in = 25.4 mm.", "",
          "| sand | r [m] | b [m] | W [N] | n | k_c [N/m^(n+1)] | k_φ [N/m^(n+2)] | c [Pa] | φ [°] | K [mm] | c1, c2 |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, c in res["wong_reece"].items():
        k = c["conditions"]
        L.append(f"| {name.replace('_', ' ')} ({k['W_lbf']:g} lbf, {k['r_in']:g} in × {k['b_in']:g} in) | "
                 f"{k['r_m']:.4f} | {k['b_m']:.4f} | {k['W_N']:.0f} | {k['n']:g} | {k['k_c_SI']:.4g} | "
                 f"{k['k_phi_SI']:.4g} | {k['cohesion_Pa']:.0f} | {k['phi_deg']:g} | {k['K_m'] * 1e3:.1f} | "
                 f"{k['c1']:g}, 0.32 |")
    L += ["", "| sand | slip | sinkage [cm] | DP/W | T/(W r) | θ_f [°] | dynamic rig: sinkage [cm], DP/W |",
          "|---|---|---|---|---|---|---|"]
    for name, c in res["wong_reece"].items():
        dyn = {d["slip"]: d for d in c["dyn"]}
        for i, s in enumerate(c["slip"]):
            if s not in (0.0, 0.1, 0.2, 0.3, 0.5, 0.7) and s not in dyn:
                continue
            dd = ""
            if s in dyn:
                d = dyn[s]
                dd = f"{d['sinkage_m'] * 100:.2f}, {d['drawbar_pull_N'] / c['conditions']['W_N']:.3f}"
            L.append(f"| {name.replace('_', ' ')} | {s:g} | {c['sinkage_m'][i] * 100:.2f} | {c['dp_over_W'][i]:.3f} | "
                     f"{c['T_over_Wr'][i]:.3f} | {c['theta_f_deg'][i]:.1f} | {dd} |")
        for s, d in dyn.items():
            if s not in c["slip"]:
                L.append(f"| {name.replace('_', ' ')} | {s:g} (rig only) | | | | | {d['sinkage_m'] * 100:.2f}, "
                         f"{d['drawbar_pull_N'] / c['conditions']['W_N']:.3f} |")
    L += ["", "![Wong & Reece conditions](wong_reece_1967.png)"]

    # 3
    sd = res["seed000"]
    L += ["", "## 3. Seed 000's comparison soil and wheel", "",
          "Soil c = 234 Pa, φ = 30°, k_φ = 4.1e5 N/m^2.8, k_c = 0, n = 0.8, K = 13 mm; wheel D = 0.30 m, "
          "b = 0.10 m, W = 164.8 N (the rig's own weight, ≈ 165 N). Source: " + SOURCES["azimi"] + ". "
          "Only the seed's abstract and introduction are available: its claim is agreement of the "
          "elastoplastic model with Wong–Reece at steady state, so Wong–Reece (the `bekker` "
          "steady-state solver) is the reference here, not a measurement. c1 = 0.43, c2 = 0.32 are our "
          "preset's typical choices (the transcription in jcmadsen/pyTerramechanics runs this soil "
          "with c1 = 0.18, loose sand; the paper's own value is not available to us). Dynamic rows: "
          "the test bed at 0.1 m/s run until steady (window means within 0.3 %).", "",
          "| slip | WR sinkage [mm] | bekker dyn | elastoplastic dyn | WR DP [N] | bekker dyn | elastoplastic dyn | WR T [N·m] | bekker dyn | elastoplastic dyn |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r_ in sd["rows"]:
        L.append(f"| {r_['slip']:g} | {r_['z_wr_m'] * 1e3:.2f} | {_f(r_['z_bekker_m'] * 1e3, '.2f')} | "
                 f"{_f(r_['z_elastoplastic_m'] * 1e3 if r_['z_elastoplastic_m'] is not None else None, '.2f')} | "
                 f"{r_['dp_wr_N']:.2f} | {_f(r_['dp_bekker_N'], '.2f')} | {_f(r_['dp_elastoplastic_N'], '.2f')} | "
                 f"{r_['T_wr_Nm']:.3f} | {_f(r_['T_bekker_Nm'], '.3f')} | {_f(r_['T_elastoplastic_Nm'], '.3f')} |")
    L += ["", "![seed 000](seed000.png)"]

    # 4
    ish = res["ishigami"]
    L += ["", "## 4. Ishigami et al. (2007): Toyoura sand, slip and slip angle (model only)", "",
          "Soil n = 1, k_c = 1.37e3, k_φ = 8.14e5 (SI), c = 0.8 kPa, φ = 37.2°, K = 36 mm, K_y = 13 mm, "
          "c1 = 0.40, c2 = 0.15, ρ = 1600 kg/m³; wheel r = 0.09 m, b = 0.11 m, W = 64.68 N. Source: " +
          SOURCES["ishigami"] + ". The paper's measured forces are in figures we could not access as "
          "numbers, so these are model curves for its conditions. Published *trends* we can check: " +
          SOURCES["ishigami2004"] + ". 'K(β)' uses the paper's slip-angle-dependent moduli; our "
          "`bekker` law keeps K, K_y fixed (documented in the preset). Exit angle θ_r = 0 (Ishigami's "
          "λ = 0.9 rebound is not used). The dynamic rows run the multibody test bed with the wheel "
          f"yawed by β (a modified rig URDF) at slip {ISH_DYN_SLIP} along the wheel's heading, 3 s "
          "(elastoplastic 5 s), the last quarter averaged. `elastoplastic` gives about half the side "
          "force of `bekker` here: its shear band hardens with the one modulus K = 36 mm in both "
          "directions (the preset's K_y = 13 mm is not used) and shares one strength "
          "|τ| ≤ c + σ tanφ between the longitudinal and lateral shear, whereas `bekker` follows "
          "Ishigami in mobilising the two independently, each up to the full strength.", "",
          "| β [°] | " + " | ".join(f"F_l s={s} [N]" for s in ISH_SLIPS_B) + " | F_l s=0.3, K(β) | F_l s=0.3, + bulldozing |",
          "|---|" + "---|" * (len(ISH_SLIPS_B) + 2)]
    for i, bd in enumerate(ish["betas_deg"]):
        L.append(f"| {bd} | " + " | ".join(f"{ish['lateral'][str(s)]['fixed_K'][i]:.2f}" for s in ISH_SLIPS_B)
                 + f" | {ish['lateral']['0.3']['ishigami_K'][i]:.2f} | {ish['lateral_bulldozing_s03'][i]:.2f} |")
    L += ["", "| law | β [°] | side force, dynamic rig [N] | steady-state solver [N] | sinkage dyn / solver [mm] | measured slip, slip angle on the rig |",
          "|---|---|---|---|---|---|"]
    for d in ish["dyn"]:
        L.append(f"| {d['law']} | {d['beta_deg']} | {_f(d['F_l_dyn_N'], '.2f')} | {d['F_l_ss_N']:.2f} | "
                 f"{_f(d['z_dyn_m'] * 1e3 if d['z_dyn_m'] is not None else None, '.2f')} / {d['z_ss_m'] * 1e3:.2f} | "
                 f"{_f(d['slip_dyn'], '.3f')}, {_f(d['beta_dyn_deg'], '.2f')}° |")
    i3 = ish["slip"].index(0.3) if 0.3 in ish["slip"] else None
    if i3 is not None:
        L += ["", f"At β = 0, s = 0.3: sinkage {ish['sinkage_m'][i3] * 1e3:.1f} mm, drawbar pull "
                  f"{ish['dp_N'][i3]:.2f} N, torque {ish['T_Nm'][i3]:.3f} N·m (steady state)."]
    L += ["", "![Ishigami 2007](ishigami_2007.png)"]

    # 5
    cm = res["cmu"]
    L += ["", "## 5. Measured single-wheel data (CMU): one fitted soil per wheel", "",
          "Data: " + SOURCES["cmu"] + ". Wheel r = 0.0625 m (the README gives 0.058–0.0625 m; the outer "
          "radius is used, grousers included), b = 0.05 m; the measured load of each row is used.", "",
          "**Soil parameters.** The lab's Bekker parameters are not published, so per wheel three are "
          "fitted by least squares (`scipy.optimize.least_squares`) on the β = 0 rows with "
          f"−0.5 ≤ s ≤ 0.9 ({cm['smooth']['fit']['n_rows']} of {len(cm['smooth']['beta0'])} rows): "
          "k_φ, φ and K. Fixed, with the reason: n = 1 "
          "(fine dry sand, as Toyoura; n and k_φ are nearly interchangeable over one load), k_c = 0 and "
          "c = 0 (dry cohesionless sand), c1 = 0.43, c2 = 0.32 (Wong–Reece's compact-sand values; the "
          "data do not separate them from k_φ), density 1330 kg/m³ (README). Residuals: drawbar pull "
          f"/ {CMU_SCALES['dp_N']} N (the trial scatter) and sinkage / {CMU_SCALES['sinkage_mm']} mm "
          "*after removing the mean offset* (the README warns that the sinkage datum is uncertain; only "
          "its trend with slip is fitted). The locked and nearly locked rows (s = −1, −0.7) are left "
          "out of the fit: there the measured sinkage is 32–50 mm (0.5–0.8 r) and the drawbar pull "
          "−24…−39 N (up to 2 W), the wheel bulldozes a wedge of sand ahead of it, which no rim-stress "
          "model here represents; they are shown as predictions. The same soil is given to "
          "`elastoplastic` (dynamic test bed, carriage 0.05 m/s, no refit). `coulomb` gets μ = "
          "DP/W of the s = 0.9 row (its saturated traction). `visco_elastic` (tangential springs: "
          "under a constant slip velocity the force grows without bound, there is no steady state) and "
          "`ideal_rolling` (no slip by construction) cannot run a prescribed-slip test and are not shown.",
          "", "| wheel | k_φ [N/m³] | φ [°] | K [mm] | coulomb μ | DP RMS in fit range: bekker / elastoplastic / coulomb [N] | sinkage offset (measured − bekker) [mm] |",
          "|---|---|---|---|---|---|---|"]
    for wheel in ("smooth", "grouser"):
        f, t = cm[wheel]["fit"], cm[wheel]["trends"]
        L.append(f"| {wheel} | {f['k_phi']:.3g} | {f['phi_deg']:.1f} | {f['K_m'] * 1e3:.2f} | {f['coulomb_mu']:.3f} | "
                 f"{t['bekker']['dp_rms_fit_N']:.2f} / {t['elastoplastic']['dp_rms_fit_N']:.2f} / "
                 f"{t['coulomb']['dp_rms_fit_N']:.2f} | {f['sinkage_offset_mm']:.1f} |")
    L += ["", "**Trends** (sinkage changes from the s ≈ 0 row; saturation = (DP(0.9) − DP(0.5)) / (DP(0.5) − DP(0)), "
          "small = saturated):", "",
          "| wheel | source | Δz s=0→−0.5 [mm] | Δz s=0→0.9 [mm] | slip of least sinkage | DP saturation | DP locked wheel [N] |",
          "|---|---|---|---|---|---|---|"]
    for wheel in ("smooth", "grouser"):
        for src, t in cm[wheel]["trends"].items():
            L.append(f"| {wheel} | {src} | {t['dz_skid_mm']:+.1f} | {t['dz_drive_mm']:+.1f} | "
                     f"{t['slip_of_min_sinkage']:+.2f} | {_f(t['dp_saturation'], '.2f')} | {t['dp_at_locked_N']:.1f} |")
    for wheel in ("smooth", "grouser"):
        L += ["", f"{wheel} wheel, β = 0 (measured ± trial std; models with the fitted soil):", "",
              "| slip | W [N] | DP measured | bekker | elastoplastic | coulomb | sinkage measured [mm] | bekker | elastoplastic | coulomb |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for x in cm[wheel]["beta0"]:
            L.append(f"| {x['slip']:+.3f} | {x['W_N']:.1f} | {x['dp_meas_N']:+.2f} ± {x['dp_std_N']:.2f} | "
                     f"{x['dp_bekker_N']:+.2f} | {_f(x['dp_elastoplastic_N'], '+.2f')} | {_f(x['dp_coulomb_N'], '+.2f')} | "
                     f"{x['z_meas_mm']:.1f} ± {x['z_std_mm']:.1f} | {x['z_bekker_mm']:.1f} | "
                     f"{_f(x['z_elastoplastic_mm'], '.1f')} | {_f(x['z_coulomb_mm'], '.2f')} |")
        L += ["", f"{wheel} wheel, lateral force against slip angle (bekker steady state with lateral shear and "
                  "side-wall bulldozing, the row's slip converted to the wheel's heading; β = 90° left out: "
                  "the wheel then has no rolling direction in Wong–Reece's kinematics):", "",
              "| β [°] | V_ry nominal [mm/s] | slip (data) | slip (wheel heading) | F_lat measured [N] | bekker [N] |",
              "|---|---|---|---|---|---|"]
        for x in cm[wheel]["lateral"]:
            L.append(f"| {x['beta_deg']:g} | {x['Vry_nom_mm_s']:g} | {x['slip_data']:+.2f} | {x['slip_wheel']:+.2f} | "
                     f"{x['Flat_meas_N']:.1f} | {x['Flat_bekker_N']:.1f} |")
        L += ["", f"![CMU {wheel}](cmu_{wheel}.png)"]
    L += [""] + list(heldout_lines)
    L += ["", "## Sources", ""] + [f"- {k}: {v}" for k, v in SOURCES.items()]
    L.append("")
    return "\n".join(L)


def _headline(res: dict[str, Any]) -> list[str]:
    b = res["bekker"]["rows"]
    gap = [x["z_wr_m"] / x["z0_m"] - 1 for x in b]
    dz = max(abs(x["z_dyn_m"] / x["z_wr_m"] - 1) for x in b)
    sd = res["seed000"]["rows"]
    ez = [x["z_elastoplastic_m"] / x["z_wr_m"] - 1 for x in sd if x["ok_elastoplastic"]]
    edp = max(abs(x["dp_elastoplastic_N"] - x["dp_wr_N"]) for x in sd if x["ok_elastoplastic"])
    cm = res["cmu"]
    ish = res["ishigami"]
    lines = [
        f"- Bekker's closed-form sinkage z0 vs the Wong–Reece steady-state solver: the solver sinks "
        f"{min(gap) * 100:.0f}–{max(gap) * 100:.0f} % deeper on the eight presets (the known peak-shift gap; "
        "bound 10–35 %); with Bekker's own stress model in the solver the two agree to the "
        "circle-vs-parabola term. The dynamic test bed reproduces the solver's sinkage within "
        f"{dz * 100:.2f} %.",
        f"- Seed 000 soil (D 0.30 m, W 164.8 N): `elastoplastic` (dynamic) vs Wong–Reece: sinkage "
        f"{min(ez) * 100:+.1f}…{max(ez) * 100:+.1f} %, drawbar pull within {edp:.2f} N over s = 0–0.6.",
        f"- Ishigami 2007 wheel on Toyoura sand: side force at s = 0.3 rises from 0 to "
        f"{ish['lateral']['0.3']['fixed_K'][-1]:.1f} N at β = 45° and falls with slip, the published "
        "trends; the dynamic rig with a yawed wheel matches the solver to "
        f"{max(abs(d['F_l_dyn_N'] - d['F_l_ss_N']) for d in ish['dyn'] if d['law'] == 'bekker'):.3f} N.",
        "- Wong & Reece 1967 conditions: model-only (no public measured values).",
    ]
    for wheel in ("smooth", "grouser"):
        f, t = cm[wheel]["fit"], cm[wheel]["trends"]
        lines.append(
            f"- CMU {wheel} wheel, fitted k_φ = {f['k_phi']:.3g}, φ = {f['phi_deg']:.1f}°, K = {f['K_m'] * 1e3:.1f} mm: "
            f"bekker drawbar pull RMS {t['bekker']['dp_rms_fit_N']:.2f} N over −0.5 ≤ s ≤ 0.9 and saturating "
            f"({t['bekker']['dp_saturation']:.2f} vs measured {t['measured']['dp_saturation']:.2f}); sinkage rises "
            f"on the driving side ({t['bekker']['dz_drive_mm']:+.1f} mm vs measured {t['measured']['dz_drive_mm']:+.1f} mm) "
            f"but not on the skid side ({t['bekker']['dz_skid_mm']:+.1f} vs {t['measured']['dz_skid_mm']:+.1f} mm); "
            f"the locked wheel pulls {t['bekker']['dp_at_locked_N']:.0f} N vs measured {t['measured']['dp_at_locked_N']:.0f} N "
            "(bulldozing, not modelled).")
    if "heldout" in res:
        ho = res["heldout"]
        tg = [t for d in ho["datasets"] for t in d["targets"]]
        lug = [lg for lg in ho["lugged"] if lg["target"]]
        parts = []
        for d in ho["datasets"]:
            h = d["final"]["held"]
            parts.append(f"{d['key']} ({d['split']}): DP RMS {h['drawbar_pull_N']['rms_rel'] * 100:.0f} % of W, "
                         f"sinkage RMS {h['sinkage_m']['rms'] * 1e3:.1f} mm ({h['sinkage_m']['ratio']:.2f}× the "
                         "training-mean baseline's)")
        lines.append(f"- Held-out (section 6): {sum(t['passed'] for t in tg) + sum(bool(lg['passed']) for lg in lug)} "
                     f"of {len(tg) + len(lug)} of issue 15's targets met; " + "; ".join(parts) + ".")
    return lines


# ======================================================================================= main
def run(out_dir: str = HERE, jobs: int = 2, log: Callable[[str], None] = print,
        reuse: str | None = None) -> dict[str, Any]:
    """Run everything and write the report into ``out_dir``; ``reuse``: a ``results.json`` whose
    dynamic runs are taken instead of simulating again (re-render the report only)."""
    t0 = time.perf_counter()
    os.makedirs(out_dir, exist_ok=True)
    rows = cmu_rows()
    log("validation: fitting the CMU soils")
    fits = {w: cmu_fit(rows, w) for w in ("smooth", "grouser")}
    all_jobs = bekker_jobs() + wr_jobs() + seed_jobs() + ish_jobs() + cmu_jobs(rows, fits)
    all_jobs.sort(key=lambda j: 0 if j["law"] == "elastoplastic" else 1)   # long jobs first
    reused_meta: dict[str, Any] = {}
    if reuse:
        with open(reuse, encoding="utf-8") as fh:
            old = json.load(fh)
        dyn, reused_meta = old["dynamic"], old.get("meta") or {}
        missing = [j["key"] for j in all_jobs if j["key"] not in dyn]
        if missing:
            raise SystemExit(f"validation: {reuse}: no dynamic run for {missing[0]} (and {len(missing) - 1} more)")
        log(f"validation: reusing {len(all_jobs)} dynamic runs from {reuse}")
    else:
        log(f"validation: {len(all_jobs)} dynamic test-bed runs on {jobs} process(es)")
        dyn = run_jobs(all_jobs, jobs)
        with open(os.path.join(out_dir, "results.json"), "w", encoding="utf-8") as fh:
            json.dump({"dynamic": dyn}, fh, default=json_default)   # replaced below; --reuse-dynamic
    from rover_sim.trace import versions as _versions

    versions = _versions()
    res: dict[str, Any] = {
        "bekker": bekker_case(dyn), "wong_reece": wr_case(dyn), "seed000": seed_case(dyn),
        "ishigami": ish_case(dyn), "cmu": cmu_case(rows, fits, dyn),
        "dynamic_failures": [d for d in dyn.values() if not d["ok"]],
        "dynamic": dyn,
    }
    res["checks"] = checks(res)
    if HERE not in sys.path:
        sys.path.insert(0, HERE)
    import heldout

    log("validation: held-out fits (validation/heldout.py)")
    res["heldout"] = heldout.run(log)
    res["meta"] = {"date": _dt.date.today().isoformat(), "versions": versions, "jobs": jobs,
                   "runtime_s": time.perf_counter() - t0, "command": COMMAND, "n_dynamic_runs": len(all_jobs),
                   "dynamic_wall_s": float(sum(d.get("wall_s", 0.0) for d in dyn.values()))}
    if reuse:  # the report is re-rendered: keep the timing of the run that simulated
        res["meta"].update(reused_from=reuse, runtime_s=reused_meta.get("runtime_s", math.nan),
                           jobs=reused_meta.get("jobs", jobs))
    pngs = plots(res, out_dir)
    held_pngs = heldout.plots(res["heldout"], out_dir)
    text = report(res, pngs, heldout.markdown(res["heldout"], held_pngs))
    from rover_sim.trace import atomic_write

    def _w(content):
        def w(tmp):
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(content)
        return w

    atomic_write(os.path.join(out_dir, "REPORT.md"), _w(text), suffix=".md")
    atomic_write(os.path.join(out_dir, "results.json"),
                 _w(json.dumps(res, indent=1, default=json_default) + "\n"), suffix=".json")
    failed = [c["name"] for c in res["checks"] if not c["passed"]]
    log(f"validation: {len(res['checks']) - len(failed)} of {len(res['checks'])} checks pass; "
        f"report -> {os.path.join(out_dir, 'REPORT.md')} ({res['meta']['runtime_s']:.0f} s)")
    for f in failed:
        log(f"validation: FAILED: {f}")
    return res


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=HERE, help="output directory (default: validation/)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="processes for the dynamic runs (default: %(default)s)")
    ap.add_argument("--reuse-dynamic", metavar="RESULTS.json",
                    help="take the dynamic test-bed runs from an earlier results.json (report only)")
    a = ap.parse_args(argv)
    res = run(a.out, max(1, a.jobs), reuse=a.reuse_dynamic)
    return 0 if all(c["passed"] for c in res["checks"]) else 1


if __name__ == "__main__":
    sys.exit(main())
