"""Soil parameters for the terramechanics laws: the :class:`Soil` record, presets and soil files.

Pressure–sinkage (Bekker 1956, *Theory of Land Locomotion*; Wong, *Theory of Ground Vehicles*,
4th ed. 2008, §2.2):

    p(z) = (k_c / b + k_phi) · z^n                   p [Pa], z [m], b [m] the smaller plate/wheel side

so ``k_c`` is in N/m^(n+1) and ``k_phi`` in N/m^(n+2).  An optional slip-dependent exponent
``n(s) = n + n1·s`` (Ding et al. 2011, J. Terramechanics 48(1), "Experimental study and analysis
on driving wheels' performance for planetary exploration rovers moving in deformable soil") is
carried as ``n1`` (0 = off) for the driving side; ``n2`` is the skid side, n = n + n2·|s| for
s < 0 (None: −n1, the same line through s = 0), and ``n_beta`` adds n_beta·|sin β| with the slip
angle (issue 15; contact_laws.bekker's module docstring, Features).

Shear strength (Mohr–Coulomb) and Janosi–Hanamoto (1961) shear stress–displacement:

    tau_max = c + sigma · tan(phi),        tau(j) = tau_max · (1 − exp(−j / K))

``K`` [m] is the longitudinal shear deformation modulus, ``K_y`` [m] the lateral one (Ishigami et
al. 2007 use different values; default ``K_y = K``).  Wong–Reece's peak-stress position
``theta_m = (c1 + c2·s)·theta_f`` uses ``c1, c2`` (Wong & Reece 1967; Wong, op. cit. §4.3: c1 ≈ 0.43,
c2 ≈ 0.32 for compact sand, c1 ≈ 0.18 for loose sand).  ``density`` [kg/m³] enters only the
side-wall bulldozing term (soil weight density ``density · g``).

Everything stored in a :class:`Soil` is SI with angles in radians.  Presets are written in the units
of their source tables (kN, kPa, degrees) and converted once here; each names its source and says,
in ``notes``, which values are typical choices rather than measurements (Wong's terrain table has no
Janosi K: we use ≈ 1 cm for firm soil and ≈ 2.5 cm for loose soil, the customary values).

Soil files (TOML, DESIGN §6) carry exactly the keys ``n, k_c, k_phi, cohesion, friction_angle_deg,
K`` (required), ``c1, c2, n1, n2, n_beta, density, unload_k0, unload_A_u, name, source, K_y, notes`` (optional, SI units, the friction
angle in degrees) and a table ``[extras]`` for law-specific constants (an elastic modulus for the
elastoplastic law, say).  Any other key is an error.  Errors are :class:`SoilFileError`, one line
``"<origin>: <field>: <problem>"``.
"""
from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from typing import Any, Mapping

from .base import ParameterError, as_floats

__all__ = ["Soil", "SoilFileError", "PRESETS", "get_soil", "available_soils", "load_soil_file",
           "soil_from_mapping", "soil_to_mapping", "soil_to_toml", "resolve_soil"]


