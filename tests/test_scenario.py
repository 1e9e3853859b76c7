"""Scenario schema, overrides and building (rover_sim.scenario), without the command line."""
from __future__ import annotations

import json
import math
import pathlib
import shutil

import numpy as np
import pytest

from rover_sim.scenario import (ScenarioError, apply_override, build, joint_groups, load_scenario,
                                parse_value, rig_speeds, scenario_from_dict, schema_text,
                                build_model, SECTIONS)

ROOT = pathlib.Path(__file__).resolve().parent.parent
SCN = ROOT / "scenarios"
TESTBED = SCN / "single_wheel_slip_sweep.toml"
FLAT = SCN / "rocker_bogie_flat_sand.toml"
SKID = SCN / "four_wheel_skid_turn.toml"
URDF = ROOT / "models" / "urdf"


def minimal(**sections) -> dict:
    raw = {"name": "t", "model": {"urdf": str(URDF / "rocker_bogie.urdf")},
           "terrain": {"kind": "flat"}, "soil": {"preset": "dry_sand"},
           "contact": {"law": "visco_elastic"}, "sim": {"dt": 1e-3, "duration": 0.1}}
    raw.update(sections)
    return raw


def err_of(raw, file="f.toml") -> ScenarioError:
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(raw, file)
    return exc.value


@pytest.mark.parametrize("path", sorted(SCN.glob("*.toml")), ids=lambda p: p.stem)
def test_every_scenario_loads_and_builds(path):
    scn = load_scenario(path)
    assert scn.name == path.stem  # the name is the file's
    json.dumps(scn.as_dict())  # meta-ready
    run_ = build(scn)
    sim, q0, v0 = run_.sim, run_.q0, run_.v0
    assert q0.shape == (sim.model.nq,) and v0.shape == (sim.model.nv,)
    assert scn.description


# ------------------------------------------------------------------------------ overrides
def test_parse_value_toml_literals_then_strings():
    assert parse_value("1e-3") == 1e-3 and parse_value("3") == 3 and parse_value("true") is True
    assert parse_value("[0.1, 0.2]") == [0.1, 0.2] and parse_value('"x y"') == "x y"
    assert parse_value("dry_sand") == "dry_sand" and parse_value("a b") == "a b"


def test_override_dotted_keys_and_indices():
    raw = minimal(commands=[{"kind": "speed", "value": 1.0}, {"kind": "hold", "value": 0.0}])
    apply_override(raw, "sim.dt=2e-3")
    apply_override(raw, "commands.0.value=1.5")
    apply_override(raw, "commands[1].joints=steering")
    apply_override(raw, "contact.params.k_n=2e5")  # creates the table
    apply_override(raw, "initial.joints.left_rocker_joint=0.05")
    scn = scenario_from_dict(raw)
    assert scn.sim.dt == 2e-3 and scn.commands[0].value == 1.5
    assert scn.commands[1].joints == "steering"
    assert scn.law.k_n == 2e5 and scn.initial.joints == {"left_rocker_joint": 0.05}


@pytest.mark.parametrize("bad, field", [("sim.dt", "--set sim.dt"), ("commands.3.value=1", "--set commands.3.value"),
                                        ("sim..dt=1", "--set sim..dt"), ("name.x=1", "--set name.x")])
def test_override_errors(bad, field):
    raw = minimal(commands=[{"kind": "speed", "value": 1.0}])
    with pytest.raises(ScenarioError) as exc:
        apply_override(raw, bad, "f.toml")
    assert str(exc.value).startswith(f"f.toml: {field}:")


def test_law_swap_keeps_soil_and_drops_params(tmp_path):
    text = TESTBED.read_text().replace("[contact]\nlaw = \"bekker\"",
                                       "[contact]\nlaw = \"bekker\"\n[contact.params]\nrear_ratio = 0.3")
    p = tmp_path / "s.toml"
    p.write_text(text.replace('"../models/', f'"{ROOT}/models/'))
    assert load_scenario(p).law.rear_ratio == 0.3
    from contact_laws import available_laws
    other = "elastoplastic" if "elastoplastic" in available_laws() else "bekker"
    scn = load_scenario(p, law=other)
    assert scn.law.name == other and scn.contact.params == {} and scn.law.rear_ratio == 0.0
    assert scn.law.soil.name == "azimi_2013"
    scn = load_scenario(p, ["contact.params.mu=0.3"], law="coulomb")  # --law first, then --set
    assert scn.law.mu == 0.3


