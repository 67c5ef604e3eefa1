"""What a scenario document may hold (``spec()``): every section, field, unit and default,
as a declarative ``schema.Table``; a new section is a new entry here."""

from __future__ import annotations

from functools import cache

from ..control import controllers
from ..core import defaults, layout
from ..core.artifacts import load_json
from ..core.schema import (
    Anything,
    Array,
    Choice,
    Integer,
    Map,
    Number,
    Raw,
    Table,
    TableList,
    Text,
)
from ..estimation import sensors as sensing
from ..results import metrics
from ..robot import motors as motor_tables
from ..robot import odometry as odometry_mod
from ..robot import params
from ..sim import faults
from ..sim.loop import OUTPUTS, settings_spec

#: fbfn's learning rates: as printed (the lambda gains), or robot-invariant (rho, 1/s^2,
#: turned into lambda on the controller's model by the generated ``fbfn_rates``, the initial
#: weights in units of the networks' output scale; generated/learning_rates.json).
RATES = ("printed", "invariant")


#: the default (``core/defaults.toml`` controller.rates): what passes on every robot
DEFAULT_RATES: str = defaults.get("controller.rates")


def scale_spec() -> Map:
    return Map(Number(gt=0.0), keys=params.names, what="parameter -> factor > 0",
               help="multiplicative changes of parameters")


def rho_default() -> float:
    return float(load_json("learning_rates.json")["proposal"]["rho"])


def coulomb_speed_default() -> float:
    return float(next(r["default"] for r in motor_tables.layout()  # type: ignore[arg-type]
                      if r["name"] == "coulomb_speed"))


@cache
def spec() -> Table:
    """What a scenario document may hold: every section, field, unit and default."""
    sim = settings_spec()
    scale = scale_spec()
    return Table({
        "name": Text(default=None, help="shown in tables and figures (default: the file name)"),
        "description": Text(default="", help="one line"),
        "base": Text(default=None, help="a scenario (bundled name or file) this one changes"),
        "duration": Number("s", gt=0.0, help="simulated time"),
        "reference": Raw(what="a table: shape = 'line', 'circle', 'figure8', 'waypoints' or "
                              "'turn' and its fields (docs: the bundled scenarios' README)",
                         help="the reference trajectory"),
        "initial": Table({
            "state": Array(Number(), length=lambda: len(layout.state()), default=None,
                           help="the full initial state x0, in the model's order "
                                "(x, y, theta, alpha, ...)"),
            "offset": Table({
                "along": Number("m", default=0.0, help="ahead of the reference start"),
                "lateral": Number("m", default=0.0, help="to the left of it"),
                "heading": Number("rad", default=0.0, help="turned counter-clockwise"),
            }, default=None, help="at rest, displaced from the reference's initial pose"),
        }, help="give state or offset (default: at rest on the reference start)"),
        "plant": _plant(scale, sim),
        "controller": _controller(scale),
        "simulation": Table({**{k: sim[k] for k in ("dt", "substeps", "torque_limit",
                                                    "fall_angle")},
                             "coulomb_speed": Number("rad/s", default=coulomb_speed_default(),
                                                     gt=0.0,
                                                     help="tanh smoothing speed of the motors' "
                                                          "Coulomb friction"),
                             "log_every": Integer(default=None, ge=1, help=(
                                 "timeseries.npz keeps every N-th sample (default: 1 up to "
                                 f"{LOG_ALL_UP_TO:g} s simulated, {LOG_EVERY_LONG} beyond)")),
                             "backend": Choice(faults.BACKENDS, default="host",
                                               help=faults.BACKEND_HELP)},
                            help="the closed loop's settings"),
        "sensors": sensing.sensors_spec(),
        "estimator": sensing.estimator_spec(),
        "faults": faults.spec(),
        "targets": Map(Number(ge=0.0), keys=metrics.target_names,
                       what="metric -> upper limit",
                       help="upper limits on metrics; a run that misses one exits 1"),
    })

def _plant(scale: Map, sim: dict) -> Table:
    """The ``[plant]`` table: the robot simulated."""
    return Table({
        "parameters": Text(default="table1", nonempty=True,
                           help="'table1' or a parameter TOML file"),
        "scale": scale,
        "wheels": Table({
            "right": Number("m", gt=0.0, help="the right wheel's rolling radius"),
            "left": Number("m", gt=0.0, help="the left wheel's rolling radius"),
        }, default=None, help="unequal wheels: the plant's own radii (default: both the "
                              "parameters' R, after scale)"),
        "half_track": Number("m", default=None, gt=0.0,
                             help="the plant's half-track b (default: the parameters', "
                                  "after scale)"),
        "friction": sim["friction"],
        "events": TableList(Table({
            "t": Number("s", ge=0.0, help="from this time on"),
            "scale": scale,
        }), help="timed changes of the plant"),
    }, help="the robot simulated")


def _controller(scale: Map) -> Table:
    """The ``[controller]`` table: the controller and its model."""
    return Table({
        "kind": Choice(controllers.kinds, default=controllers.DEFAULT,
                       help="the generated controller"),
        "parameters": Text(default="table1", nonempty=True,
                           help="its (nominal) model: 'table1' or a parameter file"),
        "scale": scale,
        "gains": Map(Anything(), what="gain -> value",
                     help="overrides of the generated defaults (the paper's)"),
        "output": Choice(OUTPUTS, default="torque",
                         help="'torque': applied as commanded (ideal actuators); 'voltage': "
                              "through the generated output stage to the motors (needs "
                              "[motors] in both parameter files)"),
        "friction_compensation": Number("1", default=1.0, ge=0.0, le=1.0,
                                        help="voltage output: fraction of the model's "
                                             "gearbox friction the output stage adds"),
        "supply": Number("V", default=None, gt=0.0,
                         help="voltage output: the supply the output stage measures "
                              "(default: the plant's [motors] voltage_max)"),
        "rates": Choice(RATES, default=DEFAULT_RATES,
                        help="fbfn: the printed lambda gains, or robot-invariant rates rho"),
        "rho": Number("1/s^2", default=rho_default(), gt=0.0,
                      help="fbfn, rates = 'invariant': the six adaptation rates"),
        "odometry": Table(dict(odometry_mod.spec().fields), default=None,
                          help="the estimator's odometry (radius_right, radius_left, "
                               "half_track; default: the parameter file's [odometry], "
                               "else its R and b)"),
    }, help="the controller and its model")



#: Runs up to this simulated time [s] keep every sample in timeseries.npz ...
LOG_ALL_UP_TO = 100.0


#: ... longer ones every this many (``[simulation] log_every`` overrides both).
LOG_EVERY_LONG = 10
