"""Settings of the C target: what to emit (as data), names, the printer, where the templates are.

One ``CConfig`` drives the whole render, as SymForce's per-language codegen configs do. The
library is a tuple of ``CUnit``s, each a header/source pair holding Programs of one *kind*; a
kind names the template pair (``templates/c/<kind>.h.j2``, ``<kind>.c.j2``) and the render
context ``derive.codegen.c.backend`` builds for it. Provenance (``Program.source``) and titles
(``Program.title``) travel with the Programs, so nothing here names a derivation module.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .printer import SbtwrCPrinter

TEMPLATE_DIR = Path(__file__).resolve().parents[3] / "templates" / "c"

#: Kinds of unit the C target knows (each has its templates and its context builder).
KINDS = ("controller", "functions", "estimator", "checked")


@dataclass(frozen=True)
class CUnit:
    """One header/source pair of the generated library.

    stem: file stem (``sbtwr_controller`` -> ``sbtwr_controller.h``, ``.c``);
    kind: one of ``KINDS``;
    programs: names of the Programs it holds, in order (a name the derivation did not produce
    is an error, so a typo cannot silently drop a function);
    key: where the unit's functions appear in the API manifest ``sbtwr_c.json``;
    summary: what the unit is, for its header comment (a "functions" unit prints it);
    use: what the unit is for (a "functions" unit prints it);
    c_prefix: C name prefix of a "functions" unit's functions (``sbtwr_model_dynamics``).
    """

    stem: str
    kind: str
    programs: tuple[str, ...]
    key: str
    summary: str = ""
    use: str = ""
    c_prefix: str = ""
    #: "checked" units: the arguments validated as parameters (SBTWR_ERR_PARAM: finite, > 0
    #: where the symbol is positive); the others must be finite (SBTWR_ERR_INPUT)
    params: tuple[str, ...] = ()
    #: "functions" units: (caller, callee) pairs of its Programs; the caller's C calls the
    #: callee for the outputs they share instead of repeating its arithmetic
    #: (``derive.codegen.c.reuse``)
    calls: tuple[tuple[str, str], ...] = ()
    #: Part of what a firmware links (the make fragment's SBTWR_OBJS, the CMake target); else
    #: a model for a simulated board (SBTWR_SIM_OBJS).
    firmware: bool = True

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"CUnit {self.stem!r}: kind {self.kind!r} is not one of {KINDS}")


#: The library ``make derive`` writes to generated/c/.
DEFAULT_UNITS: tuple[CUnit, ...] = (
    CUnit("sbtwr_controller", "controller", ("smc", "fbfn"), "controllers"),
    CUnit("sbtwr_model", "functions", ("dynamics", "f", "g", "energy", "decoupled"), "model",
          summary="the derived plant model of the self-balancing two-wheeled robot, form (2) "
                  "x_dot = f(x) + g(x) u",
          use="for software-in-the-loop", c_prefix="sbtwr_model_", firmware=False),
    CUnit("sbtwr_sensors", "functions", ("sensors", "spin_rates", "readings"), "sensors",
          summary="the derived sensor models of the self-balancing two-wheeled robot: gyro, "
                  "accelerometer at the IMU's mount, wheel encoders",
          use="for simulation and for checking an estimator", c_prefix="sbtwr_",
          calls=(("readings", "sensors"),), firmware=False),
    CUnit("sbtwr_estimator", "estimator", ("ekf", "cf"), "estimators"),
    CUnit("sbtwr_motors", "functions", ("dynamics_motors", "dynamics_motors_l0", "wheel_rates",
                                        "energy_motors", "power_motors"), "motors",
          summary="the robot with DC motors and gearboxes: voltage-input plant, "
                  "relative wheel rates, energies and power balance",
          use="for software-in-the-loop with the motors", c_prefix="sbtwr_motors_"),
    CUnit("sbtwr_drive", "checked", ("output_stage",), "drive",
          summary="the motor output stage: wheel torque commands to motor voltages and PWM "
                  "duties (inverse motor model with the current and voltage limits)",
          use="firmware: after the controller's step, before the PWM", c_prefix="sbtwr_",
          params=("p", "m")),
    CUnit("sbtwr_track", "checked", ("track", "track_init"), "track",
          summary="the track width from the gyro: the effective half-track and the right/left "
                  "radius ratio, a small Kalman filter beside the estimator, one update per "
                  "window of samples",
          use="firmware: at each window's end, its b and ratio the estimator's odometry "
              "settings", c_prefix="sbtwr_", params=("p", "config")),
)


@dataclass(frozen=True)
class CConfig:
    """Names and settings of the generated C library."""

    directory: str = "c"  # under generated/
    #: The header every unit shares (templates/c/common.h.j2): sbtwr_real, the status codes,
    #: the layouts, and for the library's own .c files the flag guard and the helpers.
    common_header: str = "sbtwr_common.h"
    command: str = "make derive"
    default_real: str = "float"  # without -DSBTWR_DOUBLE
    double_macro: str = "SBTWR_DOUBLE"
    #: Program name -> C prefix stem (``sbtwr_<stem>_step``); by default the Program's name.
    prefixes: dict[str, str] = field(default_factory=dict)
    units: tuple[CUnit, ...] = DEFAULT_UNITS
    printer: type[SbtwrCPrinter] = SbtwrCPrinter
    template_dir: Path = TEMPLATE_DIR
    #: A controller with diagnostics whose step has at most this many operations also gets an
    #: evaluation without them (``c_lower.without_output``), which its step runs when
    #: diag_out is NULL: the work only the diagnostics need (SMC: atan2 for e3, V_kin, their
    #: checks and copies; about 100 of 740 M4 instructions) is skipped. Above it the second
    #: copy of a long straight-line body would cost more flash than it saves time (FBFN:
    #: about 50 kB for a saving of about 1 %). 0: never.
    lean_max_ops: int = 1000

    def prefix(self, program_name: str) -> str:
        """``sbtwr_<name>`` (``sbtwr_smc`` for the Program ``smc``), or a configured stem."""
        return "sbtwr_" + self.prefixes.get(program_name, program_name)

    def unit(self, kind: str) -> tuple[CUnit, ...]:
        """The units of one kind, in order."""
        return tuple(u for u in self.units if u.kind == kind)
