"""Scenario files (TOML): the schema, its validation, ``--set`` overrides, and building a run.

A scenario is read with the standard library's ``tomllib`` into the frozen dataclasses below.
Every key is checked for its table, its type and its range; unknown keys are errors; paths are
relative to the scenario file.  Any problem is a :class:`ScenarioError` whose message is one line
``"<scenario file>: <field>: <problem>"`` (soil, law, model and terrain errors are re-prefixed the
same way).  ``rover-sim schema`` prints the tables below with every key, default and unit.

Schema (SI units; angles in degrees in the file, radians inside the code)::

    name = "rocker_bogie_flat_sand"      # required; names the run and the default trace file
    description = "..."                  # optional, free text

    [model]
    urdf = "../models/urdf/rocker_bogie.urdf"   # required, relative to this file
    floating = true             # optional: free-flyer base; default: fixed iff the URDF root is
                                #   a link named "world" or "frame" (a test rig)
    wheels = ["left_wheel", ...]  # optional: wheel links; default: every continuous joint whose
                                #   child has a collision cylinder along the joint axis
    wheel_radius = 0.15         # m, optional: overrides every wheel's radius
    wheel_width = 0.10          # m, optional: overrides every wheel's width
                                # wheels may also be tables: [{link = "caster", radius = 0.05,
                                #   width = 0.03}, "left_wheel"] (any link on a revolute or
                                #   continuous joint; per-wheel sizes win over the two above)
    forward = "-y"              # optional: +x | -x | +y | -y, the rover's forward in the base
                                #   frame; default from the axles, towards +x (REP 103)
    xacro_args = { use_gpu = "false" }     # optional: $(arg ...) of a .xacro model
    packages = { my_robot_description = "../my_ws/src/my_robot_description" }
                                # optional: package:// and $(find) directories, relative to this
                                #   file; default: searched in the URDF's ancestor directories

    [terrain]
    kind = "flat"               # flat | slope | rough | heightmap
    z0 = 0.0                    # m (flat, slope): height at the origin
    angle_deg = 20.0            # deg (slope): inclination, rising along heading_deg
    heading_deg = 0.0           # deg (slope): direction of steepest ascent, from +x towards +y
    rms = 0.02                  # m (rough): RMS height of the sum of sinusoids
    wavelength_min = 0.5        # m (rough)     wavelength_max = 4.0   # m (rough)
    modes = 24                  # (rough): number of sinusoids      seed = 0  # (rough)
    file = "data/step.npy"      # (heightmap): .npy heights in m (or greyscale .png)
    spacing = 0.02              # m (heightmap): grid spacing (one number or [dx, dy])
    origin = [-1.0, -1.0]       # m (heightmap): (x, y) of sample [0, 0]
    height_scale = 1.0          # (heightmap): heights are multiplied by this

    [soil]                      # optional (laws without soil need none)
    preset = "dry_sand"         # or file = "my_soil.toml", or the soil-file keys inline; with a
                                #   preset or file, inline keys override single values

    [contact]
    law = "bekker"              # any registered law (rover-sim laws)
    [contact.params]            # that law's parameters (rover-sim laws); unknown names are errors

    [sim]
    dt = 0.001                  # s, step size, > 0
    duration = 10.0             # s, > 0
    gravity = 9.81              # m/s², >= 0 (Mars 3.711, Moon 1.62)
    baumgarte = 0.2             # fraction of a joint-constraint drift removed per step, [0, 1]
    v_max = 1000.0              # m/s or rad/s: a faster generalized velocity counts as divergence

    [initial]
    x = 0.0                     # m, base position (floating base)   y = 0.0  # m
    yaw_deg = 0.0               # deg, heading; the base is pitched and rolled to the terrain
    sink = 0.0                  # m, start with the lowest wheel this deep in the surface
    speed = 0.0                 # m/s, initial forward speed; the wheels spin at speed / r
    joints = { left_rocker_joint = 0.0 }   # rad or m, initial joint positions

    [[commands]]                # zero or more, applied together
    kind = "speed"              # speed (servo: tau = gain (w* - w), |tau| <= limit) | torque |
                                #   velocity (prescribed velocity, a constraint) | hold (position)
    joints = "wheels"           # "wheels" | "left_wheels" | "right_wheels" | "steering" |
                                #   a list of joint names; default "wheels"
    value = 0.8                 # rad/s (speed, velocity), N·m or N (torque), rad or m (hold)
    times = [0, 1, 10]          # s, instead of value: piecewise linear through (times, values),
    values = [0, 0.8, 0.8]      #   held constant outside
    gain = 100.0                # N·m·s/rad, speed servo gain
    limit = inf                 # N·m, speed servo torque limit

    [testbed]                   # the single-wheel rig (carriage on a rail, free vertical slider)
    speed = 0.1                 # m/s, carriage speed V (>= 0)
    slip = 0.2                  # Wong's slip ratio, [-1, 1]; see rig_speeds()
    load_N = 164.8              # N, wheel load W; default: the rig's own weight (no extra force)
    carriage_joint = "carriage_joint"     vertical_joint = "vertical_joint"
    wheel_joint = "wheel_joint"          # default: the rig's only wheel
    window = 0.25               # s, steady-state detection window (rover-sim sweep)
    tol = 0.005                 # relative change between consecutive windows that counts as steady
    min_time = 1.0              # s, never steady before this      max_time = 20.0  # s, give up

    [record]
    every = 10                  # steps between recorded samples   (or:)  dt = 0.01  # s
    terrain_margin = 1.0        # m, terrain sampled for playback over the driven area + margin
    terrain_spacing = 0.05      # m, grid spacing of that sample (at most 256 × 256 points)
    max_bytes = 1e9             # bytes: a run whose trace would hold more in memory is refused
                                #   (before it starts) with the record.every that fits

Commands default to nothing: a scenario with no ``[[commands]]`` does not drive.  Steering joints
(names containing ``steer``) that no command names are held at their initial angle (0 unless
``[initial] joints`` says otherwise); give one a ``torque`` command of 0 to leave it free.

Overrides (``--set KEY=VALUE``) work on the parsed TOML before validation: dotted keys, array
entries by index (``commands.0.value`` or ``commands[0].value``), values parsed as TOML literals
(``1e-3``, ``true``, ``[0.1, 0.2]``, ``"text"``) and taken as strings when they are not.
``--law NAME`` replaces ``[contact]`` by that law with its default parameters (the scenario's soil
stays); it is applied before the ``--set`` overrides, so ``--law coulomb --set
contact.params.mu=0.3`` works.

Values far outside any planetary body or rover (gravity above 30 m/s², a wheel radius outside
1 cm–2 m, an initial sinkage deeper than the wheel radius) are accepted with one warning line
(:func:`implausible`); NaN is refused for every number, even where infinity is allowed.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
import tomllib
from dataclasses import MISSING, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from contact_laws.base import ContactLaw, ParameterError, make_law
from contact_laws.soil import Soil, SoilFileError, resolve_soil, soil_to_mapping

__all__ = ["ScenarioError", "Scenario", "ModelSpec", "TerrainSpec", "SoilSpec", "ContactSpec",
           "SimSpec", "InitialSpec", "CommandSpec", "TestbedSpec", "RecordSpec",
           "load_scenario", "scenario_from_dict", "apply_override", "build", "build_model",
           "make_terrain", "rig_speeds", "schema_text"]


class ScenarioError(ValueError):
    """A bad scenario: one line ``"<file>: <field>: <problem>"``."""

    def __init__(self, file: str, field_name: str, problem: str):
        problem = " ".join(str(problem).split())  # always one line
        super().__init__(f"{file}: {field_name}: {problem}")
        self.file, self.field, self.problem = str(file), field_name, problem


# ------------------------------------------------------------------------------ key helper
def key(default: Any = MISSING, doc: str = "", unit: str = "", kind: Any = float,
        lo: float | None = None, hi: float | None = None, lo_open: bool = False,
        hi_open: bool = False, choices: Sequence[str] | None = None, finite: bool = True):
    """A scenario key: a dataclass field whose metadata drive validation and ``rover-sim schema``.

    ``kind`` is float, int, bool, str or one of "path", "str_list", "float_list", "float_pair",
    "joints", "table", "float_table"."""
    meta = dict(doc=doc, unit=unit, kind=kind, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open,
                choices=tuple(choices) if choices else None, finite=finite)
    if isinstance(default, (dict, list)):
        return field(default_factory=lambda d=default: copy.deepcopy(d), metadata=meta)
    return field(default=default, metadata=meta)


def _internal(default: Any = None):
    """A field that is not a TOML key (filled by the loader)."""
    return field(default=default, compare=False, repr=False, metadata={"internal": True})


# ---------------------------------------------------------------------------------- schema
@dataclass(frozen=True)
class ModelSpec:
    """[model]: the rover."""

    urdf: str = key(doc="rover .urdf or .xacro, relative to the scenario file", kind="path")
    floating: bool | None = key(None, "free-flyer base; default: fixed iff the URDF root link is "
                                "'world' or 'frame'", kind=bool)
    wheels: tuple[Any, ...] | None = key(None, "wheel links (names, or tables {link, radius [m], "
                                         "width [m]}); default: discovered (continuous joint, "
                                         "collision cylinder or mesh round about its axis)",
                                         kind="wheel_list")
    wheel_radius: float | None = key(None, "override every wheel's radius", "m", lo=0.0, lo_open=True)
    wheel_width: float | None = key(None, "override every wheel's width", "m", lo=0.0, lo_open=True)
    forward: str | None = key(None, "the rover's forward direction in the base frame; default: "
                              "from the axles, towards +x (REP 103)", kind=str,
                              choices=("+x", "-x", "+y", "-y", "x", "y"))
    xacro_args: Mapping[str, str] = key({}, "xacro arguments $(arg NAME) of a .xacro model",
                                        kind="str_table")
    packages: Mapping[str, str] = key({}, "ROS package directories for package:// and $(find), "
                                      "relative to this file", kind="path_table")
    joints: Mapping[str, str] = key({}, "per joint: passive (URDF limits, damping, friction; the "
                                    "default) | held (at its initial position) | free (none of "
                                    "them); steering joints no command names default to held",
                                    kind="table")
    body_contact: bool = key(True, "rigid contact of every non-wheel collision shape with the "
                             "terrain", kind=bool)
    body_mu: float = key(0.6, "Coulomb friction of body contacts", lo=0.0)
    body_stiffness: float = key(1.0e7, "normal stiffness per body contact point", "N/m", lo=0.0,
                                lo_open=True)
    body_damping: float = key(1.0e4, "normal damping per body contact point", "N·s/m", lo=0.0)
    grouser_height: float | None = key(None, "grouser height of every wheel (laws that model "
                                       "grousers: bekker, elastoplastic)", "m", lo=0.0, hi=1.0)
    grouser_count: int | None = key(None, "grousers around each wheel's rim (with grouser_height)",
                                    kind=int, lo=0, hi=1000)


TERRAIN_KINDS = ("flat", "slope", "rough", "heightmap", "deformable")
TERRAIN_KEYS = {  # which [terrain] keys each kind reads; any other key is an error
    "flat": {"z0"},
    "slope": {"z0", "angle_deg", "heading_deg"},
    "rough": {"rms", "wavelength_min", "wavelength_max", "modes", "seed"},
    "heightmap": {"file", "spacing", "origin", "height_scale"},
    "deformable": {"z0"},      # DESIGN §6's kind: a flat base with deformable = true
}
# terrain with memory (rover_sim.deformable) over any of the kinds above
DEFORMABLE_KEYS = {"deformable", "cell", "extent", "flow_fraction", "repose_angle_deg",
                   "avalanche_iterations", "avalanche_every", "snapshots", "from_trace"}


@dataclass(frozen=True)
class TerrainSpec:
    """[terrain]: the ground surface (rover_sim.terrain)."""

    kind: str = key(doc="flat | slope | rough | heightmap | deformable (= flat, deformable = true)",
                    kind=str, choices=TERRAIN_KINDS)
    z0: float = key(0.0, "height at the origin (flat, slope)", "m")
    angle_deg: float = key(0.0, "inclination (slope)", "deg", lo=-80.0, hi=80.0)
    heading_deg: float = key(0.0, "direction of steepest ascent from +x towards +y (slope)", "deg")
    rms: float = key(0.02, "RMS height (rough)", "m", lo=0.0)
    wavelength_min: float = key(0.5, "shortest wavelength (rough)", "m", lo=0.0, lo_open=True)
    wavelength_max: float = key(4.0, "longest wavelength (rough)", "m", lo=0.0, lo_open=True)
    modes: int = key(24, "number of sinusoids (rough)", kind=int, lo=1, hi=4096)
    seed: int = key(0, "random seed (rough)", kind=int, lo=0)
    file: str | None = key(None, "height map .npy (m) or greyscale .png (heightmap)", kind="path")
    spacing: tuple[float, float] | None = key(None, "grid spacing, one number or [dx, dy] (heightmap)",
                                              "m", kind="float_pair", lo=0.0, lo_open=True)
    origin: tuple[float, float] = key((0.0, 0.0), "(x, y) of sample [0, 0] (heightmap)", "m",
                                      kind="float_pair")
    height_scale: float = key(1.0, "multiplies the file's heights (heightmap)")
    deformable: bool = key(False, "a deformable layer of cells over this surface: ruts, multipass, "
                           "bulldozing (rover_sim.deformable)", kind=bool)
    cell: float = key(0.02, "cell side of the deformable grid", "m", lo=1e-4, hi=1.0)
    extent: tuple[float, ...] = key((-1e3, 1e3, -1e3, 1e3), "[x0, x1, y0, y1] of the deformable "
                                    "grid (rigid base outside)", "m", kind="float_list")
    flow_fraction: float = key(1.0, "share of the pressed volume bulldozed to the rut's rims (the "
                               "rest compacts; 1 as Chrono SCM's demos)", lo=0.0, hi=1.0)
    repose_angle_deg: float | None = key(None, "angle of repose of the rims (default: the soil's "
                                         "friction angle)", "deg", lo=0.0, hi=89.0, lo_open=True)
    avalanche_iterations: int = key(1, "angle-of-repose sweeps of each wheel's neighbourhood per "
                                    "avalanche step", kind=int, lo=0, hi=100)
    avalanche_every: int = key(4, "steps between avalanche steps", kind=int, lo=1, hi=1000)
    snapshots: int = key(20, "terrain snapshots kept in the trace (the ruts forming)", kind=int,
                         lo=1, hi=1000)
    from_trace: str | None = key(None, "start from the terrain a run left (its trace .npz)",
                                 kind="path")


@dataclass(frozen=True)
class SoilSpec:
    """[soil]: preset, file, or the soil-file keys inline (contact_laws.soil)."""

    preset: str | None = key(None, "soil preset name (rover-sim soils)", kind=str)
    file: str | None = key(None, "soil TOML file, relative to the scenario file", kind="path")
    values: Mapping[str, Any] = field(default_factory=dict, metadata={"internal": True})  # inline keys
    soil: Soil | None = _internal()  # the resolved soil


@dataclass(frozen=True)
class ContactSpec:
    """[contact]: the wheel–soil law and its parameters."""

    law: str = key(doc="registered law name (rover-sim laws)", kind=str)
    params: Mapping[str, Any] = key({}, "the law's parameters (rover-sim laws)", kind="table")


@dataclass(frozen=True)
class SimSpec:
    """[sim]: integration."""

    dt: float = key(doc="step size", unit="s", lo=0.0, lo_open=True, hi=1.0)
    duration: float = key(doc="simulated time", unit="s", lo=0.0, lo_open=True, hi=1e5)
    gravity: float = key(9.81, "gravity magnitude along −z (Earth 9.81, Mars 3.711, Moon 1.62)",
                         "m/s²", lo=0.0, hi=1e3)
    baumgarte: float = key(0.2, "fraction of a joint-constraint drift removed per step", lo=0.0, hi=1.0)
    v_max: float = key(1e3, "a larger |generalized velocity| stops the run as diverged",
                       "m/s or rad/s", lo=0.0, lo_open=True)


@dataclass(frozen=True)
class InitialSpec:
    """[initial]: the starting state."""

    x: float = key(0.0, "base x (floating base)", "m")
    y: float = key(0.0, "base y (floating base)", "m")
    yaw_deg: float = key(0.0, "heading from +x towards +y", "deg")
    sink: float = key(0.0, "initial depth of the lowest wheel below the surface (< 0: above)", "m",
                      lo=-1.0, hi=1.0)
    speed: float = key(0.0, "initial forward speed; wheels roll at speed / r (floating base)", "m/s",
                       lo=-100.0, hi=100.0)
    joints: Mapping[str, float] = key({}, "initial joint positions by name", "rad or m",
                                      kind="float_table")


COMMAND_KINDS = ("speed", "torque", "velocity", "hold")
JOINT_GROUPS = ("wheels", "left_wheels", "right_wheels", "steering")


@dataclass(frozen=True)
class CommandSpec:
    """[[commands]]: one actuation applied to one or more joints."""

    kind: str = key(doc="speed | torque | velocity | hold", kind=str, choices=COMMAND_KINDS)
    joints: str | tuple[str, ...] = key("wheels", "a group (wheels, left_wheels, right_wheels, "
                                        "steering) or a list of joint names", kind="joints")
    value: float | None = key(None, "constant value: rad/s (speed, velocity), N·m or N (torque), "
                              "rad or m (hold)")
    times: tuple[float, ...] | None = key(None, "schedule times (increasing), with values", "s",
                                          kind="float_list", lo=0.0)
    values: tuple[float, ...] | None = key(None, "schedule values at times, linear in between",
                                           kind="float_list")
    gain: float = key(100.0, "speed servo gain", "N·m·s/rad", lo=0.0, lo_open=True)
    limit: float = key(math.inf, "speed servo torque limit", "N·m", lo=0.0, lo_open=True, finite=False)


@dataclass(frozen=True)
class TestbedSpec:
    """[testbed]: the single-wheel rig: carriage speed, slip, load, steady-state detection."""

    __test__ = False  # not a pytest test class despite its name

    speed: float = key(0.1, "carriage speed V", "m/s", lo=0.0, hi=10.0)
    slip: float = key(0.0, "Wong's slip ratio (see rig_speeds)", lo=-1.0, hi=1.0)
    load_N: float | None = key(None, "wheel load; default: the rig's own weight", "N", lo=0.0,
                               lo_open=True)
    carriage_joint: str = key("carriage_joint", "the rail joint (velocity-prescribed)", kind=str)
    vertical_joint: str = key("vertical_joint", "the free vertical joint (loaded)", kind=str)
    wheel_joint: str | None = key(None, "the wheel's joint; default: the rig's only wheel", kind=str)
    window: float = key(0.25, "steady-state detection window", "s", lo=0.0, lo_open=True)
    tol: float = key(0.005, "relative change between consecutive windows counted as steady",
                     lo=0.0, lo_open=True, hi=1.0)
    min_time: float = key(1.0, "never steady before this", "s", lo=0.0)
    max_time: float = key(20.0, "give up (with a warning) after this", "s", lo=0.0, lo_open=True)


@dataclass(frozen=True)
class RecordSpec:
    """[record]: what the trace keeps."""

    every: int | None = key(None, "steps between samples; default: 100 samples/s", kind=int, lo=1)
    dt: float | None = key(None, "time between samples (instead of every; at least one step)", "s",
                           lo=0.0, lo_open=True)
    terrain_margin: float = key(1.0, "terrain sampled over the driven area plus this", "m", lo=0.0)
    terrain_spacing: float = key(0.05, "grid spacing of the terrain sample", "m", lo=0.0, lo_open=True)
    max_bytes: float = key(1e9, "largest trace a run may hold in memory (the run refuses above "
                           "it, naming the record.every that fits)", "bytes", lo=0.0, lo_open=True)
    law_extras: bool = key(False, "also record the law's per-wheel diagnostics (bekker, "
                           "elastoplastic: theta_f, theta_m, ...) as law_<name> channels, from "
                           "the law's Python evaluate at every sample (slower)", kind=bool)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; ``raw`` is the TOML table after overrides (rebuilds it anywhere)."""

    file: str
    name: str
    description: str
    model: ModelSpec
    terrain: TerrainSpec
    soil: SoilSpec
    contact: ContactSpec
    sim: SimSpec
    initial: InitialSpec
    commands: tuple[CommandSpec, ...]
    testbed: TestbedSpec | None
    record: RecordSpec
    law: ContactLaw = field(compare=False, repr=False)
    raw: Mapping[str, Any] = field(compare=False, repr=False)

    @property
    def record_every(self) -> int:
        if self.record.every is not None:
            return self.record.every
        rec_dt = self.record.dt if self.record.dt is not None else 0.01
        return max(1, int(round(rec_dt / self.sim.dt)))

    @property
    def n_steps(self) -> int:
        return int(round(self.sim.duration / self.sim.dt))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready description (trace ``meta``): every table, the resolved soil and law."""
        out = {"file": self.file, "name": self.name, "description": self.description}
        for part in ("model", "terrain", "sim", "initial", "record"):
            out[part] = dataclasses.asdict(getattr(self, part))
        out["soil"] = {"preset": self.soil.preset, "file": self.soil.file,
                       "values": dict(self.soil.values),
                       "resolved": soil_to_mapping(self.soil.soil) if self.soil.soil else None}
        out["contact"] = {"law": self.contact.law, "params": dict(self.contact.params)}
        out["commands"] = [dataclasses.asdict(c) for c in self.commands]
        out["testbed"] = dataclasses.asdict(self.testbed) if self.testbed else None
        return out


SECTIONS = {"model": ModelSpec, "terrain": TerrainSpec, "soil": SoilSpec, "contact": ContactSpec,
            "sim": SimSpec, "initial": InitialSpec, "commands": CommandSpec,
            "testbed": TestbedSpec, "record": RecordSpec}
TOP_KEYS = ("name", "description") + tuple(SECTIONS)


# ------------------------------------------------------------------------------ validation
def _type_name(v: Any) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(v), type(v).__name__)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _range(where: str, v: float, m: Mapping[str, Any], err) -> None:
    if v != v:  # NaN passes every comparison below, even for keys that allow inf
        raise err(where, "must be a number, got nan")
    if m["finite"] and not math.isfinite(v):
        raise err(where, f"must be finite, got {v!r}")
    lo, hi = m["lo"], m["hi"]
    bad_lo = lo is not None and (v <= lo if m["lo_open"] else v < lo)
    bad_hi = hi is not None and (v >= hi if m["hi_open"] else v > hi)
    if bad_lo or bad_hi:
        if hi is None:
            raise err(where, f"must be {'>' if m['lo_open'] else '>='} {lo:g}, got {v!r}")
        if lo is None:
            raise err(where, f"must be {'<' if m['hi_open'] else '<='} {hi:g}, got {v!r}")
        rng = ("(" if m["lo_open"] else "[") + f"{lo:g}, {hi:g}" + (")" if m["hi_open"] else "]")
        raise err(where, f"must be in {rng}, got {v!r}")


def _value(where: str, v: Any, m: Mapping[str, Any], base_dir: str, err) -> Any:
    """Check one key's value against its metadata; return it converted."""
    kind = m["kind"]
    if kind is float:
        if not _is_number(v):
            raise err(where, f"must be a number, got {_type_name(v)} {v!r}")
        _range(where, float(v), m, err)
        return float(v)
    if kind is int:
        if not isinstance(v, int) or isinstance(v, bool):
            raise err(where, f"must be an integer, got {_type_name(v)} {v!r}")
        _range(where, v, m, err)
        return v
    if kind is bool:
        if not isinstance(v, bool):
            raise err(where, f"must be true or false, got {_type_name(v)} {v!r}")
        return v
    if kind in (str, "path"):
        if not isinstance(v, str) or not v:
            raise err(where, f"must be a non-empty string, got {_type_name(v)} {v!r}")
        if m["choices"] and v not in m["choices"]:
            raise err(where, f"unknown '{v}' (one of {', '.join(m['choices'])})")
        return os.path.normpath(os.path.join(base_dir, v)) if kind == "path" else v
    if kind == "str_list":
        if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
            raise err(where, f"must be a non-empty array of strings, got {v!r}")
        return tuple(v)
    if kind == "joints":
        if isinstance(v, str) and v:
            return v
        if isinstance(v, list) and v and all(isinstance(x, str) and x for x in v):
            return tuple(v)
        raise err(where, f"must be a group name ({', '.join(JOINT_GROUPS)}) or an array of joint "
                         f"names, got {v!r}")
    if kind in ("float_list", "float_pair"):
        if kind == "float_pair" and _is_number(v):
            v = [v, v]
        n = 2 if kind == "float_pair" else None
        if not isinstance(v, list) or not v or not all(_is_number(x) for x in v) or \
                (n is not None and len(v) != n):
            what = "a number or an array of 2 numbers" if n else "a non-empty array of numbers"
            raise err(where, f"must be {what}, got {v!r}")
        for x in v:
            _range(where, float(x), m, err)
        return tuple(float(x) for x in v)
    if kind == "table":
        if not isinstance(v, dict):
            raise err(where, f"must be a table, got {_type_name(v)} {v!r}")
        return dict(v)
    if kind == "wheel_list":
        if not isinstance(v, list) or not v:
            raise err(where, f"must be a non-empty array of strings (link names) or of tables "
                            f"{{link, radius, width}}, got {v!r}")
        out = []
        for i, x in enumerate(v):
            if isinstance(x, str) and x:
                out.append(x)
                continue
            if not isinstance(x, dict) or not isinstance(x.get("link"), str) or not x["link"]:
                raise err(f"{where}[{i}]", f"must be a link name or a table with link, radius, "
                                           f"width, got {x!r}")
            for k in x:
                if k not in ("link", "radius", "width"):
                    raise err(f"{where}[{i}].{k}", "unknown key (known: link, radius, width)")
            for k in ("radius", "width"):
                if k in x:
                    if not _is_number(x[k]) or not math.isfinite(x[k]) or not x[k] > 0:
                        raise err(f"{where}[{i}].{k}", f"must be a number > 0 (m), got {x[k]!r}")
            out.append({"link": x["link"], **{k: float(x[k]) for k in ("radius", "width") if k in x}})
        return tuple(out)
    if kind in ("str_table", "path_table"):
        if not isinstance(v, dict):
            raise err(where, f"must be a table of strings, got {_type_name(v)} {v!r}")
        for k, x in v.items():
            if kind == "str_table" and isinstance(x, (int, float, bool)):
                x = str(x).lower() if isinstance(x, bool) else str(x)
            if not isinstance(x, str):
                raise err(f"{where}.{k}", f"must be a string, got {_type_name(x)} {x!r}")
        if kind == "path_table":
            return {k: os.path.normpath(os.path.join(base_dir, x)) for k, x in v.items()}
        return {k: (str(x).lower() if isinstance(x, bool) else str(x)) for k, x in v.items()}
    if kind == "float_table":
        if not isinstance(v, dict):
            raise err(where, f"must be a table of numbers, got {_type_name(v)} {v!r}")
        for k, x in v.items():
            if not _is_number(x) or not math.isfinite(x):
                raise err(f"{where}.{k}", f"must be a finite number, got {x!r}")
        return {k: float(x) for k, x in v.items()}
    raise AssertionError(kind)  # pragma: no cover


