#!/usr/bin/env python3
r"""Held-out validation of the ``bekker`` law on measured single-wheel data (issue 15, item 4).

    python validation/heldout.py [--out DIR]        # alone: writes HELDOUT.md, heldout.json, PNGs
    (run_validation.py includes it as section 6 of REPORT.md)

Per dataset (``validation/data/``, converted by ``convert_data.py``): a *declared* training split,
a fit of the soil on the training rows only (:func:`rover_sim.fit.fit`, multi-start), then the
errors on the unseen rows beside the training-mean baseline (every unseen row predicted by the
mean of the training rows), measured-vs-predicted plots, and an ablation: the same split refitted
with each model feature of the law switched on alone, and all together, so that the table says
what each feature buys on unseen rows.  A feature the installed law does not have (its switch is
not a keyword of ``contact_laws.bekker.steady_state``, or its parameter not a field of ``Soil``)
is listed as "not available".

Datasets and targets (issue 15, "What it must show"):

- CMU K10-mini smooth and grouser wheels: fit on β = 0, predict β = 15–75°.  Targets on the
  unseen rows: drawbar-pull RMS ≤ 15 % of the load (RMS of DP error / W), sinkage RMS and lateral
  force RMS each ≤ ½ of the training-mean baseline's; fitted φ in 25–40° (the sand's angle of
  repose is 29°), K in 1–50 mm, and no parameter at a bound.
- Ding et al. 2011 smooth wheel: fit on s ≤ 0.2, predict s = 0.3–0.6.  Targets: DP RMS ≤ 8 % of
  the load, sinkage RMS ≤ 3 mm, torque RMS ≤ 0.3 N·m.
- Lugged wheels (Ding 2011 10 mm lugs; Wang & Han 2016 10 mm grousers): the soil fitted on the
  smooth wheel of the same study (all its rows), the lugged wheel predicted with its grouser
  height and count; target: drawbar pull at s = 0.1 and 0.2 within 30 % of the measured.  Hurrell
  2025 (no smooth wheel in the study) is predicted from the catalogue soil and reported only.

Residual scales (``rover_sim.fit`` module docstring: σ = a_q × load, load·radius or radius) are
the data's stated accuracy: CMU DP 0.02 W (the trial scatter, ≈ 0.4 N), sinkage 0.035 r (≈ 2 mm,
the datum caveat of the data README), lateral force 0.05 W (≈ 1 N, no std published); digitised
sets 3 % of each quantity's full scale (the digitised README: "a few per cent of full scale"):
Ding DP 0.75 N, sinkage 0.8 mm, torque 0.22 N·m.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from typing import Any, Callable

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from contact_laws.soil import Soil, get_soil, load_soil_file, soil_to_mapping  # noqa: E402
from rover_sim import fit as F  # noqa: E402
from rover_sim.conditions import (Conditions, predict, read_conditions,  # noqa: E402
                                  solver_accepts)

DATA = os.path.join(HERE, "data")
STARTS, SEED = 6, 0            # multi-start fits (rover_sim.fit.fit), seeded: deterministic

# features of the law: (label, solver keyword switches, soil parameters it adds to the fit)
FEATURES = (
    ("side-wall bulldozing (Ishigami 2007)", {"bulldozing": True}, ()),
    ("slip–sinkage exponents n1 drive, n2 skid (Ding 2011)", {}, ("n1", "n2")),
    ("skid shear reversal (Wong & Reece 1967 II)", {"skid_reversal": True}, ()),
    ("front bulldozing", {"front_bulldozing": True}, ()),
    ("combined slip (Ishigami 2007)", {"combined_slip": True}, ()),
    ("slip-angle sinkage n_β", {}, ("n_beta",)),
    ("grousers (height, count)", {"grousers": True}, ()),
)

CMU_START = dict(n=1.0, k_c=0.0, k_phi=2e6, cohesion=0.0, friction_angle=math.radians(29.0),
                 K=0.01, density=1330.0)
CMU_SCALES = {"drawbar_pull_N": 0.02, "sinkage_m": 0.035, "lateral_force_N": 0.05}
DING_SCALES = {"drawbar_pull_N": 0.0094, "sinkage_m": 0.0052, "torque_Nm": 0.0175}
PLAUSIBLE = {"phi": (25.0, 40.0), "K": (1e-3, 0.05)}


def _cmu_soil() -> Soil:
    return dataclasses.replace(get_soil("dry_sand"), name="cmu_start",
                               source="start values: the CMU sand's density and angle of repose "
                                      "(../shared/data/README.md), n = 1, c = 0", **CMU_START)


def _deg(c: Conditions) -> np.ndarray:
    return np.round(np.degrees(c.slip_angle), 6)


DATASETS = (
    dict(key="cmu_smooth", file="cmu_smooth.csv", soil=_cmu_soil, fit=("k_phi", "phi", "K", "sinkage_offset"),
         scales=CMU_SCALES, split="fit on β = 0, predict β = 15–75°",
         train=lambda c: _deg(c) == 0.0, test=lambda c: (_deg(c) >= 15.0) & (_deg(c) <= 75.0),
         targets=("dp_rel", 0.15), kind="cmu"),
    dict(key="cmu_grouser", file="cmu_grouser.csv", soil=_cmu_soil, fit=("k_phi", "phi", "K", "sinkage_offset"),
         scales=CMU_SCALES, split="fit on β = 0, predict β = 15–75°",
         train=lambda c: _deg(c) == 0.0, test=lambda c: (_deg(c) >= 15.0) & (_deg(c) <= 75.0),
         targets=("dp_rel", 0.15), kind="cmu"),
    dict(key="ding2011_smooth", file="ding2011_smooth.csv",
         soil=lambda: load_soil_file(os.path.join(DATA, "soils", "ding2011.toml")),
         fit=("k_phi", "phi", "K"), drop=("phi",), scales=DING_SCALES,
         split="fit on s ≤ 0.2, predict s = 0.3–0.6",
         train=lambda c: c.slip <= 0.2 + 1e-9, test=lambda c: c.slip >= 0.3 - 1e-9,
         targets=("dp_rel", 0.08), kind="ding"),
)

LUGGED = (
    dict(key="ding2011_lug10", file="ding2011_lug10.csv", smooth="ding2011_smooth.csv",
         soil=lambda: load_soil_file(os.path.join(DATA, "soils", "ding2011.toml")),
         fit=("k_phi", "phi", "K"), scales=DING_SCALES, slips=(0.1, 0.2), target=True),
    dict(key="wang_han_2016_lug10", file="wang_han_2016_lug10.csv", smooth="wang_han_2016_smooth.csv",
         soil=lambda: load_soil_file(os.path.join(DATA, "soils", "kls1.toml")),
         fit=("k_phi", "phi", "K"), scales={"drawbar_pull_N": 0.011, "sinkage_m": 0.0048,
                                            "torque_Nm": 0.0065},
         slips=(0.1, 0.2), target=True),
    dict(key="hurrell2025_rashid1", file="hurrell2025_rashid1.csv", smooth=None,
         soil=lambda: load_soil_file(os.path.join(DATA, "soils", "hurrell2025_fjs1.toml")),
         fit=(), scales={}, slips=(0.1, 0.2), target=False),
)


# ------------------------------------------------------------------------------ features
def available(feature) -> bool:
    label, switches, params = feature
    for k in switches:
        if k == "grousers":
            if not (solver_accepts("grouser_height") and solver_accepts("grouser_count")):
                return False
        elif not solver_accepts(k):
            return False
    fields = {f.name for f in dataclasses.fields(Soil)}
    return all(p in fields for p in params)


def _options(features) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for _, switches, _ in features:
        out.update({k: v for k, v in switches.items() if k != "grousers"})
    return out


def _fit_names(base, features, train: Conditions, drop=()) -> tuple[list[str], list[str]]:
    """The parameters to fit and notes on those held at their start value: a feature parameter
    the training rows cannot inform (n1 without driving rows, n2 without skid rows, n_β without
    yawed rows), and base parameters dropped in ``drop`` order to keep fewer parameters than
    measured training values (``rover-sim fit`` refuses a fit without)."""
    names, notes = list(base), []
    why = {"n1": (lambda: np.any(train.slip > 0.05), "no driving rows"),
           "n2": (lambda: np.any(train.slip < -0.05), "no skid rows"),
           "n_beta": (lambda: np.any(train.slip_angle != 0.0), "no yawed rows")}
    for _, _, params in features:
        for p in params:
            if p in why and not why[p][0]():
                notes.append(f"{p} held at its start value ({why[p][1]} to learn it from)")
                continue
            names.append(p)
    for p in drop:
        if len(names) < train.n_values:
            break
        if p in names:
            names.remove(p)
            notes.append(f"{p} held at the published value (no fewer parameters than "
                         "measured training values)")
    return names, notes


def _smooth(c: Conditions, grousers: bool) -> Conditions:
    """The rows with grousers zeroed unless the grouser feature is on (a model without grousers
    predicts the wheel as smooth, and says so in the table)."""
    if grousers:
        return c
    z = np.zeros(len(c))
    return dataclasses.replace(c, grouser_height=z, grouser_count=z)


# ---------------------------------------------------------------------------------- cases
def _fit(train: Conditions, soil: Soil, names, scales, options):
    specs = F.parse_params(",".join(names), soil)
    return F.fit(train, soil, specs, options, "scale", scales, starts=STARTS, seed=SEED)


def _summary(res, train: Conditions, test: Conditions) -> dict[str, Any]:
    held = F.heldout_errors(res, train, test)
    pred = held.pop("_pred")
    return dict(values=res.values, sigma=res.sigma, at_bound=res.at_bound, s2=res.s2,
                n_unfit=res.n_unfit, nfev=res.nfev, seconds=res.seconds, held=held,
                options={k: v for k, v in res.options.items() if k != "rtol"},
                train_rms=res.rms, test_pred={k: v.tolist() for k, v in pred.items()},
                train_pred={k: np.asarray(v).tolist() for k, v in res.predictions.items()},
                soil=soil_to_mapping(res.soil), warnings=list(res.warnings),
                datum_dominates=res.datum_dominates)


def run_dataset(ds: dict, log: Callable[[str], None] = print) -> dict[str, Any]:
    cond = read_conditions(os.path.join(DATA, ds["file"]))
    train_mask, test_mask = ds["train"](cond), ds["test"](cond)
    soil = ds["soil"]()
    out: dict[str, Any] = dict(key=ds["key"], file=ds["file"], sha256=cond.sha256, split=ds["split"],
                               n_train=int(train_mask.sum()), n_test=int(test_mask.sum()),
                               train_ids=[i for i, m in zip(cond.ids, train_mask) if m],
                               test_ids=[i for i, m in zip(cond.ids, test_mask) if m],
                               scales=ds["scales"], start=soil_to_mapping(soil), ablation=[])
    has_grousers = bool(np.any((cond.grouser_height > 0.0) & (cond.grouser_count > 0)))
    feats = [f for f in FEATURES if available(f) and (has_grousers or "grousers" not in f[1])]
    out["not_applicable"] = [] if has_grousers else [
        "grousers: " + ("the grouser count is not published for this wheel" if np.any(cond.grouser_height > 0)
                        else "a smooth wheel")]
    configs = [("today's law (no new feature)", [])] + [(f"+ {f[0]}", [f]) for f in feats]
    if len(feats) > 1:
        configs.append(("all available features", feats))
    for label, fs in configs:
        grousers = any("grousers" in f[1] for f in fs)
        train = _smooth(cond.subset(train_mask), grousers)
        test = _smooth(cond.subset(test_mask), grousers)
        t0 = time.perf_counter()
        names, notes = _fit_names(ds["fit"], fs, train, ds.get("drop", ()))
        res = _fit(train, soil, names, ds["scales"], _options(fs))
        row = dict(label=label, features=[f[0] for f in fs], notes=notes, **_summary(res, train, test))
        out["ablation"].append(row)
        log(f"heldout: {ds['key']}: {label}: {time.perf_counter() - t0:.1f} s")
    out["unavailable"] = [f[0] for f in FEATURES if not available(f)]
    out["final"] = out["ablation"][-1]
    if ds["kind"] == "cmu":
        # sensitivity, not a model: the lab's own slip, 1 − V/V_ry with V the whole carriage speed,
        # given to the law as if it were the slip along the heading (DESIGN §3 is what the law uses)
        fs = [f for f in feats if f[0] in out["final"]["features"]]
        alt = dataclasses.replace(cond, slip=_file_slip(ds["file"]))
        train = _smooth(alt.subset(train_mask), any("grousers" in f[1] for f in fs))
        test = _smooth(alt.subset(test_mask), any("grousers" in f[1] for f in fs))
        names, notes = _fit_names(ds["fit"], fs, train, ds.get("drop", ()))
        res = _fit(train, soil, names, ds["scales"], _options(fs))
        out["sensitivity"] = [dict(label=f"{out['final']['label']}, slip = 1 − V/V_ry with the whole "
                                         "carriage speed V (the lab's convention, not DESIGN §3)",
                                   features=[f[0] for f in fs], notes=notes, **_summary(res, train, test))]
    out["targets"] = targets(ds, out["final"])
    return out


def _file_slip(name: str) -> np.ndarray:
    import csv

    with open(os.path.join(DATA, name), newline="", encoding="utf-8") as fh:
        return np.array([float(r["slip_file"]) for r in csv.DictReader(fh)])


def targets(ds: dict, fin: dict) -> list[dict[str, Any]]:
    """The issue's targets on the final model (all available features)."""
    h = fin["held"]
    T: list[dict[str, Any]] = []

    def add(name, value, ok, bound):
        T.append(dict(name=name, value=value, passed=bool(ok), bound=bound))

    if ds["kind"] == "cmu":
        dp = h["drawbar_pull_N"]["rms_rel"]
        add("drawbar pull RMS / load", dp, dp <= 0.15, "≤ 0.15")
        for q in ("sinkage_m", "lateral_force_N"):
            add(f"{q} RMS / training-mean baseline RMS", h[q]["ratio"], h[q]["ratio"] <= 0.5, "≤ 0.5")
        for p, (lo, hi) in PLAUSIBLE.items():
            v = fin["values"][p]
            add(f"fitted {p} plausible", v, lo <= v <= hi, f"in [{lo:g}, {hi:g}]")
        add("no fitted parameter at a bound", ", ".join(fin["at_bound"]) or "none",
            not fin["at_bound"], "none")
    else:
        dp = h["drawbar_pull_N"]["rms_rel"]
        add("drawbar pull RMS / load", dp, dp <= 0.08, "≤ 0.08")
        z = h["sinkage_m"]["rms"] * 1e3
        add("sinkage RMS [mm]", z, z <= 3.0, "≤ 3 mm")
        t = h["torque_Nm"]["rms"]
        add("torque RMS [N·m]", t, t <= 0.3, "≤ 0.3 N·m")
        add("no fitted parameter at a bound", ", ".join(fin["at_bound"]) or "none",
            not fin["at_bound"], "none")
    return T


