"""The stages of `make derive`, in order, writing into one output directory."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .audit.adaptive import SECTION_INTRO as ADAPTIVE_INTRO
from .audit.adaptive import audit_adaptive
from .audit.checks import adaptive_checks, control_checks
from .audit.control import SECTION_INTRO as CONTROL_INTRO
from .audit.control import audit_control
from .audit.model import audit_model, consistency
from .audit.report import equations_markdown, model_check_markdown
from .codegen import casadi_backend
from .codegen.c import backend as c_backend
from .codegen.program import Program
from .control import gain_rules, truncation
from .control.adaptive import FBFN_DIAG_NAMES, Adaptive, fbfn_program
from .control.fbfn import rates_payload, rates_program
from .control.kinematic import derive_kinematic
from .control.laws import DIAG_NAMES, controller_program
from .control.sliding import derive_sliding
from .estimation.filters import estimators
from .estimation.measurements import readings_program
from .estimation.track import track_payload, track_programs
from .functions import model_programs
from .model import symbols as s
from .model.actuators import (
    audit_motors,
    derive_motor_model,
    motor_programs,
    motors_payload,
    rotor_mechanics,
)
from .model.forms import build_model
from .model.linear import jacobians_program, kinematic_program
from .model.mechanics import derive_lagrange
from .model.motors_report import motors_markdown
from .model.sensor_models import sensor_model, sensor_programs
from .model.steady import steady_program
from .model.wheels import plant_model, wheel_programs
from .output import Writer, hash_inputs

ROOT = Path(__file__).resolve().parent.parent

MODEL_INTRO = (
    "Section II, eq. (2), its groupings and the decoupled form (6). Terms of f2 are paired by "
    "their velocity monomial with the derived terms; a printed term whose monomial is wrong is "
    "paired with the derived term it stands for."
)


GENERATED_README = """\
# generated/

Everything here is written by `make derive` (`python -m derive`) and committed; never edit it by
hand. CI fails if `make derive` would change a byte. `MANIFEST.json` records the hash of every
input read and every file written; `make demo` regenerates only when they differ.

* `casadi/`: CasADi functions (`casadi.Function.load`), the contract between derivation and
  runtime.
* `model_check.md` / `.json`: the audit of the printed equations.
* `equations.md`: the derived equations in LaTeX.
* `parameters.json`, `controllers.json`: layouts of p, x, u and of the controllers' arguments
  (ref, gains with defaults, diag, theta and its initial value).
* `motors.json`, `motors.md`: DC motors and gearboxes: layouts of the motor vector m, of the
  [motors] table (which keys fill p: gear_ratio, rotor_inertia), the 9-state model and the
  output stage, the derived rotor terms (the cross term), the audit against the torque-input
  model and the energy balance. Every function taking p is derived from the model with the
  rotors; at rotor_inertia = 0 it is the paper's.
* `track.json`: the layout of the track filter (`track`, `track_init`: the effective half-track
  and the radius ratio from the gyro, derive/estimation/track.py).
* `dynamics_wheels`, `spin_rates_wheels`, `dynamics_motors[_l0]_wheels` (CasADi only): the plant
  with unequal wheels, plant-only radii (derive/model/wheels.py).