def _keys(cls) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}


def _table(cls, table: Any, where: str, base_dir: str, err, skip: Sequence[str] = ()) -> dict:
    """Validate one TOML table against ``cls``'s keys; returns constructor kwargs."""
    if not isinstance(table, dict):
        raise err(where, f"must be a table, got {_type_name(table)} {table!r}")
    fields_ = _keys(cls)
    for k in table:
        if k not in fields_ and k not in skip:
            raise err(f"{where}.{k}", f"unknown key (known: {', '.join(fields_)})")
    kw = {}
    for name, f in fields_.items():
        if name in table:
            kw[name] = _value(f"{where}.{name}", table[name], f.metadata, base_dir, err)
        elif f.default is MISSING and f.default_factory is MISSING:
            raise err(f"{where}.{name}", "missing (required)")
    return kw


# ------------------------------------------------------------------------------- sections
def _terrain(t: dict, err, base_dir: str) -> TerrainSpec:
    kw = _table(TerrainSpec, t, "terrain", base_dir, err)
    if "kind" not in kw:
        raise err("terrain.kind", f"missing (required: one of {', '.join(TERRAIN_KINDS)})")
    allowed = TERRAIN_KEYS.get(kw["kind"], set()) | {"kind", "deformable"}
    if kw["kind"] == "deformable":
        kw["kind"] = "flat"
        kw.setdefault("deformable", True)
    if "deformable" in kw:     # deformable = false keeps the layer's keys (switched off)
        allowed |= DEFORMABLE_KEYS
    elif any(k in kw for k in DEFORMABLE_KEYS - {"deformable"}):
        k = sorted(k for k in kw if k in DEFORMABLE_KEYS - {"deformable"})[0]
        raise err(f"terrain.{k}", "a key of the deformable layer: needs deformable = true")
    for k in kw:
        if k not in allowed:
            raise err(f"terrain.{k}", f"not a key of kind '{kw['kind']}' (its keys: "
                                      f"{', '.join(sorted(allowed - {'kind', 'deformable'}))})")
    spec = TerrainSpec(**kw)
    if spec.kind == "heightmap":
        for k in ("file", "spacing"):
            if getattr(spec, k) is None:
                raise err(f"terrain.{k}", "missing (required for kind 'heightmap')")
    if spec.kind == "rough" and spec.wavelength_min > spec.wavelength_max:
        raise err("terrain.wavelength_min", f"must be <= wavelength_max ({spec.wavelength_max:g})")
    if spec.deformable:   # the grid's own checks (rover_sim.deformable), before any run
        from .deformable import TerrainSpecError, check_grid

        try:
            check_grid(spec.cell, spec.extent)
        except TerrainSpecError as exc:
            field_, _, problem = str(exc).partition(": ")
            raise err(field_, problem) from None
    return spec


