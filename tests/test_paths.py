"""Waypoint paths, turning in place, references from Python, and the feasibility check."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sbtwr.results.metrics import metrics, position_error
from sbtwr.robot import params
from sbtwr.run import check_feasible, run_scenario
from sbtwr.scenario import feasibility, scenarios
from sbtwr.scenario.references import (
    ReferenceSpecError,
    check_consistency,
    from_function,
    from_points,
    make_reference,
)

ROOT = Path(__file__).resolve().parent.parent
SLALOM = np.loadtxt(ROOT / "runtime" / "scenario" / "bundled" / "slalom.csv", delimiter=",",
                    skiprows=1)
THREE_POINT = [[0.0, 0.0], [0.8, 0.25], [1.3, 0.9], [1.0, 0.0], [0.2, 0.6], [-1.0, 0.6]]
PATHS = {
    "slalom": from_points(SLALOM, 0.6),
    "slalom_backwards": from_points(SLALOM, -0.6, a_max=0.3, a_lat=0.6),
    "three_point_turn": from_points(THREE_POINT, 0.4, ramp=2.0),
    "closed": from_points([[0, 0], [3, 0], [3, 2], [0, 2]], 0.5, closed=True, v_max=0.4),
    "two_points": from_points([[0, 0], [1, 1]], 0.3),
    "turn": make_reference({"shape": "turn", "angle": -2.0, "rate": 0.6, "ramp": 1.5,
                            "start": [1.0, 2.0], "heading": 0.5}),
}


def _times(ref, step=1e-3):
    return np.arange(-0.5, ref.end_time + 2.0, step)


@pytest.mark.parametrize("name", PATHS)
def test_pose_follows_the_rates(name):
    """x_r_dot = v_r cos theta_r, y_r_dot = v_r sin theta_r, theta_r_dot = omega_r and the
    rates' own derivatives, by central differences over the whole path and the hold."""
    ref = PATHS[name]
    t = np.linspace(0.0, ref.end_time + 1.0, 4001)
    check_consistency(ref.sample, t, name, h=1e-5)
    r, rp, rm = ref.sample(t), ref.sample(t + 1e-5), ref.sample(t - 1e-5)
    d = (rp - rm) / 2e-5
    np.testing.assert_allclose(d[:, 0], r[:, 3] * np.cos(r[:, 2]), atol=1e-6)
    np.testing.assert_allclose(d[:, 1], r[:, 3] * np.sin(r[:, 2]), atol=1e-6)
    np.testing.assert_allclose(d[:, 2], r[:, 4], atol=1e-5)
    np.testing.assert_allclose(d[:, 3], r[:, 5], atol=1e-5)
    np.testing.assert_allclose(d[:, 4], r[:, 6], atol=2e-5)


@pytest.mark.parametrize("name", PATHS)
def test_rates_are_continuous(name):
    """v_r, omega_r, vdot_r, omegadot_r (and the pose) have no jump: the largest change over
    a step h shrinks with h (a jump would not), also at every segment start (cusps), at every
    waypoint and at the end."""
    ref = PATHS[name]
    t = _times(ref, 2e-3)
    special = [0.0, ref.end_time]
    for sg in getattr(ref, "segments", ()):
        special += [sg.t0, sg.t0 + sg.motion.duration, sg.t0 + sg.motion.tau]
    t = np.sort(np.concatenate([t, special]))
    jumps = []
    for h in (1e-4, 1e-6):
        jumps.append(np.max(np.abs(ref.sample(t + h) - ref.sample(t - h)), axis=0))
    assert np.all(jumps[1] <= 0.03 * jumps[0] + 1e-9), (jumps[0], jumps[1])


@pytest.mark.parametrize("name", [n for n in PATHS if n != "turn"])
def test_profile_limits_and_rest_to_rest(name):
    ref = PATHS[name]
    spec = dict(ref.spec)
    t = _times(ref)
    r = ref.sample(t)
    cruise = min(abs(spec["speed"]), spec.get("v_max", np.inf))
    a_max = spec.get("a_max", feasibility.default_accel(params.table_i().vector()))
    a_lat = spec.get("a_lat", a_max)
    assert np.max(np.abs(r[:, 3])) <= cruise * (1 + 1e-9)
    assert np.max(np.abs(r[:, 5])) <= a_max * (1 + 1e-6)
    assert np.max(np.abs(r[:, 3] * r[:, 4])) <= a_lat * (1 + 1e-3)  # v^2 kappa = v omega
    assert np.max(np.abs(r[:, 3])) > 0.5 * cruise
    # at rest (v, omega, their rates) before the start and from the end on, at the end point
    for k in (0, -1):
        assert np.all(np.abs(r[k, 3:]) < 1e-12)
    hold = t >= ref.end_time
    pts = np.asarray(dict(ref.spec)["points"], dtype=float)
    end = pts[0] if spec.get("closed") else pts[-1]
    np.testing.assert_allclose(r[hold][:, :2], np.tile(end, (hold.sum(), 1)), atol=1e-9)
    assert np.ptp(r[hold][:, 2]) == 0.0
    # passes through every point
    for p in pts:
        assert np.min(np.hypot(r[:, 0] - p[0], r[:, 1] - p[1])) < 2e-3


