"""The closed loop through the motors (issue #11): the user path (``sbtwr simulate`` on the
bundled hobby_* scenarios, scenario keys, errors), the loop's physics (with the motor terms
vanishing it is the torque loop; the limits hold), the rotor-aware controller, the SIL loop with
the C controller, output stage and plant equal to the compiled CasADi loop."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sbtwr import cli, run
from sbtwr.control import controllers
from sbtwr.core.errors import InputError
from sbtwr.host_c.sil_motors import SilMotorLoop
from sbtwr.robot import motors, params
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop, MotorDrive, SimConfig

pytestmark = pytest.mark.tools("cc")  # the compiled loop and the SIL loop build C on the host

STEPS = 3000
TABLE1 = str(motors.ROBOT_DIR / "table1.toml")


def _blind(tmp_path) -> str:
    """The hobby robot's file with the rotor inertia removed: a controller blind to it."""
    text = (motors.ROBOT_DIR / "hobby.toml").read_text()
    out = tmp_path / "hobby_blind.toml"
    out.write_text("\n".join("rotor_inertia = 0.0" if ln.startswith("rotor_inertia =") else ln
                             for ln in text.splitlines()))
    return str(out)


@pytest.mark.parametrize("scenario", ["hobby_line", "hobby_circle", "hobby_figure8"])
@pytest.mark.parametrize("kind", ["smc", "fbfn"])
def test_hobby_robot_meets_targets_through_its_motors(tmp_path, capsys, scenario, kind):
    """The user path: `sbtwr simulate` on the bundled voltage scenarios meets the targets, with
    the motor metrics and series written (the command in this process, as test_cli runs it:
    a new interpreter each time cost more than the run; `python -m sbtwr` is test_cli's)."""
    out = tmp_path / "o"
    code = cli.main(["simulate", "--scenario", scenario, "--controller", kind, "--out",
                     str(out), "--no-plots"])
    stdout, stderr = capsys.readouterr()
    assert code == 0, stderr + stdout
    m = json.loads((out / "metrics.json").read_text())
    m = m.get("data", m)
    assert m["verdict"] == "met"
    assert 0 < m["peak_current_a"] <= 3.0 + 1e-9 and 0 < m["peak_voltage_v"] <= 12.0
    assert 0 < m["peak_duty"] <= 1.0 and 0.0 <= m["saturated_fraction"] <= 1.0
    assert m["electrical_energy_j"] > 0  # the gearbox friction is paid for


def test_a_controller_blind_to_the_rotors_falls_on_the_figure_eight(tmp_path):
    """The finding behind p's rotor entries: told rotor_inertia = 0, both controllers fall on
    the hobby figure-eight through the motors; with the rotors in their model they meet it."""
    blind = _blind(tmp_path)
    for kind in ("smc", "fbfn"):
        sc = scenarios.load("hobby_figure8", {"controller.parameters": blind})
        assert sc.controller_params["rotor_inertia"] == 0.0
        assert run.run_scenario(sc, kind).verdict == "fell"
        assert run.run_scenario("hobby_figure8", kind).verdict == "met"


@pytest.mark.parametrize("scenario", ["line", "circle", "figure8"])
def test_table1_robot_meets_targets_through_its_sized_motors(scenario):
    sc = scenarios.load(scenario, {"plant.parameters": TABLE1, "controller.parameters": TABLE1,
                                   "controller.output": "voltage", "simulation.substeps": 4})
    assert sc.sim.inductive  # the Table I motor has 0.5 mH
    for kind in ("smc", "fbfn"):
        r = run.run_scenario(sc, kind)
        assert r.verdict == "met", (scenario, kind, r.metrics)
        assert r.metrics["peak_current_a"] <= 20.0 + 1e-6


