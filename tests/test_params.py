"""(i) Parameter sets: Table I, TOML files, and every kind of bad input named."""

from __future__ import annotations

import math

import pytest
from sbtwr.core.errors import MAX_ERRORS
from sbtwr.robot import motors, params


def test_table_i():
    p = params.table_i()
    assert p.names == ("Ixx", "Iyy", "Izz", "R", "cz", "Iwa", "Iwd", "Mb", "Mw", "b", "g",
                       "rotor_inertia", "gear_ratio")
    assert p["rotor_inertia"] == 0.0 and p["gear_ratio"] == 1.0  # the paper: no rotors
    assert p["Mb"] == 70.0 and p["g"] == 9.81 and p["Iwa"] == 0.1563
    assert params.load() == p == params.load("table1")


def test_toml_file(tmp_path):
    d = params.table_i().as_dict()
    body = "[parameters]\n" + "\n".join(f"{k} = {v!r}" for k, v in d.items())
    f = tmp_path / "p.toml"
    f.write_text(body.replace("Mb = 70.0", "Mb = 91.0"))
    assert params.load(f)["Mb"] == 91.0


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"Mb": None}, "Mb is missing: required (must be a number > 0 [kg])"),
        ({"mass": 3.0}, "mass = 3.0: unknown parameter; parameters: Ixx,"),
        ({"Mbb": 3.0}, "Mbb = 3.0: unknown parameter; did you mean 'Mb'?"),
        ({"R": "0.2"}, "R = '0.2': must be a number > 0 [m]"),
        ({"R": True}, "R = True: must be a number > 0 [m]"),
        ({"Ixx": math.nan}, "Ixx = nan: not finite"),
        ({"b": math.inf}, "b = inf: not finite"),
        ({"b": 10**400}, "b = 1000"),
        ({"Mw": 0.0}, "Mw = 0.0: must be a number > 0 [kg]"),
        ({"R": -0.2}, "R = -0.2: must be a number > 0 [m]"),
        ({"Iyy": -1.0}, "Iyy = -1.0: must be a number > 0 [kg m^2]"),
        ({"b": 0.0}, "b = 0.0: must be a number > 0 [m]"),
        ({"Izz": 5.0}, "Ixx + Iyy = 3.9302 < Izz = 5.0"),
        ({"Iwa": 0.2}, "2 Iwd = 0.1562 < Iwa = 0.2"),
    ],
)
def test_bad_input_is_named(change, needle):
    raw = dict(params.table_i().as_dict())
    for k, v in change.items():
        if v is None:
            raw.pop(k)
        else:
            raw[k] = v
    with pytest.raises(params.ParameterError) as err:
        params.validate(raw)
    assert needle in str(err.value)


def test_every_problem_reported_at_once():
    raw = dict(params.table_i().as_dict(), Mb=-1.0, R=math.nan, extra=1)
    del raw["g"]
    with pytest.raises(params.ParameterError) as err:
        params.validate(raw)
    msg = str(err.value)
    for needle in ("g is missing", "extra = 1: unknown", "Mb = -1.0", "R = nan"):
        assert needle in msg
    assert "\n" not in msg


def test_bad_files(tmp_path):
    with pytest.raises(params.ParameterError, match="does not exist"):
        params.load(tmp_path / "nope.toml")
    with pytest.raises(params.ParameterError, match="is a directory"):
        params.load(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text("Mb = = 3")
    with pytest.raises(params.ParameterError, match=r"bad.toml: not valid TOML: .*line 1"):
        params.load(bad)


@pytest.mark.parametrize(("line", "needle"), [
    ("Mb = 70.0", "parameters.Mb = -70: must be a number > 0 [kg]"),
    ("Ixx = 2.1073", "parameters.Ixx = 'abc': must be a number > 0 [kg m^2]"),
])
def test_a_file_error_names_the_file_its_line_and_the_field(tmp_path, line, needle):
    d = params.table_i().as_dict()
    body = "[parameters]\n" + "\n".join(f"{k} = {v!r}" for k, v in d.items())
    f = tmp_path / "p.toml"
    f.write_text(body.replace(line, line.split(" = ")[0] + (" = -70" if "Mb" in line
                                                               else ' = "abc"')))
    with pytest.raises(params.ParameterError) as err:
        params.load(f)
    at = 2 + list(d).index(line.split(" = ")[0])  # the line of the key (after the header)
    assert str(err.value) == f"{f}:{at}: {needle}"


def test_every_table_of_a_robot_file_names_the_line_of_each_problem(tmp_path):
    """[parameters], [motors] and [odometry] of one file: every problem at once, each as
    ``file:line: key = value: what is allowed`` (a missing key: its table's header line)."""
    from sbtwr.robot import files

    text = (files.ROBOT_DIR / "hobby.toml").read_text()
    for old, new in (("resistance = 2.18", "resistance = -2.18"),
                     ("inductance = 0.0", "inductanse = 0.0")):
        assert old in text
        text = text.replace(old, new)
    lines = text.splitlines()
    mb = next(i for i, t in enumerate(lines) if t.startswith("Mb = "))
    lines[mb] = "Mb = -3"
    lines += ["", "[odometry]", "radius_right = 0.04", "radius_left = nan"]
    f = tmp_path / "robot.toml"
    f.write_text("\n".join(lines) + "\n")

    def at(start: str) -> int:
        return 1 + next(i for i, t in enumerate(lines) if t.startswith(start))

    with pytest.raises(params.ParameterError) as err:
        params.load(f)
    said = [str(e) for e in err.value.errors]
    assert sorted(said) == sorted([
        f"{f}:{at('Mb = ')}: parameters.Mb = -3: must be a number > 0 [kg]",
        f"{f}:{at('resistance = ')}: motors.resistance = -2.18: must be a number > 0 [ohm]",
        f"{f}:{at('inductanse')}: motors.inductanse = 0.0: unknown key; did you mean "
        "'inductance'? allowed: " + ", ".join(motors.keys()),
        f"{f}:{at('radius_left')}: odometry.radius_left = nan: not finite: must be a number "
        "> 0 [m]",
        f"{f}:{at('[odometry]')}: odometry.half_track is missing: required (must be a number "
        "> 0 [m])"]), said
    assert "\n" not in str(err.value)
    # up to MAX_ERRORS at once on the command line, one line each
    many = tmp_path / "many.toml"
    many.write_text("".join(f"x{i} = {i}\n" for i in range(12)))
    with pytest.raises(params.ParameterError) as err:
        params.load(many)
    assert str(err.value.errors[0]).startswith(f"{many}:1: x0 = 0: unknown parameter")
    assert len(err.value.errors) > MAX_ERRORS