def _soil(t: dict, err, base_dir: str, file: str) -> SoilSpec:
    if not isinstance(t, dict):
        raise err("soil", f"must be a table, got {_type_name(t)} {t!r}")
    kw = _table(SoilSpec, {k: t[k] for k in ("preset", "file") if k in t}, "soil", base_dir, err)
    values = {k: v for k, v in t.items() if k not in ("preset", "file")}
    if kw.get("file") is not None:  # the soil law's loader opens it; only a bounded regular file
        from .fileio import InputError, max_bytes, read_text

        try:
            read_text(kw["file"], "soil.file", max_bytes("soil"))
        except InputError as exc:
            raise err("soil.file", f"{exc.file}: {exc.problem}") from None
    try:
        soil = resolve_soil(kw.get("preset"), kw.get("file"), values, origin=file)
    except SoilFileError as exc:
        if exc.origin == file:  # the scenario's own [soil] table
            raise err("soil" if exc.field == "soil" else f"soil.{exc.field}", exc.problem) from None
        raise err("soil.file", str(exc)) from None  # the problem is inside the soil file
    return SoilSpec(kw.get("preset"), kw.get("file"), values, soil)


def _commands(items: Any, err, base_dir: str) -> tuple[CommandSpec, ...]:
    if not isinstance(items, list) or not all(isinstance(c, dict) for c in items):
        raise err("commands", "must be an array of tables ([[commands]])")
    out = []
    for i, c in enumerate(items):
        where = f"commands[{i}]"
        kw = _table(CommandSpec, c, where, base_dir, err)
        if "kind" not in kw:
            raise err(f"{where}.kind", f"missing (required: one of {', '.join(COMMAND_KINDS)})")
        has_value, has_sched = "value" in kw, "times" in kw or "values" in kw
        if has_value == has_sched:
            raise err(where, "give either value or times and values")
        if has_sched:
            times, values = kw.get("times"), kw.get("values")
            if times is None or values is None or len(times) != len(values):
                raise err(f"{where}.values", "times and values must be arrays of the same length")
            if any(b <= a for a, b in zip(times, times[1:])):
                raise err(f"{where}.times", f"must be strictly increasing, got {list(times)}")
        out.append(CommandSpec(**kw))
    return tuple(out)


