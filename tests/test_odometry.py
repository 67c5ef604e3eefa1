"""[odometry] in the estimators (d_radius_right, d_radius_left, d_half_track) and
``sbtwr calibrate`` (runtime/calibration)."""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr.calibration import distance, umbmark
from sbtwr.calibration.files import CalibrationError
from sbtwr.calibration.square import end_pose
from sbtwr.cli import main
from sbtwr.core import artifacts
from sbtwr.core import layout as layouts
from sbtwr.robot import params
from sbtwr.robot.odometry import Odometry


def test_ekf_odometry_uses_the_half_track_and_radii_settings() -> None:
    # the prediction models the encoders with [odometry]'s geometry, as the odometry does: in a
    # step without samples the heading advances by omega dt whatever the half-track (with p's b
    # in the prediction and b' in the odometry it advanced by omega dt b / b'); with the samples
    # a radius error on both wheels scales the path; the defaults (0) are p's
    ekf = artifacts.function("ekf")
    est_json = artifacts.load_json("estimators.json")["ekf"]
    layout = est_json["config"]
    names = [r["name"] for r in layout]
    rng = np.random.default_rng(3)
    args = [rng.normal(size=ekf.size1_in(i)) * 0.3 for i in range(8)]
    # every sample group delivered but the motor currents (no motor here: m is random)
    delivered = np.array([0.0 if g["motors"] else 1.0 for g in est_json["valid"]])
    args[6][:] = np.abs(args[6]) + 0.05
    args[6][9] = 0.2  # b
    args[7] = np.array([r["default"] for r in layout], dtype=float)
    # a consistent state (the odometry is kept in re-based parts: ekf_init lays them out)
    x0 = rng.normal(size=7) * 0.3
    args[0] = np.asarray(artifacts.function("ekf_init")(x0, args[7])).ravel()
    theta0, omega0 = x0[2], x0[layouts.state().names.index("omega")]
    dt = args[7][names.index("dt")]

    def heading_step(cfg: np.ndarray, valid: np.ndarray) -> float:
        return float(np.asarray(ekf(*args[:5], valid, args[6], cfg)[1]).ravel()[2] - theta0)

    wide = args[7].copy()
    wide[names.index("d_half_track")] = 0.2  # b' = 2 b
    none = np.zeros_like(delivered)
    for cfg in (args[7], wide):
        assert heading_step(cfg, none) == pytest.approx(omega0 * dt, rel=1e-12)
    args[5] = delivered
    base = np.asarray(ekf(*args)[1]).ravel()
    cfg = args[7].copy()
    cfg[names.index("d_radius_right")] = cfg[names.index("d_radius_left")] = 1e-3
    moved = np.asarray(ekf(*args[:7], cfg)[1]).ravel()
    assert not np.array_equal(moved[:2], base[:2])


def test_square_end_is_the_start_with_exact_odometry() -> None:
    odo = (0.04, 0.04, 0.1)
    for d in (-1.0, 1.0):
        np.testing.assert_allclose(end_pose(4.0, d, odo, odo)[:2], 0.0, atol=1e-12)
    # a larger right wheel curves every leg to the left: the cw and ccw ends move apart
    cw, ccw = (end_pose(4.0, d, odo, (0.0401, 0.0399, 0.1)) for d in (-1.0, 1.0))
    assert np.hypot(*(cw[:2] - ccw[:2])) > 0.1


def test_umbmark_fit_recovers_ratio_and_half_track_from_noisy_ends() -> None:
    odo = Odometry(0.04, 0.04, 0.1)
    truth = (0.04 * 1.0025, 0.04 * 0.9975, 0.101)
    rng = np.random.default_rng(0)
    runs = [(d, end_pose(4.0, d, (0.04, 0.04, 0.1), truth)[:2] + rng.normal(0, 0.002, 2),
             np.zeros(2)) for d in (-1.0, 1.0) for _ in range(umbmark.RUNS)]
    fit = umbmark.fit_runs(4.0, runs, odo)
    assert fit["ratio"] == pytest.approx(truth[0] / truth[1], rel=5e-4)
    assert fit["odometry"].half_track == pytest.approx(truth[2], rel=1e-3)
    assert fit["sigma"] == pytest.approx(0.002, rel=0.6)