def test_backwards_faces_against_the_travel():
    fwd, back = from_points(SLALOM, 0.6), PATHS["slalom_backwards"]
    rb = back.sample(np.linspace(0.5, back.end_time - 0.5, 500))
    assert np.all(rb[:, 3] < 0)
    # the robot's heading is the path's tangent + pi: motion opposite to where it faces
    sf = fwd.sample(0.0)
    assert back.sample(0.0)[2] == pytest.approx(sf[2] + np.pi)
    assert np.allclose(back.sample(back.end_time)[:2], SLALOM[-1])


def test_three_point_turn_has_two_cusps():
    ref = PATHS["three_point_turn"]
    assert [sg.sign for sg in ref.segments] == [1.0, -1.0, 1.0]
    for sg in ref.segments[1:]:
        before, after = ref.sample(sg.t0 - 1e-7), ref.sample(sg.t0 + 1e-7)
        assert abs(after[2] - before[2]) < 1e-6  # heading continuous through the cusp
        assert abs(before[3]) < 1e-9 and abs(after[3]) < 1e-9
    r = ref.sample(_times(ref))
    assert r[:, 3].min() < -0.3 and r[:, 3].max() > 0.3
    assert np.cos(ref.sample(ref.end_time)[2]) < -0.99  # turned round


def test_turn_in_place():
    ref = PATHS["turn"]
    r = ref.sample(_times(ref))
    assert np.all(r[:, 3] == 0) and np.all(r[:, 5] == 0)
    np.testing.assert_allclose(r[:, :2], np.tile([1.0, 2.0], (len(r), 1)))
    assert r[-1, 2] == pytest.approx(0.5 - 2.0)
    assert np.max(np.abs(r[:, 4])) == pytest.approx(0.6, rel=1e-3)


def test_default_acceleration_follows_the_model():
    p = params.table_i()
    a = feasibility.default_accel(p.vector())
    assert a == pytest.approx(feasibility.steady_accel(0.1, p.vector()))
    assert a == pytest.approx(0.443, abs=1e-3)
    heavy = p.scaled({"Mb": 1.5, "cz": 1.5}).vector()
    assert feasibility.default_accel(heavy) != pytest.approx(a, rel=1e-3)
    ref = from_points(SLALOM, 0.6, params=heavy)
    r = ref.sample(_times(ref))
    assert np.max(np.abs(r[:, 5])) <= feasibility.default_accel(heavy) * (1 + 1e-6)


def test_from_points_is_the_scenario_table():
    spec = {"shape": "waypoints", "points": THREE_POINT, "speed": 0.4, "ramp": 2.0}
    t = np.linspace(0, 20, 777)
    np.testing.assert_array_equal(make_reference(spec).sample(t), PATHS["three_point_turn"]
                                  .sample(t))


def test_csv_relative_to_the_scenario(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "p.csv").write_text("y, x\n0, 0\n0.5, 2\n-0.5, 4\n")
    f = tmp_path / "s.toml"
    f.write_text('duration = 1.0\n[reference]\nshape = "waypoints"\nfile = "sub/p.csv"\n'
                 "speed = 0.4\n")
    ref = scenarios.load(f).reference
    assert np.allclose(ref.sample(ref.end_time)[:2], [4.0, -0.5])


