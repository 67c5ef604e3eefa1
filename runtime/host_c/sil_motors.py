"""Software-in-the-loop with the motors: the generated C controller and output
stage driving the generated C plant with DC motors.

``SilMotorLoop`` is ``runtime.sil.SilLoop`` for a voltage-output ``SimConfig``: the same
``run`` arguments plus the ``MotorDrive``, a ``SimResult`` with the motor series, the same
status codes and stop rules as ``runtime.simulate.ClosedLoop`` in voltage output. The
controller (``sbtwr_controller.c``) and the output stage (``sbtwr_drive.c``) are built in float
or double as firmware would build them; the plant (``sbtwr_motors.c``, RK4 in
``csrc/sil_motor_plant.c``) always in double; the loop is ``csrc/sil_motor_loop.c``.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

import numpy as np

from ..core import cbuild, layout
from ..robot import motors
from ..sim.args import check_run_args
from ..sim.config import MOTOR_SERIES, THETA_EVERY, MotorDrive, SimConfig, SimulationError
from ..sim.result import Layout, SimResult, assemble_result
from . import controllers as cctl
from . import sil

CSRC = Path(__file__).resolve().parent / "csrc"


def _motor_config() -> str:
    idx = {str(r["name"]): int(r["index"]) for r in motors.layout()}
    return "\n".join([
        "/* Written by runtime/sil_motors.py from generated/motors.json. */",
        f"#define SIL_N_M {len(idx)}",
        f"#define SIL_M_KT {idx['torque_constant']}",
        f"#define SIL_M_CV {idx['viscous']}",
        f"#define SIL_M_CC {idx['coulomb']}",
        f"#define SIL_M_WS {idx['coulomb_speed']}",
    ]) + "\n"


def sources(name: str, directory: Path | None = None) -> dict[str, str]:
    """File name -> C text of the voltage SIL loop for controller ``name``
    (``sil_motor_run``)."""
    d = cctl.c_dir(directory)
    base = sil.sources(name, directory)
    out = {k: base[k] for k in ("sbtwr_controller.h", "sbtwr_controller.c", "sil_config.h")}
    out.update({
        "sbtwr_drive.h": (d / "sbtwr_drive.h").read_text(),
        "sbtwr_drive.c": (d / "sbtwr_drive.c").read_text(),
        "sbtwr_motors.h": (d / "sbtwr_motors.h").read_text(),
        "sbtwr_motors.c.inc": (d / "sbtwr_motors.c").read_text(),  # by sil_motor_plant.c
        "sil_motor_config.h": _motor_config(),
        "sil_motor_plant.h": (CSRC / "sil_motor_plant.h").read_text(),
        "sil_motor_plant.c": (CSRC / "sil_motor_plant.c").read_text(),
        "sil_motor_loop.c": (CSRC / "sil_motor_loop.c").read_text(),
    })
    return out


@functools.cache
def _library(name: str, real: str, directory: str, stamp: float) -> ctypes._CFuncPtr:
    lib = ctypes.CDLL(str(cbuild.build_shared(sources(name, Path(directory)), "sil_motor_loop",
                                              extra_flags=cctl.real_flags(real))))
    fn = lib.sil_motor_run
    dp, ci, cd = ctypes.POINTER(ctypes.c_double), ctypes.c_int, ctypes.c_double
    fn.argtypes = [dp, dp, dp, dp, ci, dp, ci, dp, dp, dp, dp, ci, ci, cd, ci, ci, cd, dp, dp,
                   dp]
    fn.restype = ci
    return fn


class SilMotorLoop:
    """The C controller and output stage on the C plant with motors, for one controller, one
    voltage-output ``SimConfig``, one precision."""

    def __init__(self, controller: Any = "smc", cfg: SimConfig | None = None, *,
                 real: str = "double", directory: Path | None = None) -> None:
        self.name = controller if isinstance(controller, str) else controller.name
        self.cfg = cfg or SimConfig(output="voltage")
        self.cfg.validate()
        if self.cfg.wheels:  # the C plant (csrc/sil_plant.c) has the model's equal wheels
            raise SimulationError("SimConfig.wheels: the C SIL plant has equal wheels; run "
                                  "unequal wheels in the compiled loop (sbtwr.sim)")
        if self.cfg.output != "voltage":
            raise SimulationError("SilMotorLoop needs SimConfig(output='voltage'); "
                                  "runtime.sil.SilLoop runs torque output")
        self.real = real
        cctl.real_flags(real)
        d = cctl.c_dir(directory)
        api = cctl.manifest(d)
        if self.name not in api["controllers"]:
            raise KeyError(f"no generated C controller {self.name!r}")
        self.spec = api["controllers"][self.name]
        self.gain_names = tuple(self.spec["gains"])
        self.diag_names = tuple(self.spec["diag"])
        self.n_theta = int(self.spec["n_theta"])
        self.status_codes: dict[str, int] = dict(api["status"])
        stamp = max((d / f).stat().st_mtime for f in ("sbtwr_controller.c", "sbtwr_drive.c",
                                                      "sbtwr_motors.c"))
        self._run = _library(self.name, real, str(d.resolve()), stamp)

    def run(self, x0: np.ndarray, ref: np.ndarray, p_plant: np.ndarray, p_ctrl: np.ndarray,
            gains: np.ndarray, theta0: np.ndarray | None = None,
            theta_every: int = THETA_EVERY, drive: MotorDrive | None = None) -> SimResult:
        """Simulate len(ref) - 1 control periods (arguments as ``ClosedLoop.run`` with
        ``output = "voltage"``; ``drive`` is required; the currents start at 0)."""
        cfg = self.cfg
        if drive is None:
            raise SimulationError("SilMotorLoop.run needs the MotorDrive (drive=...)")
        args = check_run_args(self.name, self.gain_names, self.n_theta, x0, ref, p_plant,
                              p_ctrl, gains, theta0, theta_every, cfg.dt)
        dv = drive.vector()
        nm = (dv.size - 2) // 2
        mp, mc, dr = (np.ascontiguousarray(a) for a in (dv[:nm], dv[nm:2 * nm], dv[2 * nm:]))
        n, nt = args.n, self.n_theta
        X = np.zeros((n, len(layout.state()) + 1))
        LOG = np.zeros((n, len(layout.inputs()) + len(self.diag_names) + len(MOTOR_SERIES) + 1))
        TH = np.zeros((n // theta_every if nt else 0, nt))
        refc = np.ascontiguousarray(args.ref[:n])
        dp = ctypes.POINTER(ctypes.c_double)

        def c(a: np.ndarray) -> Any:
            return a.ctypes.data_as(dp) if a.size else None

        pp, pc = args.pp, args.pc
        done = self._run(c(args.x0), c(args.theta0), c(refc), c(pp),
                         pp.shape[-1] if pp.ndim == 2 else 0, c(pc),
                         pc.shape[-1] if pc.ndim == 2 else 0, c(args.gains), c(mp), c(mc),
                         c(dr), n, theta_every, cfg.dt, cfg.substeps, int(cfg.inductive),
                         cfg.fall_angle, c(X), c(LOG), c(TH))
        if done < 0:
            code = -done - 100
            label = next((k for k, v in self.status_codes.items() if v == code), str(code))
            raise SimulationError(f"the C controller refused its parameters, gains or theta0: "
                                  f"{label}")
        lay = Layout(len(self.diag_names), nt, motors=True)
        return assemble_result(cfg, args, np.hstack([X[:done], LOG[:done]]), TH, lay,
                               self.diag_names)
