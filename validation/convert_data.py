#!/usr/bin/env python3
r"""Convert the measured single-wheel data in ``../shared/data/`` into conditions CSVs
(:mod:`rover_sim.conditions`; README, "Measured conditions") under ``validation/data/``, and the
published simulant parameters into start soils under ``validation/data/soils/``.

    python validation/convert_data.py [--data ../shared/data] [--out validation/data]

Where each column comes from is written in ``validation/data/README.md`` (this script writes it
too), row by row the same for every file of a source.  The converted files are committed, so the
validation and the tests do not need the shared directory; re-running this script must reproduce
them byte for byte (``tests/test_conditions.py`` checks that when the shared data is present).

CMU (``cmu_3d_terramechanics_singlewheel_summary.csv``).  DP and Flat are taken as forces in the
wheel's frame (t along the heading, l across it): at β = 90° the measured DP grows with the rim
speed, which only a force along the heading does.  So the slip of a row is the wheel's slip ratio
along its heading (DESIGN §3), with v_t = V_x cos β the carriage velocity's component along the
heading and the rim speed V_ry:

    s = (V_ry − v_t) / V_ry   (V_ry ≥ v_t),        s = (V_ry − v_t) / v_t   otherwise

which equals the file's ``slip`` column at β = 0.  Rows at β = 90° (v_t = 0: no slip ratio
defined, and outside the format's (−90°, 90°)) are left out.  The measured Flat is the side
force resisting the slide (positive for β > 0), so ``lateral_force_N = −Flat_N`` in the contact
frame's l.  Sinkage mm → m.
"""
from __future__ import annotations

import argparse
import csv
import io
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.join(os.path.dirname(ROOT), "shared", "data")

# wheel geometry: the lab's own model parameters (robomechanics/3d-terramechanics,
# terramechanics/set_rover_params.m: 'K10_mini_smooth' and 'K10_mini_grouser', r = 0.058 m,
# b = 0.05 m, grouser height h_g = 5 mm); the grouser count is not published (left empty)
CMU_R, CMU_B, CMU_HG = 0.058, 0.05, 0.005

HEAD = ("id", "radius_m", "width_m", "load_N", "slip", "slip_angle_deg", "grouser_height_m",
        "grouser_count", "drawbar_pull_N", "drawbar_pull_N_std", "sinkage_m", "sinkage_m_std",
        "torque_Nm", "lateral_force_N", "slip_file")


def _g(x: float) -> str:
    return "" if x is None else f"{x:.6g}"


def wheel_slip(vx: float, vry: float, beta_deg: float) -> float:
    """Slip ratio along the heading (module docstring)."""
    vt = vx * math.cos(math.radians(beta_deg))
    if vry >= vt:
        return (vry - vt) / vry if vry > 0 else 0.0
    return (vry - vt) / vt


