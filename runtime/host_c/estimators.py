"""The generated C estimators (``generated/c/sbtwr_estimator.c``) on the host, through ctypes.

``library(real)`` compiles ``sbtwr_estimator.c`` (with ``sbtwr_controller.c``, which defines the
shared tables) into a shared library, float or double, cached by content hash; ``.estimator(name)``
binds one estimator ("ekf", "cf") from the API manifest ``sbtwr_c.json``. The state struct is
mirrored as a ctypes Structure and checked against the compiler's ``sizeof``/``offsetof``.
Inputs are rounded to ``sbtwr_real`` on the way in; outputs come back as float64 arrays.
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core import cbuild
from . import controllers as cctl


def _shim(api: dict[str, Any]) -> str:
    lines = ["#include <stddef.h>", '#include "sbtwr_estimator.h"']
    for spec in api["estimators"].values():
        t, p = spec["state_type"], spec["prefix"]
        lines.append(f"size_t {p}_host_sizeof(void) {{ return sizeof({t}); }}")
        lines.append(f"size_t {p}_host_offset_magic(void) {{ return offsetof({t}, magic); }}")
    return "\n".join(lines) + "\n"


def sources(directory: Path | None = None) -> dict[str, str]:
    """The estimators' C sources (file name -> text), the controller's shared definitions and
    the layout shim."""
    d = cctl.c_dir(directory)
    api = cctl.manifest(d)
    names = ("sbtwr_common.h", "sbtwr_controller.h", "sbtwr_controller.c", "sbtwr_estimator.h",
             "sbtwr_estimator.c")
    return {**{n: (d / n).read_text() for n in names}, "sbtwr_est_shim.c": _shim(api)}


@dataclass
class EstState:
    """An estimator state owned by Python (the C struct)."""

    struct: ctypes.Structure
    estimator: CEstimator

    def raw(self) -> bytes:
        return ctypes.string_at(ctypes.addressof(self.struct), ctypes.sizeof(self.struct))

    def current(self) -> bytes:
        """The bytes of the state's value (everything but the inactive half of est, which a
        failed step may use as scratch)."""
        s = self.struct
        a = int(s.active)
        half = bytes(s.est[a]) if a in (0, 1) else b"<bad active>"
        return bytes(s.params) + bytes(s.config) + half + bytes(ctypes.c_uint32(s.active)) + \
            bytes(ctypes.c_uint32(s.magic))

    @property
    def est(self) -> np.ndarray:
        """The current est (N_EST values)."""
        a = int(self.struct.active)
        if a not in (0, 1):
            raise cctl.CControllerError(f"state.active = {a}: state not set up")
        return np.array(self.struct.est[a][:], dtype=float)


class CEstimator:
    """One generated estimator: init / set_params / step on ``EstState`` objects."""

    def __init__(self, lib: CEstimatorLibrary, name: str) -> None:
        spec = lib.api.get("estimators", {}).get(name)
        if spec is None:
            raise KeyError(f"no generated C estimator {name!r}")
        self.lib, self.name, self.spec = lib, name, spec
        self.prefix: str = spec["prefix"]
        self.n_est: int = spec["n_est"]
        self.n_config: int = spec["n_config"]
        self.bits: dict[str, int] = dict(spec["sample_bits"])
        real = lib.ctype
        fields = [("params", real * lib.api["n_params"]), ("config", real * self.n_config),
                  ("est", (real * self.n_est) * 2), ("active", ctypes.c_uint32),
                  ("busy", ctypes.c_uint32), ("magic", ctypes.c_uint32)]
        self.struct_type = type(f"{self.prefix}_state", (ctypes.Structure,),
                                {"_fields_": fields})
        c = lib.cdll
        size = getattr(c, f"{self.prefix}_host_sizeof")
        off = getattr(c, f"{self.prefix}_host_offset_magic")
        size.restype = off.restype = ctypes.c_size_t
        if (size(), off()) != (ctypes.sizeof(self.struct_type),
                               self.struct_type.magic.offset):
            raise cctl.CControllerError(f"{self.prefix}_state layout differs between C and "
                                        "ctypes")
        arr = ctypes.POINTER(real)
        sp = ctypes.POINTER(self.struct_type)
        self._init = self._fn(spec["init"], [arr, arr, arr, sp])
        self._set_params = self._fn(spec["set_params"], [arr, sp])
        self._step = self._fn(spec["step"], [sp, arr, arr, arr, arr, ctypes.c_uint32, arr])
        est = getattr(c, lib.symbol(spec["estimate"]))
        est.argtypes, est.restype = [sp], arr
        self._estimate = est
        self.default_config = np.array((real * self.n_config).in_dll(
            c, lib.symbol(spec["default_config"]))[:], dtype=float)

    def _fn(self, name: str, argtypes: list[Any]) -> Any:
        fn = getattr(self.lib.cdll, self.lib.symbol(name))
        fn.argtypes, fn.restype = argtypes, ctypes.c_int32  # sbtwr_status
        return fn

    def _array(self, values: Any, n: int, what: str) -> Any:
        if values is None:
            return None
        v = np.asarray(values, dtype=float).ravel()
        if v.shape != (n,):
            raise ValueError(f"{what} must have {n} entries, got {v.shape}")
        with np.errstate(over="ignore"):
            return (self.lib.ctype * n)(*v.astype(self.lib.dtype))

    def new_state(self) -> EstState:
        return EstState(self.struct_type(), self)

    def init(self, state: EstState, params: Any, config: Any, x0: Any) -> int:
        return int(self._init(self._array(params, self.lib.api["n_params"], "params"),
                              self._array(config, self.n_config, "config"),
                              self._array(x0, 7, "x0"), ctypes.byref(state.struct)))

    def set_params(self, state: EstState, params: Any) -> int:
        return int(self._set_params(self._array(params, self.lib.api["n_params"], "params"),
                                    ctypes.byref(state.struct)))

    def valid_mask(self, imu: bool, encoders: bool) -> int:
        return (self.bits["IMU"] if imu else 0) | (self.bits["ENCODERS"] if encoders else 0)

    def step(self, state: EstState, u: Any, gyro: Any, accel: Any, dphi: Any, valid: int,
             x_init: float = 0.0) -> tuple[int, np.ndarray]:
        """``<prefix>_step``: (status, x_out[7]); x_out is pre-filled with ``x_init`` (so a test
        sees that an error left it untouched). gyro/accel/dphi may be None (NULL)."""
        x_out = (self.lib.ctype * 7)(*([x_init] * 7))
        status = self._step(ctypes.byref(state.struct), self._array(u, 2, "u"),
                            self._array(gyro, 3, "gyro"), self._array(accel, 3, "accel"),
                            self._array(dphi, 2, "dphi"), ctypes.c_uint32(valid), x_out)
        return int(status), np.array(x_out[:], dtype=float)

    def estimate(self, state: EstState) -> np.ndarray | None:
        ptr = self._estimate(ctypes.byref(state.struct))
        if not ptr:
            return None
        return np.array(ptr[:self.n_est], dtype=float)


class CEstimatorLibrary:
    """``sbtwr_estimator.c`` compiled for one precision and loaded."""

    def __init__(self, real: str = "double", directory: Path | None = None) -> None:
        flags = cctl.real_flags(real)
        self.real = real
        self.ctype, self.dtype = cctl.REALS[real]
        self.directory = cctl.c_dir(directory)
        self.api = cctl.manifest(self.directory)
        self.path = cbuild.build_shared(sources(self.directory), "sbtwr_estimator",
                                        extra_flags=flags)
        self.cdll = ctypes.CDLL(str(self.path))
        self.status: dict[str, int] = dict(self.api["status"])
        self.suffix: str = self.api["abi_suffix"][real]
        self._estimators: dict[str, CEstimator] = {}

    def symbol(self, name: str) -> str:
        """The linker's name of an API name (the ABI guard appends the precision)."""
        return name + self.suffix

    def estimator(self, name: str = "ekf") -> CEstimator:
        if name not in self._estimators:
            self._estimators[name] = CEstimator(self, name)
        return self._estimators[name]


@functools.cache
def _library(real: str, directory: str, mtime: float) -> CEstimatorLibrary:
    return CEstimatorLibrary(real, Path(directory))


def library(real: str = "double", directory: Path | None = None) -> CEstimatorLibrary:
    """The compiled estimator library for ``real``, loaded once per process."""
    cctl.real_flags(real)
    d = cctl.c_dir(directory)
    return _library(real, str(d.resolve()), (d / "sbtwr_estimator.c").stat().st_mtime)