def test_paths_are_relative_to_the_scenario_file(tmp_path):
    d = tmp_path / "deep" / "er"
    d.mkdir(parents=True)
    shutil.copy(SCN / "rocker_bogie_step_obstacle.toml", d / "s.toml")
    with pytest.raises(ScenarioError) as exc:  # neither ../models nor data/ exist next to it
        load_scenario(d / "s.toml")
    assert "terrain.file" in str(exc.value) or "model.urdf" in str(exc.value)
    shutil.copytree(SCN / "data", d / "data")
    (d.parent / "models").symlink_to(ROOT / "models")
    scn = load_scenario(d / "s.toml")
    assert scn.terrain.file == str(d / "data" / "step_8cm.npy")
    assert scn.model.urdf == str(d.parent / "models" / "urdf" / "rocker_bogie.urdf")


# ------------------------------------------------------------------------------ validation
@pytest.mark.parametrize("mutate, field, words", [
    (lambda r: r.update(extra=1), "extra", "unknown key"),
    (lambda r: r["sim"].update(dt=0), "sim.dt", "(0, 1]"),
    (lambda r: r["sim"].update(dt="fast"), "sim.dt", "number"),
    (lambda r: r["sim"].update(duration=True), "sim.duration", "number"),
    (lambda r: r["sim"].pop("duration"), "sim.duration", "missing"),
    (lambda r: r.pop("terrain"), "terrain", "missing"),
    (lambda r: r.update(name="a b"), "name", "letters"),
    (lambda r: r["terrain"].update(angle_deg=10.0), "terrain.angle_deg", "kind 'flat'"),
    (lambda r: r["terrain"].update(kind="lava"), "terrain.kind", "flat, slope, rough, heightmap"),
    (lambda r: r.update(terrain={"kind": "heightmap", "file": "x.npy"}), "terrain.spacing", "missing"),
    (lambda r: r.update(terrain={"kind": "rough", "wavelength_min": 5.0, "wavelength_max": 1.0}),
     "terrain.wavelength_min", "wavelength_max"),
    (lambda r: r["soil"].update(preset="mud"), "soil.preset", "dry_sand"),
    (lambda r: r["soil"].update(K=-1.0), "soil.K", ""),
    (lambda r: r["soil"].update(colour="red"), "soil.colour", "unknown"),
    (lambda r: r.pop("soil") and r["contact"].update(law="bekker"), "soil", "needs a soil"),
    (lambda r: r["contact"].update(law="warp"), "contact.law", "available"),
    (lambda r: r["contact"].update(params={"k_n": -1.0}), "contact.params.k_n", ""),
    (lambda r: r["contact"].update(params={"stiffness": 1.0}), "contact.params.stiffness", "unknown"),
    (lambda r: r.update(commands=[{"kind": "spin", "value": 1.0}]), "commands[0].kind", "speed"),
    (lambda r: r.update(commands=[{"kind": "speed"}]), "commands[0]", "value"),
    (lambda r: r.update(commands=[{"kind": "speed", "value": 1.0, "times": [0.0]}]), "commands[0]", "either"),
    (lambda r: r.update(commands=[{"kind": "speed", "times": [0.0, 1.0], "values": [1.0]}]),
     "commands[0].values", "same length"),
    (lambda r: r.update(commands=[{"kind": "speed", "times": [1.0, 0.5], "values": [1.0, 2.0]}]),
     "commands[0].times", "increasing"),
    (lambda r: r.update(commands={"kind": "speed"}), "commands", "array of tables"),
    (lambda r: r.update(testbed={"slip": -1.5}), "testbed.slip", "[-1, 1]"),
    (lambda r: r.update(testbed={"min_time": 5.0, "max_time": 1.0}), "testbed.min_time", "max_time"),
    (lambda r: r.update(record={"every": 2, "dt": 0.1}), "record", "either"),
    (lambda r: r.update(record={"every": 0}), "record.every", ">= 1"),
    (lambda r: r["model"].update(wheel_radius=-0.1), "model.wheel_radius", "> 0"),
    (lambda r: r["model"].update(wheels="left"), "model.wheels", "array of strings"),
    (lambda r: r.update(initial={"joints": {"left_rocker_joint": "up"}}), "initial.joints.left_rocker_joint", "number"),
])
def test_validation_names_file_and_field(mutate, field, words):
    raw = minimal()
    mutate(raw)
    e = err_of(raw)
    assert str(e).startswith(f"f.toml: {field}: "), str(e)
    assert words in e.problem, str(e)
    assert "\n" not in str(e)