def _law(contact: ContactSpec, soil: Soil | None, err, model: ModelSpec | None = None) -> ContactLaw:
    params = dict(contact.params)
    if model is not None:   # [model] grousers reach a law that has them, unless [contact.params] set them
        from contact_laws.base import get_law
        try:
            names = {f.name for f in dataclasses.fields(get_law(contact.law))}
        except ParameterError:
            names = set()
        for k in ("grouser_height", "grouser_count"):
            if getattr(model, k) is not None and k in names:
                params.setdefault(k, getattr(model, k))
    try:
        return make_law(contact.law, params, soil)
    except ParameterError as exc:
        problem = str(exc)[len(exc.field) + 2:]
        if exc.field == "law":
            raise err("contact.law", problem) from None
        if exc.field == "soil":
            raise err("soil", f"{problem} (give [soil] preset, file or the soil keys)") from None
        if exc.field == "params":
            raise err("contact.params", problem) from None
        raise err(f"contact.params.{exc.field}", problem) from None


MAX_STEPS = 1e15  # steps a time span may count (an int for the run loop; ~1e5 years at 1 ms)


def _check_step_counts(sim: SimSpec, record: RecordSpec, testbed: TestbedSpec | None, err) -> None:
    """Every span the run counts in steps of sim.dt: a finite, countable number of steps."""
    spans = [("sim.duration", sim.duration), ("record.dt", record.dt)]
    if testbed is not None:
        spans += [("testbed.max_time", testbed.max_time), ("testbed.window", testbed.window)]
    for name, span in spans:
        if span is not None and not (span / sim.dt <= MAX_STEPS):
            raise err("sim.dt" if name == "sim.duration" else name,
                      f"{name} / sim.dt = {span / sim.dt:.3g} steps, more than {MAX_STEPS:.0e}")