@pytest.mark.parametrize(
    ("csv_text", "needle"),
    [
        ("a,b\n1,2\n", "must name columns x and y"),
        ("x,y\n0,0\n1,one\n", "line 3"),
        ("x,y\n0,0\n", "1 point(s)"),
        ("x,y\n0,0\n0,0\n1,0\n", "points 0 and 1 coincide"),
    ],
)
def test_bad_csv_is_named(tmp_path, csv_text, needle):
    (tmp_path / "p.csv").write_text(csv_text)
    f = tmp_path / "s.toml"
    f.write_text('duration = 1.0\n[reference]\nshape = "waypoints"\nfile = "p.csv"\nspeed = 1\n')
    with pytest.raises(scenarios.ScenarioError) as err:
        scenarios.load(f)
    assert needle in str(err.value) and str(f) in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ({"shape": "waypoints", "speed": 1.0}, "points = [[x, y], ...] or file"),
        ({"shape": "waypoints", "points": [[0, 0], [1, 0]], "file": "a.csv", "speed": 1},
         "one of the two"),
        ({"shape": "waypoints", "points": [[0, 0], [1, 0]], "speed": 0}, "speed = 0 must not"),
        ({"shape": "waypoints", "points": [[0, 0], [1, 0]], "speed": 1, "ramp": 0},
         "ramp = 0.0 must be > 0"),
        ({"shape": "waypoints", "points": [[0, 0], [1]], "speed": 1}, "list of [x, y] pairs"),
        ({"shape": "waypoints", "points": [[0, 0], [1, float("nan")]], "speed": 1},
         "point 1 = [1.0, nan] must be finite"),
        ({"shape": "waypoints", "points": [[0, 0], [1e162, 0]], "speed": 1},
         "point 1 = [1e+162, 0.0] must be finite, each coordinate of magnitude at most 1e+06 m"),
        ({"shape": "waypoints", "points": [[0, 0], [1, 0]], "speed": 10**400},
         "speed = 1000000000"),
        ({"shape": "turn", "angle": 1.0, "rate": 1.0, "ramp": 1.6e7},
         "ramp = 16000000.0 must be a finite number of magnitude at most 1e+06"),
        ({"shape": "line", "speed": 1.0, "start": [0, 2**70]},
         "start = [0, 1180591620717411303424] must be [x, y] in metres"),
        ({"shape": "waypoints", "points": [[0, 0], [1, 0]], "speed": 1, "a_max": -1},
         "a_max = -1 must be positive"),
        ({"shape": "waypoints", "points": [[0, 0], [1, 0]], "speed": 1, "closed": 1},
         "closed = 1 must be true or false"),
        ({"shape": "waypoints", "points": [[0, 0], [2, 0], [1, 0.5]], "speed": 1,
          "closed": True}, "cannot turn back"),
        ({"shape": "waypoints", "points": [[0, 0], [1, 0]], "speed": 1, "radius": 2},
         "unknown key(s) radius for shape 'waypoints'"),
        ({"shape": "turn", "angle": 1.0}, "missing 'rate'"),
        ({"shape": "turn", "angle": 0.0, "rate": 1.0}, "angle = 0.0 must not be 0"),
        ({"shape": "line", "speed": 0.5, "radius": 2}, "unknown key(s) radius"),
    ],
)
def test_bad_path_specs(spec, needle):
    with pytest.raises(ReferenceSpecError) as err:
        make_reference(spec)
    assert needle in str(err.value), str(err.value)


def _circle_rows(t):
    """The built-in circle (radius 2, 0.5 m/s, 3 s ramp) written as a callable."""
    return make_reference({"shape": "circle", "radius": 2.0, "speed": 0.5}).sample(t)


def test_from_function_takes_a_consistent_callable():
    ref = from_function(_circle_rows, duration=20.0, name="my_circle")
    t = np.linspace(0, 20, 301)
    np.testing.assert_array_equal(ref.sample(t), _circle_rows(t))
    assert ref.end_time == 20.0


@pytest.mark.parametrize(
    ("fn", "needle"),
    [
        (lambda t: np.zeros((t.size, 6)), "returned shape"),
        (lambda t: np.full((t.size, 7), np.nan), "must be finite"),
        (lambda t: _circle_rows(t) * np.array([1, 1, 1, -1, 1, -1, 1]), "but v_r "),
        (lambda t: _circle_rows(t) * np.array([1, 1, 1, 1, 2, 1, 2]), "omega_r"),
        (lambda t: _circle_rows(t) * np.array([1, 1, 1, 1, 1, 0, 1]), "vdot_r"),
        ("not a function", "not callable"),
    ],
)
def test_from_function_refuses_bad_callables(fn, needle):
    with pytest.raises(ReferenceSpecError) as err:
        from_function(fn, duration=10.0)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_function_reference_runs_through_a_scenario():
    sc = scenarios.load("circle").with_changes(
        reference=from_function(_circle_rows, name="circle_fn"), duration=5.0)
    base = scenarios.load("circle").with_changes(duration=5.0)
    np.testing.assert_allclose(run_scenario(sc).x, run_scenario(base).x, rtol=0, atol=1e-12)


# --- feasibility -----------------------------------------------------------------------------

def _scenario(tmp_path, body: str, name: str = "s.toml") -> Path:
    f = tmp_path / name
    f.write_text("duration = 20.0\n" + body)
    return f


def test_the_8_m_s_circle_is_refused(tmp_path):
    f = _scenario(tmp_path, '[reference]\nshape = "circle"\nradius = 2.0\nspeed = 8.0\n')
    sc = scenarios.load(f)
    with pytest.raises(feasibility.FeasibilityError) as err:
        run_scenario(sc)
    msg = str(err.value)
    assert "\n" not in msg and str(f) in msg
    assert "needs a steady tilt of 0.9" in msg and "the limit is 0.2 rad" in msg
    assert "at t = 1.3" in msg and "--allow-infeasible" in msg
    # run anyway: it falls, as the check said
    m = metrics(run_scenario(sc, allow_infeasible=True), sc.sim.dt)
    assert m["status"] == "fell"