def test_ideal_motors_are_the_torque_loop():
    """No rotors, no friction, limits out of reach, L = 0: the output stage inverts the motor
    exactly at each sample, so only the back-EMF's change within a period separates the two
    loops: the difference scales with k^2 (k_t = k_e = k), 100 times smaller for k / 10."""
    p = params.load("hobby").replace(rotor_inertia=0.0).vector()
    m = motors.load("hobby")
    idx = {str(r["name"]): i for i, r in enumerate(motors.layout())}
    sc = scenarios.load("figure8")
    ctl = controllers.load("smc")
    tmax = min(50.0, m.stall_torque())
    g = ctl.gains({**dict(sc.gains), "tau_max": tmax})
    ref = sc.reference_samples()[:STEPS + 1]
    torque = ClosedLoop(ctl, SimConfig(torque_limit=tmax)).run(sc.x0, ref, p, p, g)
    volt = ClosedLoop(ctl, SimConfig(output="voltage"))
    diffs = []
    for k in (m["torque_constant"], m["torque_constant"] / 10):
        mv = m.vector().copy()
        for name in ("coulomb", "viscous", "inductance"):
            mv[idx[name]] = 0.0
        mv[idx["voltage_max"]] = mv[idx["current_max"]] = 1e6
        mv[idx["torque_constant"]] = mv[idx["back_emf_constant"]] = k
        ideal = volt.run(sc.x0, ref, p, p, g, drive=MotorDrive(mv, mv, 1e6))
        assert ideal.status == torque.status == "completed"
        diffs.append(np.abs(ideal.x - torque.x).max() / np.abs(torque.x[:, 3:]).max())
        tau = ideal.motor[:, 6:8]
        assert np.sqrt(np.mean((tau - ideal.u) ** 2)) < 0.05 * np.abs(ideal.u).max()
        assert not ideal.motor[:, 8].any()  # never saturated
    assert diffs[0] < 0.1 and diffs[1] < 1e-3, diffs
    assert 50 < diffs[0] / diffs[1] < 200, diffs


def test_limits_hold_in_the_loop():
    """Through the Table I robot's motors (L = 0.5 mH, currents as states) the voltages and
    currents stay within the limits, and the motor torque follows the command."""
    sc = scenarios.load("figure8", {"plant.parameters": TABLE1, "controller.parameters": TABLE1,
                                    "controller.output": "voltage", "simulation.substeps": 8})
    ctl = controllers.load("smc")
    m = sc.plant.motors
    ref = sc.reference_samples()[:STEPS + 1]
    r = ClosedLoop(ctl, sc.sim).run(sc.x0, ref, sc.plant.vector(), sc.controller_params.vector(),
                                    run.gains_for(sc, "smc"), drive=sc.drive)
    assert r.status == "completed"
    V, i, tau = r.motor[:, 0:2], r.motor[:, 4:6], r.motor[:, 6:8]
    assert np.abs(V).max() <= m["voltage_max"] and np.abs(i).max() <= m["current_max"]
    assert np.sqrt(np.mean((tau - r.u) ** 2)) < 0.02 * np.abs(r.u).max()


def test_saturation_is_seen():
    """A sagging supply (6 V instead of 12 V) on the figure-eight: the output stage hits the
    voltage limit, the metrics say how often."""
    r = run.run_scenario(scenarios.load("hobby_figure8", {"controller.supply": 4.0}), "smc")
    assert r.metrics["saturated_fraction"] > 0.0
    assert r.metrics["peak_voltage_v"] <= 4.0 + 1e-12 and r.metrics["peak_duty"] <= 1.0


@pytest.mark.parametrize("kind", ["smc", "fbfn"])
def test_sil_voltage_loop_equals_the_compiled_loop(kind):
    """The C controller, output stage and plant (double) reproduce the CasADi loop."""
    sc = scenarios.load("hobby_figure8")
    ctl = controllers.load(kind)
    g = run.gains_for(sc, kind)
    th = controllers.initial_theta(ctl) if ctl.adaptive else None
    ref = sc.reference_samples()[:STEPS + 1]
    args = (sc.x0, ref, sc.plant.vector(), sc.controller_params.vector(), g, th)
    a = ClosedLoop(ctl, sc.sim).run(*args, drive=sc.drive)
    b = SilMotorLoop(kind, sc.sim).run(*args, drive=sc.drive)
    assert a.status == b.status == "completed"
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.motor, a.motor, rtol=0, atol=1e-9)
    f = SilMotorLoop(kind, sc.sim, real="float").run(*args, drive=sc.drive)
    assert f.status == "completed" and np.abs(f.x - a.x).max() < 1e-4