def scenario_from_dict(raw: Mapping[str, Any], file: str = "<scenario>",
                       base_dir: str | None = None) -> Scenario:
    """Validate a parsed scenario table (``file`` names it in errors; paths relative to
    ``base_dir``, default the file's directory)."""
    raw = copy.deepcopy(dict(raw))
    base_dir = base_dir if base_dir is not None else os.path.dirname(os.path.abspath(file))

    def err(field_name: str, problem: str) -> ScenarioError:
        return ScenarioError(file, field_name, problem)

    for k in raw:
        if k not in TOP_KEYS:
            raise err(k, f"unknown key (known: {', '.join(TOP_KEYS)})")
    name = raw.get("name")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.\-]+", name or ""):
        raise err("name", "required: a string of letters, digits, '_', '-', '.'"
                          + ("" if name is None else f", got {name!r}"))
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise err("description", f"must be a string, got {_type_name(description)}")
    for sec in ("model", "terrain", "contact", "sim"):
        if sec not in raw:
            raise err(sec, f"missing table [{sec}]")
    model = ModelSpec(**_table(ModelSpec, raw["model"], "model", base_dir, err))
    terrain = _terrain(raw["terrain"], err, base_dir)
    soil = _soil(raw["soil"], err, base_dir, file) if "soil" in raw else SoilSpec()
    contact = ContactSpec(**_table(ContactSpec, raw["contact"], "contact", base_dir, err))
    sim = SimSpec(**_table(SimSpec, raw["sim"], "sim", base_dir, err))
    initial = InitialSpec(**_table(InitialSpec, raw.get("initial", {}), "initial", base_dir, err))
    commands = _commands(raw.get("commands", []), err, base_dir)
    testbed = (TestbedSpec(**_table(TestbedSpec, raw["testbed"], "testbed", base_dir, err))
               if "testbed" in raw else None)
    record = RecordSpec(**_table(RecordSpec, raw.get("record", {}), "record", base_dir, err))
    if record.every is not None and record.dt is not None:
        raise err("record", "give either every or dt, not both")
    if sim.dt > sim.duration:
        raise err("sim.dt", f"must be <= sim.duration ({sim.duration:g} s), got {sim.dt:g}")
    _check_step_counts(sim, record, testbed, err)
    if testbed is not None and testbed.min_time > testbed.max_time:
        raise err("testbed.min_time", f"must be <= max_time ({testbed.max_time:g} s)")
    law = _law(contact, soil.soil, err, model)
    scn = Scenario(file, name, description, model, terrain, soil, contact, sim, initial, commands,
                   testbed, record, law, raw)
    make_terrain(scn)  # a height map is read and checked now, not at the first step
    return scn