def run_lugged(lg: dict, log: Callable[[str], None] = print) -> dict[str, Any]:
    cond = read_conditions(os.path.join(DATA, lg["file"]))
    soil = lg["soil"]()
    grousers = all(available(f) for f in FEATURES if "grousers" in f[1])
    feats = [f for f in FEATURES if available(f) and f[2] == ()]     # switches only, no refit here
    opts = _options(feats)
    fit_info, smooth = None, None
    if lg["smooth"]:
        smooth = read_conditions(os.path.join(DATA, lg["smooth"]))
        names, _ = _fit_names(lg["fit"], [f for f in FEATURES if available(f)], smooth)
        res = _fit(smooth, soil, names, lg["scales"], opts)
        soil, opts = res.soil, {k: v for k, v in res.options.items() if k != "rtol"}
        fit_info = dict(values=res.values, sigma=res.sigma, at_bound=res.at_bound, names=names)
    rows = np.isin(np.round(cond.slip, 6), lg["slips"])
    sub = _smooth(cond.subset(rows), grousers)
    p_lug = predict(sub, soil, opts)
    p_smooth = predict(_smooth(sub, False), soil, opts)
    meas = sub.measured["drawbar_pull_N"]
    rel = (p_lug["drawbar_pull_N"] - meas) / meas
    # the smooth wheel's measured DP at the same slips (None where that study has no such row):
    # lugged − smooth splits the error into the soil's part and the grouser model's part
    meas_smooth = [None] * len(sub.ids)
    if smooth is not None:
        s_slip = np.round(smooth.slip, 6)
        for i, si in enumerate(np.round(sub.slip, 6)):
            k = np.flatnonzero(s_slip == si)
            if k.size:
                meas_smooth[i] = float(np.mean(smooth.measured["drawbar_pull_N"][k]))
    log(f"heldout: {lg['key']}: lugged DP {p_lug['drawbar_pull_N']} vs {meas}")
    return dict(key=lg["key"], file=lg["file"], smooth_file=lg["smooth"], grousers_modelled=grousers,
                fit=fit_info, slips=list(lg["slips"]), ids=list(sub.ids), measured_dp=meas.tolist(),
                predicted_dp=p_lug["drawbar_pull_N"].tolist(), smooth_dp=p_smooth["drawbar_pull_N"].tolist(),
                measured_smooth_dp=meas_smooth,
                rel_error=rel.tolist(), target=lg["target"], options=opts,
                passed=bool(np.all(np.abs(rel) <= 0.30)) if lg["target"] else None)