@dataclass(frozen=True)
class Soil:
    """One soil, SI units, radians (see the module docstring for the equations)."""

    name: str
    source: str                 # citation of the values
    n: float                    # -, sinkage exponent
    k_c: float                  # N/m^(n+1), cohesive modulus of deformation
    k_phi: float                # N/m^(n+2), frictional modulus of deformation
    cohesion: float             # Pa, c
    friction_angle: float       # rad, phi
    K: float                    # m, Janosi–Hanamoto shear deformation modulus (longitudinal)
    K_y: float | None = None    # m, lateral shear deformation modulus; None → K
    c1: float = 0.43            # -, theta_m = (c1 + c2 s) theta_f
    c2: float = 0.32            # -
    n1: float = 0.0             # -, slip-dependent exponent n(s) = n + n1 s (driving, s ≥ 0)
    n2: float | None = None     # -, skid side n(s) = n + n2 |s| (s < 0); None → −n1 (one line)
    n_beta: float = 0.0         # -, exponent growth with slip angle: n += n_beta |sin β|
    density: float = 1600.0     # kg/m³, bulk density (bulldozing)
    # repetitive loading (terrain with memory, rover_sim.deformable): unloading/reloading stiffness
    # k_u = unload_k0 + unload_A_u z_u (Wong, Theory of Ground Vehicles §2.4; Wong, Garber &
    # Preston-Thomas 1984).  Default: a constant k_u = 2e8 Pa/m, the elastic stiffness of Chrono
    # SCM's "mid" demo soil (projectchrono/chrono, SCMTerrain.cpp and SynSCMTerrainAgent.h, which
    # also unload along one constant stiffness): a typical value, not a measurement.  Wong's form
    # needs A_u measured for the soil (his tables: k_0 ≈ 0 and A_u ~ 1e8–1e9 N/m⁴ for mineral
    # soils, as we recall them, not checked); with k_0 = 0 and n < 1 it makes shallow ruts
    # rebound almost fully (p_u/k_u ∝ z_u^(n−1)).
    unload_k0: float = 2e8      # N/m³
    unload_A_u: float = 0.0     # N/m⁴
    notes: str = ""             # which values are typical choices rather than measurements
    # law-specific constants; excluded from the hash so a Soil (and a law holding it) stays hashable
    extras: Mapping[str, Any] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        for fname in ("name", "source", "notes"):
            if not isinstance(getattr(self, fname), str):
                raise ParameterError(fname, f"must be a string, got {getattr(self, fname)!r}")
        if self.K_y is None:
            object.__setattr__(self, "K_y", self.K)
        # copy so that the caller's dict cannot change a frozen soil behind its back
        if not isinstance(self.extras, Mapping):
            raise ParameterError("extras", f"must be a table/mapping, got {type(self.extras).__name__}")
        object.__setattr__(self, "extras", dict(self.extras))
        _check("n", self.n, lo=0.0, lo_open=True)
        _check("k_c", self.k_c, lo=0.0)
        # k_phi > 0 with k_c >= 0 guarantees k_c/b + k_phi > 0 for every wheel width b
        _check("k_phi", self.k_phi, lo=0.0, lo_open=True)
        _check("cohesion", self.cohesion, lo=0.0)
        _check("friction_angle", self.friction_angle, lo=0.0, hi=math.pi / 2, lo_open=True,
               hi_open=True, unit="rad")
        _check("K", self.K, lo=0.0, lo_open=True)
        _check("K_y", self.K_y, lo=0.0, lo_open=True)
        # theta_m = (c1 + c2 s) theta_f must lie inside the contact arc for s in [-1, 1]; the
        # kernel clips the ratio to (0, 1) as a guard, these ranges keep the clip exceptional
        _check("c1", self.c1, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        _check("c2", self.c2, lo=-1.0, hi=1.0)
        # n(s) = n + n1 s must stay > 0 for every s in [-1, 1]
        _check("n1", self.n1, lo=-self.n, hi=self.n, lo_open=True, hi_open=True)
        if self.n2 is not None:    # n + n2 |s| > 0 on the skid side
            _check("n2", self.n2, lo=-self.n, hi=10.0 * self.n, lo_open=True)
            object.__setattr__(self, "n2", float(self.n2))
        _check("n_beta", self.n_beta, lo=0.0, hi=10.0 * self.n)
        _check("density", self.density, lo=0.0, lo_open=True)
        _check("unload_k0", self.unload_k0, lo=0.0)
        _check("unload_A_u", self.unload_A_u, lo=0.0)
        if self.unload_k0 == 0.0 and self.unload_A_u == 0.0:
            raise ParameterError("unload_A_u", "unload_k0 and unload_A_u cannot both be 0 "
                                 "(the reloading line k_u = k_0 + A_u z_u needs a stiffness)")
        as_floats(self, _NUMERIC)   # one type for every value (a TOML integer such as n = 1 included)

    def pressure_modulus(self, b):
        """k_c / b + k_phi [N/m^(n+2)] for a wheel (plate) of width ``b`` [m]."""
        return self.k_c / b + self.k_phi


_NUMERIC = ("n", "k_c", "k_phi", "cohesion", "friction_angle", "K", "K_y", "c1", "c2", "n1",
            "n_beta", "density", "unload_k0", "unload_A_u")


def _check(name: str, value: Any, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False, unit: str = "") -> None:
    """Range check raising ParameterError(name, ...) with the allowed interval."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
        raise ParameterError(name, f"must be a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(name, f"must be finite, got {value!r}")
    if (lo is not None and (v <= lo if lo_open else v < lo)) or \
            (hi is not None and (v >= hi if hi_open else v > hi)):
        lb = "-inf" if lo is None else f"{lo:.6g}"
        ub = "inf" if hi is None else f"{hi:.6g}"
        rng = ("(" if lo_open or lo is None else "[") + f"{lb}, {ub}" + (")" if hi_open or hi is None else "]")
        raise ParameterError(name, f"must be in {rng}{' ' + unit if unit else ''}, got {value!r}")


# ------------------------------------------------------------------------------------- presets
_K_NOTE = ("K (Janosi–Hanamoto) is not in the source table: {K_cm:g} cm is a typical choice for "
           "{kind} soil; K_y = K; c1 = 0.43, c2 = 0.32 (Wong–Reece, compact sand), n1 = 0 and "
           "density {rho:g} kg/m³ are typical choices, not measurements.")

_WONG_TABLE = ("Wong, Theory of Ground Vehicles, terrain values table (Bekker/LLL data), "
               "k_c in kN/m^(n+1), k_phi in kN/m^(n+2), c in kPa, phi in deg; via DESIGN §5")


def _from_table(name: str, source: str, n: float, k_c_kN: float, k_phi_kN: float, c_kPa: float,
                phi_deg: float, K: float, notes: str, **kw: Any) -> Soil:
    """A preset written in its table's units (kN/m^(n+1), kN/m^(n+2), kPa, deg), stored SI."""
    return Soil(name=name, source=source, n=n, k_c=k_c_kN * 1e3, k_phi=k_phi_kN * 1e3,
                cohesion=c_kPa * 1e3, friction_angle=math.radians(phi_deg), K=K, notes=notes, **kw)


def _wong(name: str, label: str, n, k_c_kN, k_phi_kN, c_kPa, phi_deg, K, kind, rho=1600.0) -> Soil:
    return _from_table(name, f"{_WONG_TABLE}: {label}", n, k_c_kN, k_phi_kN, c_kPa, phi_deg, K,
                       _K_NOTE.format(K_cm=K * 100, kind=kind, rho=rho), density=rho)


PRESETS: dict[str, Soil] = {s.name: s for s in (
    _wong("dry_sand", "dry sand (LLL)", 1.1, 0.99, 1528.43, 1.04, 28.0, 0.025, "loose sandy"),
    _wong("sandy_loam", "sandy loam 15 % moisture (LLL)", 0.7, 5.27, 1515.04, 1.72, 29.0, 0.01,
          "firm", rho=1700.0),
    _wong("clayey_soil", "clayey soil 38 % moisture (Thailand)", 0.5, 13.19, 692.15, 4.14, 13.0, 0.01,
          "firm", rho=1800.0),
    _wong("lete_sand", "LETE sand (Wong)", 0.79, 102.0, 5301.0, 1.3, 31.1, 0.01, "firm sandy"),
    _wong("snow", "snow (U.S.)", 1.6, 4.37, 196.72, 1.03, 19.7, 0.025, "loose", rho=400.0),
    _from_table(
        "lunar_nominal",
        "nominal lunar soil of the Apollo LRV analyses (Bekker/Costes; see Heiken, Vaniman & French, "
        "Lunar Sourcebook, 1991, ch. 9), values as given in DESIGN §5",
        1.0, 1.4, 820.0, 0.17, 35.0, 0.018,
        "phi = 35° is the upper end of the 33–35° range in use; K = 1.8 cm is the value in use with "
        "this set; K_y = K, c1 = 0.43, c2 = 0.32, n1 = 0 and density 1600 kg/m³ are typical choices.",
        density=1600.0),
    Soil(name="toyoura_sand",
         source="Ishigami, Miwa, Nagatani & Yoshida 2007, 'Terramechanics-based model for steering "
                "maneuver of planetary exploration rovers on loose soil', J. Field Robotics 24(3) "
                "233–250 (Toyoura sand / lunar regolith simulant)",
         n=1.0, k_c=1.37e3, k_phi=8.14e5, cohesion=0.8e3, friction_angle=math.radians(37.2),
         K=0.036, K_y=0.013, c1=0.40, c2=0.15, density=1600.0,
         notes="n, k_c, k_phi, c, phi from Ishigami 2007. K = 0.036 m and K_y = 0.013 m are the "
               "beta = 0 values of that paper's slip-angle-dependent moduli (k_x = 0.043 beta + 0.036, "
               "k_y = 0.020 beta + 0.013, as reproduced by public re-implementations; the beta "
               "dependence is not modelled), c1 = 0.40, c2 = 0.15 likewise; density 1600 kg/m³ is "
               "a typical choice."),
    Soil(name="mars_regolith",
         source="strength and density: Viking 'crusty to cloddy' material (Moore, Hutton, Clow & "
                "Spitzer 1987, 'Physical properties of the surface materials at the Viking landing "
                "sites on Mars', USGS Professional Paper 1389): c = 1.1 kPa, phi = 30.8 deg, bulk "
                "density 1400 kg/m³; pressure–sinkage n, k_c, k_phi and Janosi K: the planetary "
                "soil simulant of Ding et al. 2011, J. Terramechanics 48(1) 27–45, Table 2 (n = 1.1, "
                "k_c = 15.6 kN/m^(n+1), k_phi = 2407.4 kN/m^(n+2), K = 9.7–13.1 mm)",
         n=1.1, k_c=15.6e3, k_phi=2407.4e3, cohesion=1.1e3, friction_angle=math.radians(30.8),
         K=0.011, density=1400.0,
         notes="No in-situ Bekker moduli exist for Mars: n, k_c, k_phi and K are those measured on "
               "a terrestrial planetary-rover simulant (Ding 2011), c and phi the Viking "
               "crusty-to-cloddy values (Moore 1987; ±0.8 kPa, ±2.4 deg), density the middle of "
               "that unit's 1.4 ± 0.2 g/cm³.  K = 11 mm is the middle of Ding's 9.7–13.1 mm; "
               "K_y = K, c1 = 0.43, c2 = 0.32 (Wong–Reece) and n1 = 0 are typical choices, not "
               "measurements."),
    Soil(name="azimi_2013",
         source="Azimi, Kövecses & Angeles 2013, IEEE T-RO 29(5) 1271 (seed 000), comparison soil; "
                "values as given in the project brief (the seed excerpt has no table)",
         n=0.8, k_c=0.0, k_phi=4.1e5, cohesion=234.0, friction_angle=math.radians(30.0), K=0.013,
         notes="K = 1.3 cm as given with the set; K_y = K, c1 = 0.43, c2 = 0.32, n1 = 0 and density "
               "1600 kg/m³ are typical choices, not measurements."),
)}


def earth_pressure(friction_angle: float) -> tuple[float, float, float]:
    """(D1, D2, K_p) of a soil with friction angle φ [rad]: the bulldozing coefficients of
    Ishigami et al. (2007) after Bekker (1960) / Hegedus, D1 = cot X_c + tan(X_c + φ),
    D2 = cot X_c + cot² X_c / cot φ with the soil destructive angle X_c = π/4 − φ/2, so that a
    blade of width b at depth z meets R = b D1 (c z + D2 γ z²/2); and Rankine's passive
    coefficient K_p = tan²(π/4 + φ/2) (Terzaghi 1943), of a grouser's thrust."""
    X_c = math.pi / 4 - friction_angle / 2
    cot_X = 1.0 / math.tan(X_c)
    return (cot_X + math.tan(X_c + friction_angle),
            cot_X + cot_X * cot_X * math.tan(friction_angle),
            math.tan(math.pi / 4 + friction_angle / 2) ** 2)


def available_soils() -> list[str]:
    return sorted(PRESETS)


def get_soil(name: str) -> Soil:
    """The preset called ``name``; an unknown name raises ParameterError('soil', ...)."""
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise ParameterError("soil", f"unknown soil preset {name!r} (available: "
                                     f"{', '.join(available_soils())})") from None


# ---------------------------------------------------------------------------------- soil files
class SoilFileError(ValueError):
    """A bad soil file or inline soil table; the message is one line "<origin>: <field>: <problem>"."""

    def __init__(self, origin: str, field_name: str, problem: str):
        problem = " ".join(str(problem).split())  # one line, whatever the underlying message was
        super().__init__(f"{origin}: {field_name}: {problem}")
        self.origin = str(origin)
        self.field = field_name
        self.problem = problem


_REQUIRED = ("n", "k_c", "k_phi", "cohesion", "friction_angle_deg", "K")
_OPTIONAL_NUM = ("c1", "c2", "n1", "n2", "n_beta", "density", "K_y", "unload_k0", "unload_A_u")
_OPTIONAL_STR = ("name", "source", "notes")
_ALLOWED = set(_REQUIRED) | set(_OPTIONAL_NUM) | set(_OPTIONAL_STR) | {"extras"}


def _number(origin: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SoilFileError(origin, key, f"must be a number, got {type(value).__name__} {value!r}")
    return float(value)


def soil_from_mapping(mapping: Mapping[str, Any], origin: str = "soil") -> Soil:
    """Build a Soil from soil-file keys (DESIGN §6); ``origin`` prefixes every error message.

    Used by :func:`load_soil_file` and for the soil keys given inline in a scenario's ``[soil]``.
    """
    if not isinstance(mapping, Mapping):
        raise SoilFileError(origin, "soil", f"must be a table, got {type(mapping).__name__}")
    for key in mapping:
        if key not in _ALLOWED:
            raise SoilFileError(origin, str(key), "unknown key (allowed: " + ", ".join(
                list(_REQUIRED) + list(_OPTIONAL_NUM) + list(_OPTIONAL_STR) + ["[extras]"]) + ")")
    for key in _REQUIRED:
        if key not in mapping:
            raise SoilFileError(origin, key, "missing (required: " + ", ".join(_REQUIRED) + ")")
    kw: dict[str, Any] = {k: _number(origin, k, mapping[k]) for k in _REQUIRED + _OPTIONAL_NUM
                          if k in mapping}
    for k in _OPTIONAL_STR:
        if k in mapping:
            if not isinstance(mapping[k], str):
                raise SoilFileError(origin, k, f"must be a string, got {mapping[k]!r}")
            kw[k] = mapping[k]
    phi_deg = kw.pop("friction_angle_deg")
    # checked in degrees here so that the message speaks the file's unit
    if not (0.0 < phi_deg < 90.0):
        raise SoilFileError(origin, "friction_angle_deg", f"must be in (0, 90) deg, got {phi_deg!r}")
    kw["friction_angle"] = math.radians(phi_deg)
    extras = mapping.get("extras", {})
    if not isinstance(extras, Mapping):
        raise SoilFileError(origin, "extras", f"must be a table [extras], got {extras!r}")
    for k, v in extras.items():
        if not isinstance(v, (int, float, str, bool)):
            raise SoilFileError(origin, f"extras.{k}", f"must be a number, string or boolean, got {v!r}")
    kw["extras"] = dict(extras)
    kw.setdefault("name", os.path.splitext(os.path.basename(str(origin)))[0] or "custom")
    kw.setdefault("source", f"user soil ({origin})")
    try:
        return Soil(**kw)
    except ParameterError as exc:
        raise SoilFileError(origin, exc.field, str(exc)[len(exc.field) + 2:]) from None


def load_soil_file(path: str | os.PathLike) -> Soil:
    """Read a soil TOML file (keys as in the module docstring)."""
    p = os.fspath(path)
    try:
        with open(p, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise SoilFileError(p, "file", f"cannot read ({exc.strerror or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SoilFileError(p, "toml", f"invalid TOML ({exc})") from None
    return soil_from_mapping(data, origin=p)


def soil_to_mapping(soil: Soil) -> dict[str, Any]:
    """The soil-file keys of ``soil`` (inverse of :func:`soil_from_mapping`)."""
    out: dict[str, Any] = {"name": soil.name, "source": soil.source, "n": soil.n, "k_c": soil.k_c,
                           "k_phi": soil.k_phi, "cohesion": soil.cohesion,
                           "friction_angle_deg": math.degrees(soil.friction_angle), "K": soil.K,
                           "K_y": soil.K_y, "c1": soil.c1, "c2": soil.c2, "n1": soil.n1,
                           "density": soil.density, "notes": soil.notes}
    if soil.n2 is not None:
        out["n2"] = soil.n2
    if soil.n_beta != 0.0:
        out["n_beta"] = soil.n_beta
    if (soil.unload_k0, soil.unload_A_u) != (2e8, 0.0):
        out["unload_k0"], out["unload_A_u"] = soil.unload_k0, soil.unload_A_u
    if soil.extras:
        out["extras"] = dict(soil.extras)
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    s = str(v).replace("\\", "\\\\").replace('"', '\\"')
    s = "".join(ch if ch >= " " or ch == "\t" else f"\\u{ord(ch):04x}" for ch in s)
    return f'"{s}"'


def soil_to_toml(soil: Soil) -> str:
    """A soil file for ``soil`` that :func:`load_soil_file` reads back to an equal Soil."""
    m = soil_to_mapping(soil)
    extras = m.pop("extras", {})
    lines = [f"{k} = {_toml_value(v)}" for k, v in m.items()]
    if extras:
        lines += ["", "[extras]"] + [f"{k} = {_toml_value(v)}" for k, v in extras.items()]
    return "\n".join(lines) + "\n"


def resolve_soil(preset: str | None = None, file: str | os.PathLike | None = None,
                 inline: Mapping[str, Any] | None = None, origin: str = "soil") -> Soil:
    """The soil a scenario asks for: a preset name, a soil file, or the soil keys inline.

    ``preset`` and ``file`` exclude each other.  With either, ``inline`` keys override single
    values of that soil (for parameter studies such as ``--set soil.K=0.01``) and are validated
    like a soil file; alone, ``inline`` must be a complete soil table.
    """
    if preset is not None and file is not None:
        raise SoilFileError(origin, "soil", "give either preset or file, not both")
    inline = dict(inline or {})
    if preset is None and file is None:
        if not inline:
            raise SoilFileError(origin, "soil", "no soil given (preset, file or the soil keys inline)")
        return soil_from_mapping(inline, origin)
    if preset is not None:
        try:
            base = get_soil(preset)
        except ParameterError as exc:
            raise SoilFileError(origin, "preset", str(exc)[len("soil: "):]) from None
    else:
        base = load_soil_file(file)
    if not inline:
        return base
    merged = soil_to_mapping(base)
    if "K" in inline and "K_y" not in inline and base.K_y == base.K:
        del merged["K_y"]  # K_y defaulted to K in the base soil: let it follow the new K
    if "extras" in inline and isinstance(inline["extras"], Mapping):
        inline["extras"] = {**merged.get("extras", {}), **inline["extras"]}
    merged.update(inline)
    if "name" not in inline:
        merged["name"] = f"{base.name} (modified: {', '.join(sorted(inline))})"
    return soil_from_mapping(merged, origin)


def require_soil(value) -> None:
    """Raise ParameterError('soil') unless ``value`` is a :class:`Soil` (for laws' validation)."""
    if not isinstance(value, Soil):
        raise ParameterError("soil", f"must be a contact_laws.soil.Soil, got {type(value).__name__}")
