"""The bundled robots (runtime/robot/robots/): where their numbers come from, the Table I motor's
sizing, and the validation of [motors] tables (sbtwr.robot.motors)."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from sbtwr import run
from sbtwr.core.errors import InputError
from sbtwr.results import metrics
from sbtwr.robot import motors, params
from sbtwr.scenario import scenarios

RPM = 2 * math.pi / 60
KG_MM = 9.80665e-3  # N m per kg mm


def robot(name: str) -> dict:
    return tomllib.loads((motors.ROBOT_DIR / f"{name}.toml").read_text())


def test_bundled_robots_load():
    for name in ("hobby", "table1"):
        p = params.load(motors.ROBOT_DIR / f"{name}.toml")
        m = motors.load(name)
        assert p.vector().shape == (len(params.names()),) and m is not None
        assert m.vector().shape == (len(motors.layout()),) and p.motors == m
        assert p["rotor_inertia"] == m["rotor_inertia"] and p["gear_ratio"] == m["gear_ratio"]
    # the robot file is Table I's body with its motors (and so its rotors)
    t1 = params.load(motors.ROBOT_DIR / "table1.toml")
    assert t1.replace(rotor_inertia=0.0, gear_ratio=1.0).values == params.table_i().values


def test_hobby_body_from_its_components():
    data = robot("hobby")
    est, par = data["estimate"], data["parameters"]
    mass = sum(c["mass"] for c in est["body"])
    centre = sum(c["mass"] * np.array(c["centre"]) for c in est["body"]) / mass
    inertia = np.zeros(3)
    for c in est["body"]:
        sx, sy, sz = c["size"]
        d = np.array(c["centre"]) - centre
        inertia += c["mass"] / 12 * np.array([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2])
        inertia += c["mass"] * np.array([d[1]**2 + d[2]**2, d[0]**2 + d[2]**2,
                                         d[0]**2 + d[1]**2])
    np.testing.assert_allclose(centre[:2], 0.0, atol=1e-12)  # symmetric: on the axle's normal
    w = est["wheel"]
    mw = w["hub_mass"] + w["tyre_mass"]
    ring = w["tyre_mass"] * (w["tyre_inner_radius"]**2 + w["tyre_outer_radius"]**2)
    iwa = w["hub_mass"] * w["hub_radius"]**2 / 2 + ring / 2
    iwd = w["hub_mass"] * w["hub_radius"]**2 / 4 + ring / 4 + mw * w["width"]**2 / 12
    computed = {"Mb": mass, "cz": centre[2], "Ixx": inertia[0], "Iyy": inertia[1],
                "Izz": inertia[2], "Mw": mw, "Iwa": iwa, "Iwd": iwd,
                "R": w["tyre_outer_radius"]}
    for k, v in computed.items():
        assert par[k] == pytest.approx(v, rel=5e-3), k


def test_hobby_motor_from_its_datasheet():
    data = robot("hobby")
    src, mot = data["source"], data["motors"]
    v, n = src["rated_voltage_V"], src["gear_ratio"]
    assert mot["gear_ratio"] == n and mot["voltage_max"] == v
    r = v / src["stall_current_A"]
    ke = (v - r * src["no_load_current_A"]) / (n * src["no_load_speed_rpm"] * RPM)
    assert mot["resistance"] == pytest.approx(r, rel=5e-3)
    assert mot["back_emf_constant"] == pytest.approx(ke, rel=5e-3)
    assert mot["torque_constant"] == mot["back_emf_constant"]
    assert mot["coulomb"] == pytest.approx(n * mot["torque_constant"] * src["no_load_current_A"],
                                           rel=5e-3)
    m = motors.load("hobby")
    assert m.no_load_speed() == pytest.approx(src["no_load_speed_rpm"] * RPM, rel=5e-3)
    # The documented residuals against the figures not used in the fit.
    nk = n * m["torque_constant"]
    tau_eff = src["max_efficiency_torque_kg_mm"] * KG_MM
    i_eff = (tau_eff + m["coulomb"]) / nk
    speed_eff = (v - m["resistance"] * i_eff) / (n * m["back_emf_constant"]) / RPM
    assert i_eff / src["max_efficiency_current_A"] - 1 == pytest.approx(-0.067, abs=0.01)
    assert speed_eff / src["max_efficiency_speed_rpm"] - 1 == pytest.approx(0.062, abs=0.01)
    stall = nk * src["stall_current_A"] - m["coulomb"]
    assert stall / (src["stall_torque_kg_mm"] * KG_MM) - 1 == pytest.approx(0.29, abs=0.01)
    # within the current limit the model is near the datasheet's torque-current line
    slope = tau_eff / (src["max_efficiency_current_A"] - src["no_load_current_A"])
    at_limit = slope * (m["current_max"] - src["no_load_current_A"])
    assert m.stall_torque() / at_limit - 1 == pytest.approx(0.10, abs=0.01)


def test_table1_motor_meets_its_sizing():
    data = robot("table1")
    req, m, p = data["sizing"], motors.load("table1"), params.table_i()
    assert m["voltage_max"] == req["supply_V"]
    n, kt, ke, r = (m[k] for k in ("gear_ratio", "torque_constant", "back_emf_constant",
                                   "resistance"))
    assert m.no_load_speed() * p["R"] >= req["top_speed_m_s"]
    assert m.stall_torque() >= 1.4 * req["peak_torque_Nm"]  # current-limited, friction off
    i_peak = (req["peak_torque_Nm"] + m["coulomb"]) / (n * kt)
    v_peak = r * i_peak + ke * n * req["design_rate_rad_s"]
    assert v_peak <= req["voltage_headroom"] * m["voltage_max"]
    hold = p["Mb"] * p["g"] * p["cz"] * math.sin(req["hold_tilt_rad"]) / 2
    assert hold == pytest.approx(14.3, abs=0.05)
    i_hold = (hold + m["coulomb"]) / (n * kt)
    assert i_hold < 0.25 * m["current_max"] and r * i_hold**2 < 5.0  # W per winding


def test_table1_sizing_covers_the_scenarios():
    """What the bundled scenarios ask of the torque-input model stays within [sizing]."""
    req = robot("table1")["sizing"]
    for name in ("line", "circle", "figure8"):
        sc = scenarios.load(name)
        res = run.run_scenario(sc)
        assert not res.fell
        R, b = sc.plant["R"], sc.plant["b"]
        x = res.x
        w = np.abs(np.column_stack([(x[:, 5] + b * x[:, 6]) / R - x[:, 4],
                                    (x[:, 5] - b * x[:, 6]) / R - x[:, 4]]))
        assert w.max() < req["design_rate_rad_s"], name
        assert metrics.metrics(res, sc.sim.dt)["max_abs_torque_nm"] <= req["peak_torque_Nm"]
        assert np.max(np.abs(x[:, 3])) < req["hold_tilt_rad"], name


# --- validation -------------------------------------------------------------------------------

GOOD = {"resistance": 2.4, "torque_constant": 0.018, "gear_ratio": 30.0, "rotor_inertia": 1.1e-6,
        "voltage_max": 12.0, "current_max": 3.0}


def test_defaults_and_layout():
    m = motors.validate(GOOD)
    assert m["back_emf_constant"] == 0.018  # defaults to torque_constant
    assert m["inductance"] == 0.0 and m["viscous"] == 0.0 and m["coulomb"] == 0.0
    assert not m.inductive
    assert m["coulomb_speed"] == 0.05
    assert [r["name"] for r in motors.layout()] == [k for k, _ in m.values]
    assert [k for k, _ in m.rotor] == ["gear_ratio", "rotor_inertia"]  # p's entries
    assert motors.keys() == ("resistance", "torque_constant", "back_emf_constant", "gear_ratio",
                             "rotor_inertia", "inductance", "voltage_max", "current_max",
                             "viscous", "coulomb")
    assert motors.validate({**GOOD, "inductance": 1e-3}).inductive
    assert motors.validate(GOOD, coulomb_speed=0.2)["coulomb_speed"] == 0.2


@pytest.mark.parametrize(("change", "needle"), [
    ({"resistance": -1.0}, "motors.resistance = -1.0: must be a number > 0 [ohm]"),
    ({"gear_ratio": 0}, "motors.gear_ratio = 0: must be a number != 0"),
    ({"viscous": -0.1}, "motors.viscous = -0.1: must be a number >= 0 [N m s/rad]"),
    ({"inductance": True}, "motors.inductance = True: must be a number >= 0 [H]"),
    ({"current_max": "3 A"}, "motors.current_max = '3 A': must be a number > 0 [A]"),
    ({"coulomb": float("nan")}, "motors.coulomb = nan: not finite: must be a number >= 0 [N m]"),
    ({"gearratio": 30}, "motors.gearratio = 30: unknown key; did you mean 'gear_ratio'? "
                        "allowed: resistance"),
    ({"coulomb_speed": 0.1}, "motors.coulomb_speed = 0.1: unknown key"),
])
def test_bad_tables_name_file_field_value_and_rule(change, needle):
    with pytest.raises(motors.MotorError) as err:
        motors.validate({**GOOD, **change}, "robot.toml")
    msg = str(err.value)
    assert isinstance(err.value, InputError)
    assert msg.startswith("robot.toml: ") and needle in msg and "\n" not in msg


def test_missing_keys_and_every_problem_at_once():
    raw = {k: v for k, v in GOOD.items() if k != "torque_constant"}
    raw["resistance"] = -2.0
    with pytest.raises(motors.MotorError) as err:
        motors.validate(raw, "robot.toml")
    msg = str(err.value)
    assert "motors.torque_constant is missing: required" in msg
    assert "motors.resistance = -2.0" in msg and "\n" not in msg
    with pytest.raises(motors.MotorError, match=r"coulomb_speed = -1\.0"):
        motors.validate(GOOD, "robot.toml", coulomb_speed=-1.0)


def test_files(tmp_path):
    no_motors = tmp_path / "plain.toml"
    no_motors.write_text("[parameters]\nR = 0.2\n")
    assert motors.load(no_motors) is None  # torque actuation
    bad = tmp_path / "bad.toml"
    bad.write_text("[motors]\nresistance = 0.0\n")
    with pytest.raises(motors.MotorError, match=r"bad\.toml:2: motors\.resistance = 0\.0"):
        motors.load(bad)
    with pytest.raises(motors.MotorError, match="does not exist"):
        motors.load(tmp_path / "missing.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[motors\n")
    with pytest.raises(motors.MotorError, match="not valid TOML"):
        motors.load(broken)
    scalar = tmp_path / "scalar.toml"
    scalar.write_text("motors = 3\n")
    with pytest.raises(motors.MotorError, match="motors = 3: must be a table"):
        motors.load(scalar)