# ------------------------------------------------------------------------------- overrides
def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML literal if it parses as one, else the string itself."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _split_key(dotted: str) -> list[str | int]:
    parts: list[str | int] = []
    for piece in re.sub(r"\[(\d+)\]", r".\1", dotted).split("."):
        if not piece:
            raise ValueError("empty component")
        parts.append(int(piece) if piece.isdigit() else piece)
    return parts


def apply_override(raw: dict, assignment: str, file: str = "<scenario>") -> None:
    """Apply one ``KEY=VALUE`` to the parsed TOML ``raw`` in place (dotted keys, list indices)."""
    if "=" not in assignment:
        raise ScenarioError(file, f"--set {assignment}", "expected KEY=VALUE")
    dotted, text = assignment.split("=", 1)
    dotted = dotted.strip()
    try:
        parts = _split_key(dotted)
    except ValueError:
        raise ScenarioError(file, f"--set {dotted}", "not a dotted key (e.g. sim.dt)") from None
    node: Any = raw
    for i, part in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        node = _descend(node, part, nxt, file, dotted)
    last = parts[-1]
    if isinstance(node, list):
        if not isinstance(last, int) or last >= len(node):
            raise ScenarioError(file, f"--set {dotted}", f"no entry {last} (array of {len(node)})")
        node[last] = parse_value(text)
    elif isinstance(node, dict):
        node[str(last)] = parse_value(text)
    else:
        raise ScenarioError(file, f"--set {dotted}", "its parent is not a table")


def _descend(node: Any, part: str | int, nxt: str | int, file: str, dotted: str) -> Any:
    if isinstance(node, list):
        if not isinstance(part, int) or part >= len(node):
            raise ScenarioError(file, f"--set {dotted}", f"no entry {part} (array of {len(node)})")
        return node[part]
    if not isinstance(node, dict):
        raise ScenarioError(file, f"--set {dotted}", "its parent is not a table")
    key_ = str(part)
    if key_ not in node:
        node[key_] = {}  # --set creates missing tables; unknown keys are caught by validation
    return node[key_]


def load_scenario(path: str | os.PathLike, overrides: Sequence[str] = (),
                  law: str | None = None) -> Scenario:
    """Read, override and validate a scenario file (see the module docstring)."""
    from .fileio import InputError, max_bytes, read_text

    path = os.fspath(path)
    try:
        raw = tomllib.loads(read_text(path, "file", max_bytes("scenario")))
    except InputError as exc:
        raise ScenarioError(path, "file", exc.problem) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(path, "toml", f"invalid TOML ({exc})") from None
    except RecursionError:  # deeply nested arrays
        raise ScenarioError(path, "toml", "invalid TOML (nested too deeply)") from None
    if law is not None:
        raw["contact"] = {"law": law}
    for ov in overrides:
        apply_override(raw, ov, path)
    return scenario_from_dict(raw, path)


# -------------------------------------------------------------------------------- building
def _reprefix(exc: Exception, data_file: str, file: str, default_field: str) -> ScenarioError:
    """Turn a ModelError/TerrainError "<data file>: <field>: <problem>" into a ScenarioError
    naming the scenario file, the scenario field, and the data file inside the problem."""
    msg = str(exc)
    if msg.startswith(data_file + ": "):
        msg = msg[len(data_file) + 2:]
    field_name, problem = default_field, msg
    m = re.match(r"([a-z_]+(?:\.[a-z_]+)*): (.*)", msg, re.S)
    if m and m.group(1) in ("terrain.file", "terrain.spacing", "model.urdf", "wheels", "mimic",
                            "model.forward", "model.packages", "model.xacro_args"):
        field_name = {"wheels": "model.wheels", "mimic": "model.urdf"}.get(m.group(1), m.group(1))
        problem = m.group(2)
    return ScenarioError(file, field_name, f"{data_file}: {problem}")


def make_terrain(scn: Scenario):
    """The scenario's terrain: its base surface, with the deformable layer over it if asked."""
    base = _base_terrain(scn)
    t = scn.terrain
    if not t.deformable:
        return base
    from .deformable import DeformableTerrain, TerrainSpecError, initial_from_trace

    soil = scn.soil.soil
    repose = (math.radians(t.repose_angle_deg) if t.repose_angle_deg is not None
              else (soil.friction_angle if soil is not None else math.radians(30.0)))
    initial, source = (), ""
    if t.from_trace:
        try:
            initial = initial_from_trace(t.from_trace, t.cell)
        except TerrainSpecError as exc:
            raise ScenarioError(scn.file, "terrain.from_trace", str(exc)) from None
        source = t.from_trace
    kw = {}
    if soil is not None:
        kw = {"unload_k0": soil.unload_k0, "unload_A_u": soil.unload_A_u}
    return DeformableTerrain(base, t.cell, tuple(t.extent), t.flow_fraction, repose,
                             avalanche_iterations=t.avalanche_iterations,
                             avalanche_every=t.avalanche_every,
                             snapshots=t.snapshots, initial=initial,
                             source=source, **kw)


def _check_cell(scn: Scenario, model) -> None:
    """A wheel's patch, rims and margins must fit 7 tiles of 16 cells (rover_sim.deformable)."""
    cell = scn.terrain.cell
    span = max(2.0 * (w.radius + w.width / 2.0) for w in model.wheels) + 10.0 * cell
    if span / cell > 7 * 16:
        raise ScenarioError(scn.file, "terrain.cell", f"{cell:g} m cells are too small for these "
                            f"wheels (a patch spans {span / cell:.0f} cells, at most 112): use "
                            f"cell >= {span / 102:.3g} m")


def _base_terrain(scn: Scenario):
    from .terrain import Flat, HeightMap, Rough, Slope, TerrainError

    t = scn.terrain
    if t.kind == "flat":
        return Flat(t.z0)
    if t.kind == "slope":
        return Slope(math.radians(t.angle_deg), math.radians(t.heading_deg), t.z0)
    if t.kind == "rough":
        return Rough(t.rms, t.wavelength_min, t.wavelength_max, t.modes, t.seed)
    try:
        return HeightMap.from_file(t.file, t.spacing, t.origin, t.height_scale)
    except TerrainError as exc:
        raise _reprefix(exc, t.file, scn.file, "terrain.file") from None


def build_model(scn: Scenario):
    """The RoverModel of the scenario, with the wheel radius/width overrides applied."""
    from .model import ModelError, load_rover

    ms = scn.model
    try:
        model = load_rover(ms.urdf, ms.floating, list(ms.wheels) if ms.wheels else None,
                           wheel_radius=ms.wheel_radius, wheel_width=ms.wheel_width,
                           xacro_args=ms.xacro_args, packages=ms.packages, forward=ms.forward)
    except ModelError as exc:
        raise _reprefix(exc, ms.urdf, scn.file, "model.urdf") from None
    except (KeyError, ValueError, TypeError, AttributeError, IndexError) as exc:
        # the XML walk: a <joint> without <child>, a radius that is no number or is missing ...
        text = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise ScenarioError(scn.file, "model.urdf", f"{ms.urdf}: malformed URDF "
                            f"({type(exc).__name__}: {text})") from None
    if ms.wheels:
        found = {w.name for w in model.wheels}
        for entry in ms.wheels:
            link = entry if isinstance(entry, str) else entry["link"]
            if link not in found:
                raise ScenarioError(scn.file, "model.wheels", f"'{link}' is not the child link of "
                                    f"a joint in {ms.urdf}")
    _check_wheel_sizes(scn, model)
    return model