@pytest.mark.parametrize("mutate, field, words", [
    (lambda r: r.update(commands=[{"kind": "speed", "joints": ["warp_drive"], "value": 1.0}]),
     "commands[0].joints", "unknown joint"),
    (lambda r: r.update(commands=[{"kind": "speed", "value": 1.0},
                                  {"kind": "torque", "joints": ["left_front_wheel_joint"], "value": 1.0}]),
     "commands[1].joints", "already driven"),
    (lambda r: r.update(initial={"joints": {"nope": 0.1}}), "initial.joints.nope", "no such joint"),
    (lambda r: r["model"].update(wheels=["chassis_top"]), "model.wheels", ""),
    (lambda r: r.update(testbed={}), "testbed.wheel_joint", "6 wheels"),
])
def test_model_dependent_errors_at_build(mutate, field, words):
    raw = minimal()
    mutate(raw)
    with pytest.raises(ScenarioError) as exc:
        build(scenario_from_dict(raw, "f.toml"))
    assert str(exc.value).startswith(f"f.toml: {field}: "), str(exc.value)
    assert words in exc.value.problem


def test_soil_file_errors_name_the_soil_file(tmp_path):
    (tmp_path / "soil.toml").write_text("n = 1.0\nk_c = 0\nk_phi = 1e6\ncohesion = 0\nK = 0.01\n")
    raw = minimal(soil={"file": "soil.toml"})
    e = err_of(raw, str(tmp_path / "s.toml"))
    assert e.field == "soil.file" and "friction_angle_deg" in e.problem and "soil.toml" in e.problem


def test_schema_documents_every_key():
    text = schema_text()
    for sec, cls in SECTIONS.items():
        for f in cls.__dataclass_fields__.values():
            if not f.metadata.get("internal"):
                assert f.metadata["doc"], (sec, f.name)
                assert f"  {f.name} " in text, (sec, f.name)


# -------------------------------------------------------------------------------- building
def test_rig_speeds_convention():
    r, V = 0.15, 0.1
    assert rig_speeds(V, 0.0, r) == (V, pytest.approx(V / r))
    v, w = rig_speeds(V, 0.2, r)
    assert v == V and (r * w - v) / (r * w) == pytest.approx(0.2)     # driving: s = (rω − v)/rω
    v, w = rig_speeds(V, -0.3, r)
    assert (r * w - v) / v == pytest.approx(-0.3)                      # skid: s = (rω − v)/v
    assert rig_speeds(V, -1.0, r) == (V, 0.0)                          # locked wheel
    assert rig_speeds(V, 1.0, r) == (0.0, pytest.approx(V / r))        # spinning in place


def test_testbed_load_force_and_initial_state():
    scn = load_scenario(TESTBED, ["testbed.load_N=250", "testbed.slip=0.25"])
    run_ = build(scn)
    sim, q0, v0 = run_.sim, run_.q0, run_.v0
    rig = run_.rig
    assert rig["own_weight_N"] == pytest.approx(16.8 * 9.81)
    assert rig["extra_force_N"] == pytest.approx(16.8 * 9.81 - 250.0)  # pushes the wheel down
    torque = [c for c in run_.commands if c.kind == "torque"]
    assert torque[0].joints == ("vertical_joint",) and torque[0].value(0.0) == pytest.approx(rig["extra_force_N"])
    m = sim.model
    assert v0[m.iv("carriage_joint")] == 0.1
    assert v0[m.iv("wheel_joint")] == pytest.approx(0.1 / (0.15 * 0.75))
    assert q0[m.iq("vertical_joint")] == pytest.approx(0.0, abs=1e-12)  # rim touching the ground
    # a smaller wheel is lowered to touch the ground
    scn = load_scenario(TESTBED, ["model.wheel_radius=0.1", "model.wheel_width=0.2", "initial.sink=0.01"])
    run_ = build(scn)
    sim, q0, _ = run_.sim, run_.q0, run_.v0
    assert sim.model.wheels[0].radius == 0.1 and sim.model.wheels[0].width == 0.2
    assert sim.contact.r[0] == 0.1
    assert q0[sim.model.iq("vertical_joint")] == pytest.approx(-0.05 - 0.01)