def run(log: Callable[[str], None] = print) -> dict[str, Any]:
    t0 = time.perf_counter()
    res = {"datasets": [run_dataset(d, log) for d in DATASETS],
           "lugged": [run_lugged(lg, log) for lg in LUGGED]}
    res["runtime_s"] = time.perf_counter() - t0
    return res


# ---------------------------------------------------------------------------------- output
def plots(res: dict[str, Any], out_dir: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    units = {"drawbar_pull_N": ("drawbar pull", "N", 1.0), "sinkage_m": ("sinkage", "mm", 1e3),
             "torque_Nm": ("torque", "N·m", 1.0), "lateral_force_N": ("lateral force F_l", "N", 1.0)}
    for d in res["datasets"]:
        cond = read_conditions(os.path.join(DATA, d["file"]))
        idx = {i: k for k, i in enumerate(cond.ids)}
        tr = [idx[i] for i in d["train_ids"]]
        te = [idx[i] for i in d["test_ids"]]
        first, fin = d["ablation"][0], d["final"]
        qs = [q for q in units if q in fin["held"]]
        fig, axes = plt.subplots(1, len(qs), figsize=(4.3 * len(qs), 4.1), constrained_layout=True,
                                 squeeze=False)
        for ax, q in zip(axes[0], qs):
            label, unit, k = units[q]
            m_tr, m_te = cond.measured[q][tr] * k, cond.measured[q][te] * k
            ax.plot(m_tr, np.array(fin["train_pred"][q]) * k, "o", ms=4, color="C0", label="training rows")
            ax.plot(m_te, np.array(fin["test_pred"][q]) * k, "s", ms=4, color="C3",
                    label=f"held out: {fin['label'][:28]}")
            if first is not fin:
                ax.plot(m_te, np.array(first["test_pred"][q]) * k, "x", ms=4, color="0.5",
                        label="held out: today's law")
            allv = np.concatenate([m_tr, m_te])
            allv = allv[np.isfinite(allv)]
            if allv.size:
                lo, hi = allv.min(), allv.max()
                pad = 0.05 * (hi - lo + 1e-12)
                ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k-", lw=0.8)
            ax.set_xlabel(f"measured {label} [{unit}]")
            ax.set_ylabel(f"predicted {label} [{unit}]")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(f"{d['key']}: {d['split']}")
        name = f"heldout_{d['key']}.png"
        fig.savefig(os.path.join(out_dir, name), dpi=100)
        plt.close(fig)
        names.append(name)
    return names


def _f(x: Any, fmt: str = ".3g") -> str:
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return format(x, fmt)


def markdown(res: dict[str, Any], pngs: list[str], level: int = 2, number: str = "6") -> list[str]:
    """The held-out section (a list of lines) for REPORT.md or HELDOUT.md."""
    h = "#" * level
    n_t = sum(len(d["targets"]) for d in res["datasets"]) + sum(1 for lg in res["lugged"] if lg["target"])
    n_ok = sum(t["passed"] for d in res["datasets"] for t in d["targets"]) + \
        sum(1 for lg in res["lugged"] if lg["target"] and lg["passed"])
    L = [f"{h} {number}. Held-out validation: fitted on one part of the data, judged on the rest", "",
         "`validation/heldout.py` (module docstring: splits, residual scales, targets). Each fit uses "
         "the training rows only (`rover_sim.fit`, bounded weighted least squares, "
         f"{STARTS} seeded starts); the errors below are on rows the fit never saw, beside the "
         "training-mean baseline (every unseen row predicted by the mean of the training rows). "
         "Data: `validation/data/` (converted by `validation/convert_data.py`; column provenance in "
         "`validation/data/README.md`).", "",
         f"**Targets of issue 15 met: {n_ok} of {n_t}** (a target not met is reported with the "
         "measured figure, not relaxed).", ""]
    unavailable = res["datasets"][0]["unavailable"] if res["datasets"] else []
    if unavailable:
        L += ["Features not available in the installed `bekker` law (no solver switch or soil "
              "field of that name), so not in the ablation: " + "; ".join(unavailable) + ".", ""]
    for d in res["datasets"]:
        fin = d["final"]
        L += [f"{h}# {d['key']}: {d['split']}", ""]
        if d.get("not_applicable") and not any("grousers" in u for u in unavailable):
            L += ["Not applicable here: " + "; ".join(d["not_applicable"]) + ".", ""]
        L += [
              f"`validation/data/{d['file']}` (sha256 `{d['sha256'][:16]}…`): {d['n_train']} training "
              f"rows, {d['n_test']} held-out rows. Residual scales a_q: " +
              ", ".join(f"{q} {v:g}" for q, v in d["scales"].items()) + ".", "",
              "Fitted (final model: " + fin["label"] + "): " + ", ".join(
                  f"{k} = {_f(v, '.4g')} ± {_f(fin['sigma'][k], '.2g')}" for k, v in fin["values"].items())
              + (f"; **at a bound: {', '.join(fin['at_bound'])}**" if fin["at_bound"] else "; none at a bound")
              + f"; s² = {_f(fin['s2'])}.", ""]
        for w in fin["warnings"]:
            L += [f"Fit warning (`rover-sim fit`): {w}.", ""]
        L += ["| target | measured | bound | |", "|---|---|---|---|"]
        for t in d["targets"]:
            L.append(f"| {t['name']} | {_f(t['value'])} | {t['bound']} | {'met' if t['passed'] else '**not met**'} |")
        qs = [q for q in ("drawbar_pull_N", "sinkage_m", "torque_Nm", "lateral_force_N") if q in fin["held"]]
        L += ["", "Ablation (each row refitted on the training rows; held-out RMS, and in brackets "
              "the ratio to the training-mean baseline):", "",
              "| model | fitted | " + " | ".join(f"{q} RMS" for q in qs) + " | DP RMS / W |",
              "|---|---|" + "---|" * len(qs) + "---|"]
        for row in d["ablation"] + d.get("sensitivity", []):
            cells = []
            for q in qs:
                hq = row["held"][q]
                k, unit = (1e3, " mm") if q == "sinkage_m" else (1.0, "")
                cells.append(f"{_f(hq['rms'] * k)}{unit} ({_f(hq['ratio'], '.2f')})")
            fitted = ", ".join(f"{k} {_f(v, '.3g')}" for k, v in row["values"].items())
            if row["at_bound"]:
                fitted += " [at bound: " + ", ".join(row["at_bound"]) + "]"
            if row.get("notes"):
                fitted += "; " + "; ".join(row["notes"])
            if row["datum_dominates"]:
                fitted += " [the datum carries the sinkage]"
            L.append(f"| {row['label']} | {fitted} | " + " | ".join(cells) +
                     f" | {_f(row['held']['drawbar_pull_N']['rms_rel'])} |")
        if d.get("sensitivity"):
            L += ["", "The last row is a sensitivity check, not a model: the data's own slip column "
                  "(the lab defines slip with the whole carriage speed V, not its component along "
                  "the wheel's heading) given to the law as the heading slip. The law itself uses "
                  "DESIGN §3's heading slip, which the converted file carries."]
        base = d["ablation"][0]["held"]
        L += ["", "Training-mean baseline RMS: " + ", ".join(
            f"{q} {_f(base[q]['baseline_rms'] * (1e3 if q == 'sinkage_m' else 1.0))}"
            + (" mm" if q == "sinkage_m" else "") for q in qs) + "."]
        png = f"heldout_{d['key']}.png"
        if png in pngs:
            L += ["", f"![{d['key']} held out]({png})"]
        L.append("")
    L += [f"{h}# Lugged wheels: drawbar pull at low slip", "",
          "The soil fitted on the smooth wheel of the same study (all its rows, the final model's "
          "features), then the lugged wheel predicted with its grouser height and count"
          + ("" if all(lg["grousers_modelled"] for lg in res["lugged"]) else
             " — **the installed law has no grouser model, so the lugged wheel is predicted as the "
             "smooth one**") + ". Target: within 30 % of the measured at s = 0.1 and 0.2. The last "
          "columns split the error: the smooth wheel measured at the same slip, and the grousers' gain "
          "(lugged − smooth) as predicted and as measured — the soil fitted on the smooth wheel "
          "carries the rest.", "",
          "| wheel | s | measured DP [N] | predicted DP [N] | as a smooth wheel [N] | error | | "
          "smooth wheel measured [N] | grouser gain predicted / measured [N] |",
          "|---|---|---|---|---|---|---|---|---|"]
    for lg in res["lugged"]:
        for i, s in enumerate(lg["slips"]):
            verdict = ("met" if abs(lg["rel_error"][i]) <= 0.3 else "**not met**") if lg["target"] \
                else "reported only (catalogue soil)"
            ms = lg["measured_smooth_dp"][i]
            gain = ("—" if ms is None else
                    f"{_f(lg['predicted_dp'][i] - lg['smooth_dp'][i])} / {_f(lg['measured_dp'][i] - ms)}")
            L.append(f"| {lg['key']} | {s:g} | {_f(lg['measured_dp'][i])} | {_f(lg['predicted_dp'][i])} | "
                     f"{_f(lg['smooth_dp'][i])} | {lg['rel_error'][i] * 100:+.0f} % | {verdict} | "
                     f"{'—' if ms is None else _f(ms)} | {gain} |")
    L += ["", f"Held-out section computed in {res['runtime_s']:.0f} s.", ""]
    return L


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(HERE))
    a = ap.parse_args(argv)
    res = run()
    pngs = plots(res, a.out)
    with open(os.path.join(a.out, "HELDOUT.md"), "w", encoding="utf-8") as fh:
        fh.write("\n".join(["# Held-out validation", ""] + markdown(res, pngs, level=2, number="1")))
    with open(os.path.join(a.out, "heldout.json"), "w", encoding="utf-8") as fh:
        json.dump(res, fh, indent=1, default=_json)
    return 0


def _json(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(type(o))


if __name__ == "__main__":
    sys.exit(main())