def _check_wheel_sizes(scn: Scenario, model) -> None:
    """A radius or width that is no positive finite number is bad input, named here; left to
    the step it would show up as a divergence with the wrong advice."""
    for w in model.wheels:
        for what, value in (("radius", w.radius), ("width", w.width)):
            if not (math.isfinite(value) and value > 0.0):
                key_ = f"model.wheel_{what}"
                given = getattr(scn.model, f"wheel_{what}") is not None
                where = key_ if given else "model.urdf"
                src = "" if given else f"{scn.model.urdf}: link '{w.name}': collision cylinder "
                raise ScenarioError(scn.file, where, f"{src}{what} must be a positive finite "
                                    f"number, got {value!r}" + ("" if given else
                                    f" (or give {key_} in the scenario)"))


# Bounds of the plausible, with what they come from: beyond them a value is almost surely a slip
# of units (mm for m, a factor of 100) and the run, though it goes, answers nothing real.
G_MAX = 30.0       # m/s²: Jupiter's 24.8 is the strongest surface gravity of a planet
R_MIN, R_MAX = 0.01, 2.0   # m: micro-rover wheels ~2 cm, the Apollo LRV 0.41 m, mining trucks 2 m
STEPS_MAX_PLAUSIBLE = 1e10  # steps: ~6 days at 50 µs per step


def implausible(scn: Scenario, model) -> str:
    """One line naming the values far outside any planetary body or rover (gravity, wheel
    radius, initial sinkage), or "" when all are plausible; the run goes on (a warning).
    ``model`` None: the scenario's wheel_radius, if any, stands for the wheels."""
    out = []
    g = scn.sim.gravity
    if g > G_MAX:
        out.append(f"sim.gravity = {g:g} m/s² is beyond any planet's (Jupiter 24.8, Earth 9.81)")
    wheels = ([(w.name, w.radius) for w in model.wheels] if model is not None else
              [("wheel", scn.model.wheel_radius)] if scn.model.wheel_radius is not None else [])
    radii = [r for _, r in wheels]
    for name, r in wheels:
        if not (R_MIN <= r <= R_MAX):
            out.append(f"wheel '{name}' radius {r:g} m is outside {R_MIN:g}–{R_MAX:g} m "
                       "(a unit slip?)")
            break
    if radii and abs(scn.initial.sink) > min(radii):
        out.append(f"initial.sink = {scn.initial.sink:g} m is more than the wheel radius "
                   f"({min(radii):g} m)")
    if scn.n_steps > STEPS_MAX_PLAUSIBLE:
        out.append(f"sim.duration / sim.dt = {scn.n_steps:.3g} steps (days of computing at tens "
                   "of µs per step)")
    return "implausible: " + "; ".join(out) if out else ""


def _wheel_centres(model) -> np.ndarray:
    """Wheel centres in the base frame at the neutral configuration (for left/right groups)."""
    return model.wheel_centres(model.neutral())[0]


def _forward_spin(model) -> np.ndarray:
    """+1 where a positive spin rolls the wheel forward, −1 where it rolls back (the model's
    command signs, rover_sim.model)."""
    return np.array([getattr(w, "sign", 1.0) for w in model.wheels])


def joint_groups(model) -> dict[str, tuple[str, ...]]:
    """The named joint groups a command may use (sides from the model's forward direction)."""
    wheels = tuple(w.joint for w in model.wheels)
    steer = tuple(j for j in model.joint_index if "steer" in j and j != "root_joint")
    return {"wheels": wheels,
            "left_wheels": tuple(w.joint for w in model.wheels if w.side == "left"),
            "right_wheels": tuple(w.joint for w in model.wheels if w.side == "right"),
            "steering": steer}


def _resolve_joints(scn: Scenario, model, where: str, joints, groups) -> tuple[str, ...]:
    if isinstance(joints, str):
        if joints in groups:
            if not groups[joints]:
                raise ScenarioError(scn.file, where, f"group '{joints}' is empty for this model")
            return groups[joints]
        joints = (joints,)
    movable = [j for j in model.joint_index if j != "root_joint"]
    for j in joints:
        if j not in movable:
            raise ScenarioError(scn.file, where, f"unknown joint or group '{j}' (groups: "
                                f"{', '.join(JOINT_GROUPS)}; joints: {', '.join(movable)})")
    return tuple(joints)


def _schedule(c: CommandSpec):
    from .actuation import Schedule

    if c.value is not None:
        return Schedule.constant(c.value)
    return Schedule(tuple(c.times), tuple(c.values))


def rig_speeds(speed: float, slip: float, r: float) -> tuple[float, float]:
    """Carriage speed v [m/s] and wheel spin ω [rad/s] that realise Wong's slip ``slip``.

    The carriage runs at ``speed`` V and the wheel spin follows from the slip definition:
    driving (0 ≤ s < 1): ``s = (rω − v)/(rω)`` ⇒ ``ω = V / (r (1 − s))``; skid (s < 0):
    ``s = (rω − v)/v`` ⇒ ``ω = V (1 + s) / r`` (s = −1: locked wheel).  At s = 1 the wheel spins
    in place: the carriage stands (v = 0) and the rim speed ``r ω`` is V.
    """
    if slip >= 1.0:
        return 0.0, speed / r
    if slip >= 0.0:
        return speed, speed / (r * (1.0 - slip))
    return speed, speed * (1.0 + slip) / r


def _testbed_commands(scn: Scenario, model, terrain) -> tuple[list, dict]:
    import pinocchio as pin

    from .actuation import JointCommand, Schedule

    tb = scn.testbed
    names = [w.joint for w in model.wheels]
    wheel_joint = tb.wheel_joint
    if wheel_joint is None:
        if len(names) != 1:
            raise ScenarioError(scn.file, "testbed.wheel_joint", f"the rig has {len(names)} wheels "
                                f"({', '.join(names)}): name one")
        wheel_joint = names[0]
    if wheel_joint not in names:
        raise ScenarioError(scn.file, "testbed.wheel_joint", f"'{wheel_joint}' is not a wheel joint "
                            f"(wheels: {', '.join(names)})")
    for k in ("carriage_joint", "vertical_joint"):
        if getattr(tb, k) not in model.joint_index:
            raise ScenarioError(scn.file, f"testbed.{k}", f"no joint '{getattr(tb, k)}' in "
                                f"{scn.model.urdf}")
    wheel = model.wheels[names.index(wheel_joint)]
    v, omega = rig_speeds(tb.speed, tb.slip, wheel.radius)
    data = model.pin_model.createData()
    pin.computeSubtreeMasses(model.pin_model, data)
    m_side = float(data.mass[model.pin_model.getJointId(tb.vertical_joint)])
    W_own = m_side * scn.sim.gravity
    load = tb.load_N if tb.load_N is not None else W_own
    extra = W_own - load  # positive pushes up (the vertical joint's axis is +z)
    cmds = [JointCommand("velocity", (tb.carriage_joint,), Schedule.constant(v)),
            JointCommand("velocity", (wheel_joint,), Schedule.constant(omega))]
    if extra != 0.0:
        cmds.append(JointCommand("torque", (tb.vertical_joint,), Schedule.constant(extra)))
    rig = dict(carriage_joint=tb.carriage_joint, vertical_joint=tb.vertical_joint,
               wheel_joint=wheel_joint, wheel_index=names.index(wheel_joint), v=v, omega=omega,
               slip=tb.slip, load_N=load, own_weight_N=W_own, extra_force_N=extra,
               radius=wheel.radius, width=wheel.width)
    return cmds, rig