@pytest.mark.parametrize(("changes", "needle"), [
    ({"controller.output": "voltage"},
     "controller.output = 'voltage': needs a [motors] table in plant.parameters = 'table1'"),
    ({"controller.output": "volts"}, "controller.output = 'volts': did you mean 'voltage'?"),
    ({"controller.friction_compensation": 1.5}, "controller.friction_compensation = 1.5"),
    ({"controller.supply": -1.0}, "controller.supply = -1.0: must be a number > 0"),
    ({"simulation.coulomb_speed": 0.0}, "simulation.coulomb_speed = 0.0: must be a number > 0"),
])
def test_scenario_errors_are_one_line(changes, needle):
    with pytest.raises(InputError) as err:
        scenarios.load("line", changes)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_voltage_needs_motors_on_both_sides_and_no_extra_friction():
    with pytest.raises(InputError, match=r"controller.parameters = 'table1'"):
        scenarios.load("hobby_line", {"controller.parameters": "table1"})
    with pytest.raises(InputError, match=r"plant.friction = 0.1: with controller.output"):
        scenarios.load("hobby_line", {"plant.friction": 0.1})


def test_motors_table_in_parameter_files(tmp_path):
    """params.load reads [motors]: the rotor entries go to p, the rest to the motor set;
    [parameters] may not repeat them; errors name the file and field in one line."""
    h = params.load("hobby")
    assert h.motors is not None and h["rotor_inertia"] == h.motors["rotor_inertia"] == 3.8e-6
    assert h["gear_ratio"] == 30.0
    assert params.load(TABLE1)["rotor_inertia"] == 2.2e-4
    assert params.table_i()["rotor_inertia"] == 0.0 and params.table_i().motors is None
    scaled = h.scaled({"rotor_inertia": 1.2})
    assert scaled.motors["rotor_inertia"] == pytest.approx(scaled["rotor_inertia"])
    text = (motors.ROBOT_DIR / "hobby.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("resistance = 2.18", "resistance = -2.18"))
    with pytest.raises(params.ParameterError, match=r"bad\.toml:\d+: motors\.resistance = -2\.18"):
        params.load(bad)
    dup = tmp_path / "dup.toml"
    dup.write_text(text.replace("g = 9.81 ", "g = 9.81\ngear_ratio = 30.0 "))
    with pytest.raises(params.ParameterError, match=r"parameters\.gear_ratio = 30\.0: set it "
                                                    r"in \[motors\]"):
        params.load(dup)
    typo = tmp_path / "typo.toml"
    typo.write_text(text.replace("inductance = 0.0", "inductanse = 0.0"))
    with pytest.raises(params.ParameterError, match=r"motors\.inductanse = 0\.0: unknown key; "
                                                    r"did you mean 'inductance'\?"):
        params.load(typo)
    # no [motors]: the rotor entries may be given for torque actuators with known rotors
    plain = tmp_path / "plain.toml"
    body = {k: v for k, v in params.table_i().as_dict().items()}
    body["rotor_inertia"] = 1e-4
    plain.write_text("[parameters]\n" + "\n".join(f"{k} = {v!r}" for k, v in body.items()))
    assert params.load(plain)["rotor_inertia"] == 1e-4


def test_invariant_rates_through_the_scenario():
    """rates = "invariant": the lambda gains follow rho on the controller's model (fbfn_rates)
    and differ between the robots; an explicit lambda gain is kept."""
    lam = {}
    for name in ("figure8", "hobby_figure8"):
        sc = scenarios.load(name, {"controller.kind": "fbfn", "controller.rates": "invariant"})
        ctl = controllers.load("fbfn")
        g = run.gains_for(sc)
        lam[name] = g[ctl.gain_names.index("lambda_Wp")]
        sc2 = scenarios.load(name, {"controller.kind": "fbfn", "controller.rates": "invariant",
                                    "controller.gains.lambda_Wp": 0.5})
        assert run.gains_for(sc2)[ctl.gain_names.index("lambda_Wp")] == 0.5
    assert lam["figure8"] / lam["hobby_figure8"] > 1e3