* `learning_rates.json`: the robot-invariant learning rates of the FBFN controller (derivation,
  Table I's scales, `fbfn_rates`).
* `estimators.json`: layouts of the estimators (`ekf`, `cf`): their state est, the settings
  (config) with defaults and units, the covariance's packing.
* `c/`: the standalone C library (`sbtwr_controller.h/.c`, the plant `sbtwr_model.h/.c`, the
  sensor models `sbtwr_sensors.h/.c`, the motor output stage `sbtwr_drive.h/.c`, the plant with
  motors `sbtwr_motors.h/.c`), its `README.md`, an embedding example, and
  `MISRA.md` (the deviations).
"""


def parameters_payload() -> dict[str, Any]:
    return {
        "parameters": [
            {"index": i, "name": p.name, "symbol": str(p.symbol), "unit": p.unit,
             "value": p.value, "positive": p.positive, "nonnegative": p.nonnegative,
             "nonzero": p.nonzero,
             "description": p.description, "source": p.source}
            for i, p in enumerate(s.PARAMS)
        ],
        "state": [{"index": i, "name": n, "unit": u}
                  for i, (n, u) in enumerate(zip(s.STATE_NAMES, s.STATE_UNITS, strict=True))],
        "input": [{"index": 0, "name": "tau_r", "unit": "N m"},
                  {"index": 1, "name": "tau_l", "unit": "N m"}],
    }


# Rule counts generated besides the default (for the rule-count sweeps of issues #4 and #6).
RULE_VARIANTS = (9, 49, 81)


def _controllers(model):
    kin = derive_kinematic()
    sliding = derive_sliding(model)
    adaptive = [fbfn_program(model, kin, sliding)]
    adaptive += [fbfn_program(model, kin, sliding, n, f"fbfn_r{n}")
                 for n in RULE_VARIANTS]
    return kin, sliding, (controller_program(model, kin, sliding), adaptive)


def controllers_payload(smc: Program, adaptive: list[Adaptive]) -> dict[str, Any]:
    """Argument layouts of the generated controllers (the contract with runtime and C)."""
    gains = [{"index": i, "name": gn.name, "default": gn.default, "unit": gn.unit,
              "positive": gn.positive, "source": gn.source}
             for i, gn in enumerate((*s.GAINS, *s.FBFN_GAINS))]
    ref = [{"index": i, "name": n, "unit": u}
           for i, (n, u) in enumerate(zip(s.REF_NAMES, s.REF_UNITS, strict=True))]
    n_smc = len(s.GAINS)
    out: dict[str, Any] = {
        "smc": {
            "signature": smc.signature,
            "ref": ref,
            "gains": gains[:n_smc],
            "diag": list(DIAG_NAMES),
            "n_theta": 0,
            "gain_rules": gain_rules.payload_for(s.GAINS),
        },
    }
    for a in adaptive:
        nt = a.theta0.size
        net_p, net_y = a.networks
        out[a.program.name] = {
            "signature": a.program.signature,
            "ref": ref,
            "gains": gains,
            "diag": list(FBFN_DIAG_NAMES),
            "n_theta": nt,
            "gain_rules": gain_rules.payload_for((*s.GAINS, *s.FBFN_GAINS)),
            "n_rules": net_p.n_rules,
            "networks": {net.name: {"inputs": list(net.input_names),
                                    "scales": [str(g) for g in net.scales]}
                         for net in (net_p, net_y)},
            "theta_layout": "W_p[n], c_p[n][4], omega_p[n], W_y[n], c_y[n][5], omega_y[n]",
            "theta_names": list(a.theta_names),
            "theta0": [float(v) for v in a.theta0],
            "truncation": truncation.payload(net_p.n_rules),
        }
    return out


def run(out: Path, stage: Callable[[str, Callable[[], Any]], Any]) -> str:
    """Run every stage, write everything under ``out``; returns a printable summary."""
    mech = stage("mechanics", derive_lagrange)
    # The paper's model (no rotors): what the audits of the print and the reports compare.
    paper = stage("model", lambda: build_model(mech))
    # The model every generated function is derived from: the paper's plus the motors' rotors
    # (p's rotor_inertia, gear_ratio; derive.actuators). At rotor_inertia = 0 it is the paper's.
    motors = stage("motors", lambda: derive_motor_model(mech))
    model = stage("model-rotors", lambda: build_model(rotor_mechanics(motors), groupings=False))
    # The plant with unequal wheels (plant-only radii), equal to the model with equal ones.
    wheels = stage("wheels", lambda: plant_model(rotor_mechanics(motors)))
    kin, sliding, (smc, adaptive) = stage("controllers", lambda: _controllers(model))
    sensors = stage("sensors", lambda: sensor_model(mech))
    ests = stage("estimators", lambda: estimators(model, sensors))
    programs = [smc, *(a.program for a in adaptive)]
    records = stage("audit", lambda: audit_model(paper))
    control_records = stage("audit-ctl", lambda: audit_control(paper, kin, sliding))
    adaptive_records = stage("audit-fbfn", lambda: audit_adaptive(paper, kin, sliding))
    checks = consistency(paper)
    motor_audit = stage("audit-motors",
                        lambda: audit_motors(motors, model, paper.f, paper.g))
    extra_sections = control_checks(paper, kin) + adaptive_checks(paper, sliding)

    writer = Writer(out)
    rates = rates_program(model, sliding)

    def codegen() -> None:
        extra = [*motor_programs(motors, model), rates,
                 jacobians_program(model), kinematic_program(kin), *wheel_programs(wheels),
                 *track_programs()]
        emitted = [*model_programs(model), steady_program(model), *programs, *extra,
                   *sensor_programs(sensors), readings_program(sensors),
                   *(p for e in ests for p in (e.step, e.init, e.reset) if p is not None)]
        for prog in emitted:
            writer.binary(casadi_backend.save(prog, out / "casadi"))
        c_backend.write_c(writer, emitted)

    stage("codegen", codegen)

    def reports() -> None:
        sections = [("Model (Section II)", MODEL_INTRO, records),
                    ("Tracking controller (Section III)", CONTROL_INTRO, control_records),
                    ("Adaptive laws (Section IV)", ADAPTIVE_INTRO, adaptive_records)]
        writer.markdown("model_check.md",
                        model_check_markdown(sections, checks, [(t, b) for t, b, _ in
                                                                extra_sections]),
                        "derive/audit/model.py, derive/audit/control.py, "
                        "derive/audit/adaptive.py")
        writer.json("model_check.json", {
            "records": [{"section": title, **r.as_json()} for title, _, recs in sections
                        for r in recs],
            "consistency": checks,
            "checks": {t: data for t, _, data in extra_sections},
        }, "derive/audit/model.py, derive/audit/control.py, derive/audit/adaptive.py")
        writer.markdown("equations.md", equations_markdown(paper), "derive/model/forms.py")
        writer.json("parameters.json", parameters_payload(), "derive/model/symbols.py")
        writer.json("controllers.json", controllers_payload(smc, adaptive),
                    "derive/control/laws.py, derive/control/adaptive.py")
        writer.json("estimators.json", {e.name: e.layout() for e in ests},
                    "derive/estimation/filters.py, ekf.py, measurements.py")
        writer.json("track.json", track_payload(), "derive/estimation/track.py")
        writer.json("motors.json", motors_payload(motors, motor_audit),
                    "derive/model/actuators.py")
        writer.markdown("motors.md", motors_markdown(motors, motor_audit),
                        "derive/model/actuators.py")
        writer.json("learning_rates.json",
                    rates_payload(paper, sliding, rates.signature),
                    "derive/control/fbfn.py")
        writer.markdown("README.md", GENERATED_README, "derive/pipeline.py")
        writer.manifest(hash_inputs(ROOT))

    stage("reports", reports)
    all_records = records + control_records + adaptive_records
    counts = Counter(r.verdict for r in all_records)
    lines = ["audit of the printed equations: "
             + ", ".join(f"{n} {v}" for v, n in counts.items())]
    for r in all_records:
        if r.verdict != "matches":
            lines.append(f"  {r.equation:>5} {r.quantity:<18} {r.verdict:<15} {r.repair}")
    return "\n".join(lines)