def test_too_much_torque_is_refused(tmp_path):
    """A corner too sharp for the speed (waypoints with a lateral limit far above the default:
    a wiggle taken fast needs a yaw acceleration kappa' v^2 no torque gives) and a turn in
    place too quick for the torque limit are refused naming the place, the need and the limit;
    the scenario key runs them anyway."""
    g = _scenario(tmp_path, '[reference]\nshape = "waypoints"\nspeed = 1.5\na_lat = 1000.0\n'
                  "points = [[0, 0], [1.5, 0], [1.7, 0.15], [1.9, 0], [3.5, 0]]\n", "w.toml")
    with pytest.raises(feasibility.FeasibilityError,
                       match=r"near point \d \[.*\] of points.* need tau_[rl] = \d+\.\d N m; "
                             r"the limit is 50 N m"):
        check_feasible(scenarios.load(g))
    f = _scenario(tmp_path, '[reference]\nshape = "turn"\nangle = 6.0\nrate = 10.0\n'
                  "ramp = 0.2\n")
    with pytest.raises(feasibility.FeasibilityError,
                       match=r"omega_r_dot = -?\d+\.\d+ rad/s\^2 need tau_[rl] = \d+\.\d N m; "
                             r"the limit is 50 N m"):
        check_feasible(scenarios.load(f))
    h = _scenario(tmp_path, '[reference]\nshape = "turn"\nangle = 6.0\nrate = 10.0\n'
                  "ramp = 0.2\nallow_infeasible = true\n", "h.toml")
    sc = scenarios.load(h).with_changes(duration=0.5)
    assert run_scenario(sc).t[-1] > 0


def test_the_cli_flag_runs_an_infeasible_scenario(tmp_path):
    f = _scenario(tmp_path, '[reference]\nshape = "circle"\nradius = 2.0\nspeed = 8.0\n')
    cmd = [sys.executable, "-m", "runtime", "simulate", "--scenario", str(f), "--out",
           str(tmp_path / "out"), "--duration", "0.5", "--no-plots"]
    refused = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    assert refused.returncode == 2 and "needs a steady tilt" in refused.stderr
    assert refused.stderr.startswith("sbtwr: error: ") and refused.stderr.count("\n") == 1
    ran = subprocess.run([*cmd, "--allow-infeasible"], cwd=ROOT, capture_output=True,
                         text=True, check=False)
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert ran.returncode == 0, ran.stderr  # it ran: 0.5 s, standing, no [targets] to miss
    assert m["status"] == "completed" and m["targets"] == {}


def test_bundled_scenarios_are_feasible():
    for name in scenarios.available():
        check_feasible(scenarios.load(name))


# --- the bundled path scenarios, both controllers -------------------------------------------

PATH_SCENARIOS = ("slalom", "slalom_backwards", "line_backwards", "three_point_turn",
                  "turn_in_place")


@pytest.mark.parametrize("kind", ["smc", "fbfn"])
@pytest.mark.parametrize("name", PATH_SCENARIOS)
def test_path_targets(name, kind):
    """No fall, final position error under 2 cm, max |alpha| under 0.2 rad; where the
    reference stops, the robot holds: it moves less than 1 cm over the last 10 s."""
    sc = scenarios.load(name)
    res = run_scenario(sc, kind)
    m = metrics(res, sc.sim.dt)
    targets = dict(sc.targets)
    assert m["status"] == "completed", m["message"]
    assert m["final_position_error_m"] < targets["final_position_error_m"] == 0.02
    assert m["max_abs_alpha_rad"] < targets["max_abs_alpha_rad"] == 0.2
    assert m["final_heading_error_rad"] < 0.01
    if sc.reference.end_time is not None:
        assert sc.duration >= sc.reference.end_time + 10.0
        tail = res.t >= res.t[-1] - 10.0
        moved = np.hypot(*(res.x[tail, :2] - res.x[tail][0, :2]).T)
        assert moved.max() < 0.01
        assert np.max(np.abs(res.x[tail, 3])) < 0.01  # balanced, upright
    if name.endswith("backwards"):
        assert np.mean(res.x[:, 5]) < -0.2  # it really drove backwards
    assert position_error(res).max() < 0.35


def test_a_very_long_ramp_builds_without_a_window_larger_than_the_path():
    # the smoothing window was once sized from the ramp alone: a ramp of 1e6 s allocated a
    # filter window of 2e8 samples
    ref = make_reference({"shape": "turn", "angle": 3.0, "rate": 1.0, "ramp": 1e6})
    rows = ref.sample(np.array([0.0, 1.0, 10.0]))
    assert np.all(np.isfinite(rows))