def test_calibrate_umbmark_forms_refuse_empty_then_write_robot(tmp_path, capsys) -> None:
    assert main(["calibrate", "umbmark", "--robot", "hobby", "--out", str(tmp_path),
                 "--side", "1.0"]) == 0
    for name in ("cw.toml", "ccw.toml", "measured.toml"):
        assert (tmp_path / name).is_file()
    out = tmp_path / "cal"
    assert main(["calibrate", "umbmark", "--robot", "hobby", "--measured",
                 str(tmp_path / "measured.toml"), "--out", str(out)]) == 2
    assert "run[0].end = []: fill in [x, y]" in capsys.readouterr().err
    text = (tmp_path / "measured.toml").read_text()
    truth = (0.04 * 1.003, 0.04 * 0.997, 0.1)
    for d, name in ((-1.0, "cw"), (1.0, "ccw")):
        x, y = end_pose(1.0, d, (0.04, 0.04, 0.1), truth)[:2]
        for _ in range(umbmark.RUNS):
            text = text.replace(f'direction = "{name}"\nend = []',
                                f'direction = "{name}"\nend = [{float(x)!r}, {float(y)!r}]', 1)
    (tmp_path / "measured.toml").write_text(text)
    assert main(["calibrate", "umbmark", "--robot", "hobby", "--measured",
                 str(tmp_path / "measured.toml"), "--out", str(out)]) == 0
    odo = params.load(out / "robot.toml").odometry
    assert odo is not None
    assert odo.radius_right / odo.radius_left == pytest.approx(1.003 / 0.997, rel=1e-6)
    assert "ratio R_right / R_left" in (out / "umbmark.md").read_text()
    assert "Borenstein and Feng's formulas" in (out / "umbmark.md").read_text()


def test_calibrate_distance_scales_the_radii(tmp_path, capsys) -> None:
    assert main(["calibrate", "distance", "--robot", "hobby", "--out", str(tmp_path),
                 "--length", "2.0"]) == 0
    form = tmp_path / "measured.toml"
    assert main(["calibrate", "distance", "--robot", "hobby", "--measured", str(form),
                 "--out", str(tmp_path / "cal")]) == 2
    assert "distance = []: fill in" in capsys.readouterr().err
    form.write_text(form.read_text().replace("distance = []", "distance = 2.02"))
    distance.calibrate("hobby", form, tmp_path / "cal")
    odo = params.load(tmp_path / "cal" / "robot.toml").odometry
    assert odo.radius_right == pytest.approx(0.04 * 1.01) and odo.half_track == 0.1
    # several runs (the form asks for 3 by default): the mean of their scales
    form.write_text(form.read_text().replace("distance = 2.02", "distance = [2.02, 2.0, 2.01]"
                                             "\nlateral = [0.001, 0.0, -0.001]"))
    distance.calibrate("hobby", form, tmp_path / "cal")
    odo = params.load(tmp_path / "cal" / "robot.toml").odometry
    arcs = [distance.arc_length(d, lat) for d, lat in ((2.02, 0.001), (2.0, 0.0), (2.01, -0.001))]
    assert odo.radius_right == pytest.approx(0.04 * sum(arcs) / 6.0, rel=1e-12)