def test_slip_argument_of_build():
    scn = load_scenario(TESTBED)
    run_ = build(scn, slip=0.5)
    sim, _, _ = run_.sim, run_.q0, run_.v0
    assert run_.rig["slip"] == 0.5 and scn.testbed.slip == 0.2  # the scenario is untouched
    with pytest.raises(ScenarioError):
        build(scn, slip=1.2)


def test_steering_held_unless_commanded():
    run_ = build(load_scenario(FLAT))
    sim, _, _ = run_.sim, run_.q0, run_.v0
    holds = {c.joints[0]: c for c in run_.commands if c.kind == "hold"}
    assert set(holds) == {"left_front_steer_joint", "left_rear_steer_joint",
                          "right_front_steer_joint", "right_rear_steer_joint"}
    raw = minimal(commands=[{"kind": "torque", "joints": ["left_front_steer_joint"], "value": 0.0},
                            {"kind": "hold", "joints": ["left_rear_steer_joint"], "value": 0.2}])
    run_ = build(scenario_from_dict(raw))
    sim, _, _ = run_.sim, run_.q0, run_.v0
    kinds = {j: c.kind for c in run_.commands for j in c.joints}
    assert kinds["left_front_steer_joint"] == "torque"          # left free by the scenario
    assert kinds["left_rear_steer_joint"] == "hold"
    held = [c for c in run_.commands if c.joints == ("left_rear_steer_joint",)]
    assert held[0].value(0.0) == 0.2 and len(held) == 1
    assert kinds["right_front_steer_joint"] == "hold"           # the default


def test_joint_groups_left_right():
    model = build_model(load_scenario(SKID))
    g = joint_groups(model)
    assert set(g["left_wheels"]) == {"front_left_wheel_joint", "rear_left_wheel_joint"}
    assert set(g["right_wheels"]) == {"front_right_wheel_joint", "rear_right_wheel_joint"}
    assert g["steering"] == ()
    run_ = build(load_scenario(SKID))
    sim, _, _ = run_.sim, run_.q0, run_.v0
    speeds = {j: c.value(10.0) for c in run_.commands for j in c.joints}
    assert speeds["front_left_wheel_joint"] == 1.0 and speeds["rear_right_wheel_joint"] == 3.0


def test_initial_pose_and_speed_on_a_slope():
    scn = load_scenario(SCN / "rocker_bogie_slope_20deg.toml",
                        ["initial.speed=0.2", "initial.x=1.0", "initial.yaw_deg=90"])
    run_ = build(scn)
    sim, q0, v0 = run_.sim, run_.q0, run_.v0
    import pinocchio as pin
    R = pin.Quaternion(q0[3:7]).matrix()
    n = np.array([-math.sin(math.radians(20)), 0.0, math.cos(math.radians(20))])
    np.testing.assert_allclose(R[:, 2], n, atol=1e-12)  # base normal to the slope
    assert R[1, 0] == pytest.approx(1.0, abs=1e-12)     # heading +y
    assert q0[0] == 1.0 and v0[0] == 0.2
    assert v0[sim.model.wheels[0].iv] == pytest.approx(0.2 / 0.125)


def test_record_every():
    assert load_scenario(FLAT).record_every == 10
    assert load_scenario(FLAT, ["record.dt=0.0001"]).record_every == 1
    raw = minimal(record={"every": 3})
    assert scenario_from_dict(raw).record_every == 3