def cmu(data_dir: str) -> dict[str, list[dict]]:
    with open(os.path.join(data_dir, "cmu_3d_terramechanics_singlewheel_summary.csv"), newline="",
              encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out: dict[str, list[dict]] = {"cmu_smooth": [], "cmu_grouser": []}
    for r in rows:
        beta = float(r["beta_deg"])
        if beta >= 90.0:
            continue
        wheel = r["wheel"]
        s = wheel_slip(float(r["Vx_mm_s"]), float(r["Vry_mm_s"]), beta)
        out[f"cmu_{wheel}"].append({
            "id": f"cmu_{wheel}_b{beta:g}_v{float(r['Vry_nom_mm_s']):g}", "radius_m": CMU_R,
            "width_m": CMU_B, "load_N": float(r["W_N"]), "slip": round(s, 6), "slip_angle_deg": beta,
            "grouser_height_m": CMU_HG if wheel == "grouser" else 0.0, "grouser_count": None,
            "drawbar_pull_N": float(r["DP_N"]), "drawbar_pull_N_std": float(r["DP_std_N"]),
            "sinkage_m": float(r["sinkage_mm"]) * 1e-3, "sinkage_m_std": float(r["sinkage_std_mm"]) * 1e-3,
            "torque_Nm": None, "lateral_force_N": -float(r["Flat_N"]), "slip_file": float(r["slip"])})
    return out


_DIGITISED_FILES = {"ding2011": ("ding2011_smooth", "ding2011_lug10"),
                    "wang_han_2016_kls1": ("wang_han_2016_smooth", "wang_han_2016_lug10"),
                    "hurrell2025_rashid1": ("hurrell2025_rashid1", "hurrell2025_rashid1")}


def digitised(data_dir: str) -> dict[str, list[dict]]:
    with open(os.path.join(data_dir, "digitised", "single_wheel_experiments.csv"), newline="",
              encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out: dict[str, list[dict]] = {}
    for r in rows:
        hg = float(r["grouser_height_m"])
        name = _DIGITISED_FILES[r["source"]][1 if hg > 0 else 0]
        num = lambda k: float(r[k]) if r[k].strip() else None  # noqa: E731
        out.setdefault(name, []).append({
            "id": r["case_id"], "radius_m": float(r["wheel_radius_m"]), "width_m": float(r["wheel_width_m"]),
            "load_N": float(r["vertical_load_n"]), "slip": float(r["slip"]), "slip_angle_deg": 0.0,
            "grouser_height_m": hg, "grouser_count": int(r["grouser_count"]),
            "drawbar_pull_N": num("meas_drawbar_pull_n"), "drawbar_pull_N_std": None,
            "sinkage_m": num("meas_sinkage_m"), "sinkage_m_std": None, "torque_Nm": num("meas_torque_nm"),
            "lateral_force_N": None, "slip_file": float(r["slip"])})
    for v in out.values():
        v.sort(key=lambda d: d["slip"])
    return out


# start soils: the published simulant parameters (soil_simulants.csv) in SI; K from the same file's
# notes (Ding: 9.7–13.1 mm, use 0.011 m) or the experiments file's soil_shear_modulus_k_m column
_SOILS = {"ding2011": ("Ding2011_planetary_simulant", 0.011),
          "kls1": ("KLS-1", 0.018), "hurrell2025_fjs1": ("Hurrell2025_FJS1", 0.018)}


def soils(data_dir: str) -> dict[str, str]:
    with open(os.path.join(data_dir, "digitised", "soil_simulants.csv"), newline="",
              encoding="utf-8") as fh:
        rows = {r["simulant"]: r for r in csv.DictReader(fh)}
    out = {}
    for name, (sim, K) in _SOILS.items():
        r = rows[sim]
        k_c = float(r["k_c_kN_per_m_n_plus_1"]) * 1e3
        lines = [f'name = "{name}"',
                 f'source = "{r["citation"]} (via ../shared/data/digitised/soil_simulants.csv)"',
                 f"n = {float(r['n'])!r}",
                 f"k_c = {max(k_c, 0.0)!r}",
                 f"k_phi = {float(r['k_phi_kN_per_m_n_plus_2']) * 1e3!r}",
                 f"cohesion = {float(r['cohesion_kPa']) * 1e3!r}",
                 f"friction_angle_deg = {float(r['friction_angle_deg'])!r}",
                 f"K = {K!r}",
                 f"density = {float(r['density_kg_per_m3'])!r}",
                 'notes = "start values for a fit: n, k_c, k_phi, c, phi, density as published; K as '
                 'in the data files; c1, c2, n1 at the defaults' +
                 (f"; the published k_c = {k_c:g} is negative (a bevameter fit artifact) and set to 0"
                  if k_c < 0 else "") + '"']
        out[name] = "\n".join(lines) + "\n"
    return out


def table(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HEAD)
    for d in rows:
        w.writerow([d["id"]] + [_g(d[k]) if not isinstance(d[k], int) or isinstance(d[k], bool)
                                else str(d[k]) for k in HEAD[1:]])
    return buf.getvalue()


README = """# Converted measured single-wheel data (conditions CSVs)

Written by `python validation/convert_data.py` from `../shared/data/` (read its two READMEs for the
provenance and the caveats of the data); do not edit by hand. Format: README, "Measured
conditions" (`rover_sim/conditions.py`). One file per wheel; `slip_file` is the source's own slip
column (ignored by the tools, kept for checking).

## CMU K10-mini (`cmu_smooth.csv`, `cmu_grouser.csv`; 54 rows each)

From `cmu_3d_terramechanics_singlewheel_summary.csv` (3 trials averaged per row):

| column | from |
|---|---|
| `id` | `cmu_<wheel>_b<beta_deg>_v<Vry_nom_mm_s>` |
| `radius_m`, `width_m` | 0.058 m, 0.05 m: the lab's model parameters (robomechanics/3d-terramechanics `terramechanics/set_rover_params.m`, K10_mini); the data README gives r = 0.058–0.0625 m |
| `load_N` | `W_N` (measured per row) |
| `slip` | slip along the wheel's heading (DESIGN §3) from `Vx_mm_s`, `Vry_mm_s`, `beta_deg`: v_t = V_x cos β; equals `slip` at β = 0 |
| `slip_angle_deg` | `beta_deg`; the β = 90° rows are left out (no slip ratio along the heading) |
| `grouser_height_m` | 0.005 for the grouser wheel (data README; `set_rover_params.m` h_g), 0 smooth |
| `grouser_count` | empty: not published |
| `drawbar_pull_N`, `drawbar_pull_N_std` | `DP_N`, `DP_std_N` (wheel frame: at β = 90° DP grows with the rim speed) |
| `sinkage_m`, `sinkage_m_std` | `sinkage_mm`, `sinkage_std_mm` / 1000; the datum is uncertain (fit `sinkage_offset`) |
| `lateral_force_N` | −`Flat_N` (F_l along l of the contact frame; the measured Flat resists the slide) |

## Digitised published tests (`ding2011_*.csv`, `wang_han_2016_*.csv`, `hurrell2025_rashid1.csv`)

From `digitised/single_wheel_experiments.csv` (approximate read-offs of figures: a few per cent of
full scale in every value; no `_std` columns because none was published):

| column | from |
|---|---|
| `id` | `case_id` |
| `radius_m`, `width_m`, `load_N`, `slip` | `wheel_radius_m`, `wheel_width_m`, `vertical_load_n`, `slip` |
| `slip_angle_deg` | 0 (straight-line tests) |
| `grouser_height_m`, `grouser_count` | `grouser_height_m`, `grouser_count` |
| `drawbar_pull_N`, `sinkage_m`, `torque_Nm` | `meas_drawbar_pull_n`, `meas_sinkage_m`, `meas_torque_nm` (empty where the source has none: Hurrell 2025 gives no torque) |

## Start soils (`soils/*.toml`)

From `digitised/soil_simulants.csv`, converted to SI (kN → N, kPa → Pa): `ding2011` (Ding et al.
2011 Table 2; K = 0.011 m from that file's note, 9.7–13.1 mm), `kls1` (KLS-1; the published
k_c = −44.06 kN/m^(n+1), a bevameter-fit artifact, is set to 0), `hurrell2025_fjs1`. K of the last
two: the experiments file's `soil_shear_modulus_k_m` (0.018 m). These are start values for fits,
not fitted soils.
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=SHARED)
    ap.add_argument("--out", default=os.path.join(HERE, "data"))
    a = ap.parse_args(argv)
    files = {**cmu(a.data), **digitised(a.data)}
    os.makedirs(os.path.join(a.out, "soils"), exist_ok=True)
    for name, rows in files.items():
        with open(os.path.join(a.out, f"{name}.csv"), "w", encoding="utf-8", newline="") as fh:
            fh.write(table(rows))
    for name, text in soils(a.data).items():
        with open(os.path.join(a.out, "soils", f"{name}.toml"), "w", encoding="utf-8") as fh:
            fh.write(text)
    with open(os.path.join(a.out, "README.md"), "w", encoding="utf-8") as fh:
        fh.write(README)
    print(f"convert_data: {len(files)} conditions files, {len(_SOILS)} soils -> {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