@pytest.mark.parametrize(("line", "message"), [
    ("distance = [2.0, 2.01]\nlateral = [0.0, 0.0, 0.0]", "lateral = \\[0.0, 0.0, 0.0\\]: fill in"),
    ("distance = [2.0, -1.0]", "distance = \\[2.0, -1.0\\]: fill in"),
    ("distance = [2.0, true]", "distance = \\[2.0, True\\]: fill in"),
    ("distance = 2.0\nlateral = 2.5", "run 1's \\|lateral\\| must be < its distance"),
])
def test_distance_form_refuses_bad_entries_in_one_line(tmp_path, line, message) -> None:
    form = tmp_path / "measured.toml"
    form.write_text(f"length = 2.0\n{line}\n")
    with pytest.raises(CalibrationError, match=message):
        distance.calibrate("hobby", form, tmp_path / "cal")


def test_bad_robot_is_one_line() -> None:
    with pytest.raises(CalibrationError, match="'nope' does not exist"):
        umbmark.forms("nope", __import__("pathlib").Path("/tmp/never"))


def test_distance_takes_the_arc_of_a_curved_straight_run() -> None:
    # an arc of 5 m turning 0.125 rad: its chord is shorter by 5 (1 - sinc) = 3.3 mm
    theta, arc = 0.125, 5.0
    chord = arc * np.sin(theta / 2) / (theta / 2)
    lateral = chord * np.sin(theta / 2)
    assert distance.arc_length(chord, lateral) == pytest.approx(arc, rel=1e-12)
    assert distance.arc_length(chord, 0.0) == chord



def test_borenstein_feng_formulas_recover_small_errors_to_first_order() -> None:
    from sbtwr.calibration import borenstein

    odo = Odometry(0.04, 0.04, 0.1)
    truth = (0.04 * 1.00025, 0.04 * 0.99975, 0.1001)  # ratio 0.05 % and b 0.1 % off
    runs = [(d, end_pose(4.0, d, (0.04, 0.04, 0.1), truth)[:2], np.zeros(2))
            for d in (-1.0, 1.0)]
    bf = borenstein.fit_runs(4.0, runs, odo)
    # uncorrected 0.05 % and 0.1 % off; what is left is second order: 1 % of the ratio's
    # error, and 3 % of b's (the legs' curvature beta = 0.01 rad couples into the turns' alpha)
    assert bf["ratio"] == pytest.approx(truth[0] / truth[1], rel=5e-6)
    assert bf["odometry"].half_track == pytest.approx(truth[2], rel=5e-5)
    assert bf["E_b"] > 1 and bf["E_d"] > 1
    big = (0.04 * 1.0025, 0.04 * 0.9975, 0.101)  # 10 times larger: first order shows
    runs = [(d, end_pose(4.0, d, (0.04, 0.04, 0.1), big)[:2], np.zeros(2))
            for d in (-1.0, 1.0)]
    assert abs(borenstein.fit_runs(4.0, runs, odo)["odometry"].half_track / 0.101 - 1) > 1e-3
    lsq = umbmark.fit_runs(4.0, [(d, e, o) for d, e, o in runs for _ in range(2)], odo)
    assert lsq["odometry"].half_track == pytest.approx(0.101, rel=1e-9)


def test_the_odometry_offset_at_the_end_turns_with_the_true_heading() -> None:
    from sbtwr.calibration.square import stop

    used, truth = (0.04, 0.04, 0.1), (0.04 * 1.0025, 0.04 * 0.9975, 0.101)
    for d in (-1.0, 1.0):
        x, y, th = end_pose(4.0, d, used, truth)
        # the odometry drives on 3 cm past the square's end along its own heading (+x): the
        # robot moves along its true heading th
        want = np.array([x, y]) + 0.03 * np.array([np.cos(th), np.sin(th)])
        np.testing.assert_allclose(stop(4.0, d, used, truth, np.array([0.03, 0.0])), want,
                                   atol=1e-4)  # the curvature over 3 cm: 0.1 mm
        assert np.hypot(*(stop(4.0, d, used, truth, np.array([0.0, 0.03]))
                          - np.array([x, y + 0.03]))) > 5e-3