def _commands_for(scn: Scenario, model) -> list:
    from .actuation import JointCommand

    groups = joint_groups(model)
    cmds, named = [], set()
    for i, c in enumerate(scn.commands):
        joints = _resolve_joints(scn, model, f"commands[{i}].joints", c.joints, groups)
        dup = named.intersection(joints)
        if dup:
            raise ScenarioError(scn.file, f"commands[{i}].joints", f"joint(s) {', '.join(sorted(dup))} "
                                "already driven by an earlier command")
        named.update(joints)
        cmds.append(JointCommand(c.kind, joints, _schedule(c), c.gain, c.limit))
    return cmds, named


def _initial_state(scn: Scenario, model, terrain, rig) -> tuple[np.ndarray, np.ndarray]:
    from .simulate import place_on_terrain

    ini = scn.initial
    for j in ini.joints:
        if j not in model.joint_index or j == "root_joint":
            raise ScenarioError(scn.file, f"initial.joints.{j}", f"no such joint in {scn.model.urdf}")
    q = place_on_terrain(model, terrain, ini.x, ini.y, math.radians(ini.yaw_deg), dict(ini.joints),
                         ini.sink)
    v = np.zeros(model.nv)
    if model.floating:
        v[0:3] = ini.speed * np.asarray(model.forward)  # free-flyer velocity is in the base frame
        for w, sign in zip(model.wheels, _forward_spin(model)):
            v[w.iv] = sign * ini.speed / w.radius
    if rig is not None:
        q[model.iq(rig["vertical_joint"])] -= _rim_gap(model, terrain, q, rig["wheel_index"]) + ini.sink
        v[model.iv(rig["carriage_joint"])] = rig["v"]
        v[model.iv(rig["wheel_joint"])] = rig["omega"] * model.wheels[rig["wheel_index"]].sign
    return q, v


def _rim_gap(model, terrain, q, i: int) -> float:
    """Height of wheel i's lowest rim point above the surface (fixed-base rig, vertical axle)."""
    p = model.wheel_centres(q)[0][i]
    w = model.wheels[i]
    return float(p[2] - w.radius - terrain.height(np.array([p[0]]), np.array([p[1]]))[0])


def build(scn: Scenario, slip: float | None = None):
    """The :class:`~rover_sim.run.Run` of a scenario: the simulator, the initial state, the
    commands, the test-bed rig, the step count and the recording plan.

    ``slip`` replaces ``[testbed] slip`` (the sweep)."""
    from .actuation import JointCommand, Schedule
    from .run import Run
    from .simulator import Simulator

    if slip is not None:
        if scn.testbed is None:
            raise ScenarioError(scn.file, "testbed", "missing: a slip sweep needs the [testbed] table")
        if not (-1.0 <= slip <= 1.0):
            raise ScenarioError(scn.file, "testbed.slip", f"must be in [-1, 1], got {slip!r}")
        scn = dataclasses.replace(scn, testbed=dataclasses.replace(scn.testbed, slip=float(slip)))
    model = build_model(scn)
    terrain = make_terrain(scn)
    if scn.terrain.deformable:
        _check_cell(scn, model)
    cmds, named = _commands_for(scn, model)
    rig = None
    if scn.testbed is not None:
        rig_cmds, rig = _testbed_commands(scn, model, terrain)
        clash = named.intersection(j for c in rig_cmds for j in c.joints)
        if clash:
            raise ScenarioError(scn.file, "commands", f"joint(s) {', '.join(sorted(clash))} are "
                                "driven by [testbed]")
        cmds += rig_cmds
        named.update(j for c in rig_cmds for j in c.joints)
    modes = _joint_modes(scn, model)
    steer = set(joint_groups(model)["steering"])
    for j in model.joint_index:  # steering not commanded, and joints the scenario holds: held
        held = modes.get(j, "held" if j in steer else "passive") == "held"
        if held and j not in named and j != "root_joint":
            cmds.append(JointCommand("hold", (j,), Schedule.constant(scn.initial.joints.get(j, 0.0))))
    from .body_contact import BodyContactParams
    ms = scn.model
    sim = Simulator(model, terrain, scn.law, cmds, h=scn.sim.dt, gravity=scn.sim.gravity,
                    baumgarte=scn.sim.baumgarte, v_max=scn.sim.v_max, joint_modes=modes,
                    body_contact=(BodyContactParams(ms.body_mu, ms.body_stiffness, ms.body_damping)
                                  if ms.body_contact else False))
    q0, v0 = _initial_state(scn, model, terrain, rig)
    from .body_contact import clear_of_terrain
    q0, _ = clear_of_terrain(sim, q0)   # no body shape starts below the surface
    return Run(sim, q0, v0, scn.n_steps, scn.record_every, 0.0, tuple(cmds), rig, scn)


def _joint_modes(scn: Scenario, model) -> dict[str, str]:
    """``[model] joints``, checked: known joint names, modes passive | held | free."""
    from .body_contact import JOINT_MODES
    for j, mode in scn.model.joints.items():
        if j not in model.joint_index or j == "root_joint":
            raise ScenarioError(scn.file, f"model.joints.{j}", f"no such joint in {scn.model.urdf}")
        if mode not in JOINT_MODES:
            raise ScenarioError(scn.file, f"model.joints.{j}",
                                f"unknown '{mode}' (one of {', '.join(JOINT_MODES)})")
    return dict(scn.model.joints)


# ---------------------------------------------------------------------------------- schema
def schema_text() -> str:
    """Every table and key with its type, default, unit and doc (``rover-sim schema``)."""
    lines = ["name = <string>   required: names the run", "description = <string>   optional", ""]
    for sec, cls in SECTIONS.items():
        lines.append(f"[[{sec}]]" if sec == "commands" else f"[{sec}]")
        if sec == "soil":
            lines.append("  (any soil-file key inline: n, k_c, k_phi, cohesion, friction_angle_deg, "
                         "K, c1, c2, n1, n2, n_beta, density, K_y, name, source, notes, [extras])")
        for name, f in _keys(cls).items():
            m = f.metadata
            kind = m["kind"] if isinstance(m["kind"], str) else m["kind"].__name__
            default = ("required" if f.default is MISSING and f.default_factory is MISSING
                       else repr(f.default if f.default is not MISSING else f.default_factory()))
            unit = f" [{m['unit']}]" if m["unit"] else ""
            lines.append(f"  {name:<16} {kind:<11} {default:<18} {m['doc']}{unit}")
        if sec == "terrain":
            for kind_, keys_ in TERRAIN_KEYS.items():
                lines.append(f"    kind {kind_!r} reads: {', '.join(sorted(keys_))}")
        lines.append("")
    return "\n".join(lines)
