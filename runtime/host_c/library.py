"""One ctypes binding for every generated C unit (``generated/c/``) on the host.

``library(real)`` compiles every unit the folder holds (``sbtwr_controller.c`` and, beside it,
``sbtwr_estimator.c``, ``sbtwr_model.c``, ``sbtwr_sensors.c``, ``sbtwr_motors.c``,
``sbtwr_drive.c``, ``sbtwr_track.c``) into one shared library, float or double
(``-DSBTWR_DOUBLE``), cached by content hash (``sbtwr.core.cbuild``), and returns a ``CLibrary``:

* ``.controller(name)`` binds one controller ("smc", "fbfn", ...) and ``.estimator(name)`` one
  estimator ("ekf", "cf") from the API manifest ``sbtwr_c.json``; their state structs are
  mirrored as ctypes Structures and checked against the compiler's ``sizeof``/``offsetof`` (a
  tiny shim compiled with the library), so a layout mismatch fails loudly;
* ``.function(name)`` binds one flat function of the model, sensor, motor, drive or track
  units ("dynamics", "sensors", "wheel_rates", "output_stage", "track", ...) with the sizes
  the manifest gives.

Arrays cross the boundary as ``sbtwr_real`` (float32 or float64); inputs are rounded to that
type on the way in, outputs returned as float64 numpy arrays.
"""

from __future__ import annotations

import ctypes
import functools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core import artifacts, cbuild

REALS = {"float": (ctypes.c_float, np.float32), "double": (ctypes.c_double, np.float64)}
#: The generated C units (header, source) in link order, and the manifest groups of the flat
#: functions each one defines; the controller unit defines the shared tables the others use.
UNITS = {
    "controller": ("sbtwr_controller.h", "sbtwr_controller.c", ()),
    "estimator": ("sbtwr_estimator.h", "sbtwr_estimator.c", ()),
    "model": ("sbtwr_model.h", "sbtwr_model.c", ("model",)),
    "sensors": ("sbtwr_sensors.h", "sbtwr_sensors.c", ("sensors",)),
    "motors": ("sbtwr_motors.h", "sbtwr_motors.c", ("motors",)),
    "drive": ("sbtwr_drive.h", "sbtwr_drive.c", ("drive",)),
    "track": ("sbtwr_track.h", "sbtwr_track.c", ("track",)),
}
#: The header every unit includes (sbtwr_real, the status codes, the layouts, the helpers).
COMMON = "sbtwr_common.h"
#: The manifest groups whose entries have a state struct (checked by the shim).
STATEFUL = ("controllers", "estimators")


class CControllerError(RuntimeError):
    """The generated C library is missing, inconsistent, or a call was refused."""


def c_dir(path: Path | None = None) -> Path:
    """``generated/c`` (or ``$SBTWR_GENERATED/c``), or ``path``."""
    d = Path(path) if path is not None else artifacts.generated_dir() / "c"
    if not (d / "sbtwr_c.json").is_file():
        raise CControllerError(f"{d} holds no generated C library (no sbtwr_c.json): "
                               "run `make derive`")
    return d


def manifest(directory: Path | None = None) -> dict[str, Any]:
    """The C API manifest (payload of ``sbtwr_c.json``)."""
    return json.loads((c_dir(directory) / "sbtwr_c.json").read_text())["data"]


def real_flags(real: str) -> tuple[str, ...]:
    """The compiler flags of a precision ("float" or "double"); ValueError for another."""
    if real not in REALS:
        raise ValueError(f"real must be 'float' or 'double', got {real!r}")
    return ("-DSBTWR_DOUBLE",) if real == "double" else ()


def units(directory: Path | None = None) -> tuple[str, ...]:
    """The units (``UNITS`` keys) whose source the folder holds."""
    d = c_dir(directory)
    return tuple(u for u, (_, c, _) in UNITS.items() if (d / c).is_file())


def _shim(api: dict[str, Any], present: tuple[str, ...]) -> str:
    """C returning sizeof/offsetof of every state struct (checked against ctypes)."""
    lines = ["#include <stddef.h>", *(f'#include "{UNITS[u][0]}"' for u in present)]
    groups = [g for g, u in zip(STATEFUL, ("controller", "estimator"), strict=True)
              if u in present]
    for group in groups:
        for spec in api.get(group, {}).values():
            t, p = spec["state_type"], spec["prefix"]
            lines.append(f"size_t {p}_host_sizeof(void) {{ return sizeof({t}); }}")
            lines.append(f"size_t {p}_host_offset_magic(void) "
                         f"{{ return offsetof({t}, magic); }}")
    return "\n".join(lines) + "\n"


def sources(directory: Path | None = None) -> dict[str, str]:
    """Every unit's C sources the folder holds (file name -> text) plus the layout shim."""
    d = c_dir(directory)
    present = units(d)
    out = {f: (d / f).read_text() for u in present for f in UNITS[u][:2]}
    if (d / COMMON).is_file():
        out[COMMON] = (d / COMMON).read_text()
    out["sbtwr_host_shim.c"] = _shim(manifest(d), present)
    return out


class _Bound:
    """What a bound controller and estimator share: the library, their symbols, the input
    arrays and the check of their state struct's layout."""

    lib: CLibrary
    prefix: str

    def _fn(self, name: str, argtypes: list[Any]) -> Any:
        fn = getattr(self.lib.cdll, self.lib.symbol(name))
        fn.argtypes, fn.restype = argtypes, ctypes.c_int32  # sbtwr_status is int32_t
        return fn

    def _array(self, values: Any, n: int, what: str) -> Any:
        """``values`` as a ``sbtwr_real[n]`` (None stays None: a NULL argument)."""
        if values is None:
            return None
        return self.lib.array(values, n, what)

    def _struct(self, fields: list[tuple[str, Any]]) -> type[ctypes.Structure]:
        """The state Structure, its sizeof and offsetof(magic) checked against the C's."""
        struct = type(f"{self.prefix}_state", (ctypes.Structure,), {"_fields_": fields})
        c = self.lib.cdll
        size = getattr(c, f"{self.prefix}_host_sizeof")
        off = getattr(c, f"{self.prefix}_host_offset_magic")
        size.restype = off.restype = ctypes.c_size_t
        if (size(), off()) != (ctypes.sizeof(struct), struct.magic.offset):
            raise CControllerError(f"{self.prefix}_state layout differs between C and ctypes")
        return struct

    def _read(self, symbol: str, n: int) -> np.ndarray:
        arr = (self.lib.ctype * n).in_dll(self.lib.cdll, self.lib.symbol(symbol))
        return np.array(arr[:], dtype=float)


@dataclass
class _StateBase:
    struct: ctypes.Structure

    def raw(self) -> bytes:
        """The struct's bytes (to check that a call left it untouched)."""
        return ctypes.string_at(ctypes.addressof(self.struct), ctypes.sizeof(self.struct))

    def _active(self) -> int:
        a = int(self.struct.active)
        if a not in (0, 1):
            raise CControllerError(f"state.active = {a} (not 0 or 1): state not set up")
        return a


@dataclass
class State(_StateBase):
    """A controller state owned by Python (the C struct) and its controller."""

    controller: CController

    def current(self) -> bytes:
        """The bytes of the state's value: everything but the inactive half of the adaptive
        controllers' theta double buffer, which a failed step may use as scratch."""
        if not self.controller.n_theta:
            return self.raw()
        s = self.struct
        active = int(s.active)
        out = bytes(s.params) + bytes(s.gains)
        for name in ("theta", "theta_lo"):
            if hasattr(s, name):
                out += bytes(getattr(s, name)[active]) if active in (0, 1) else b"<bad active>"
        return out + bytes(ctypes.c_uint32(s.active)) + bytes(ctypes.c_uint32(s.seq)) + \
            bytes(ctypes.c_uint32(s.magic))

    @property
    def params(self) -> np.ndarray:
        return np.array(self.struct.params[:], dtype=float)

    @property
    def gains(self) -> np.ndarray:
        return np.array(self.struct.gains[:], dtype=float)

    @property
    def theta(self) -> np.ndarray:
        if not self.controller.n_theta:
            return np.zeros(0)
        return np.array(self.struct.theta[self._active()][:], dtype=float)

    @property
    def magic(self) -> int:
        return int(self.struct.magic)


@dataclass
class EstState(_StateBase):
    """An estimator state owned by Python (the C struct)."""

    estimator: CEstimator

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
        return np.array(self.struct.est[self._active()][:], dtype=float)


def _fields(layout: list[list[Any]], real: Any) -> list[tuple[str, Any]]:
    """ctypes fields of a state struct from its layout in sbtwr_c.json ([name, type, shape])."""
    types = {"sbtwr_real": real, "uint32_t": ctypes.c_uint32}
    out: list[tuple[str, Any]] = []
    for name, ctype, shape in layout:
        t = types[ctype]
        for n in reversed(shape):
            t = t * n
        out.append((name, t))
    return out


class CController(_Bound):
    """One generated controller: init / set_params / set_theta / step on ``State`` objects."""

    def __init__(self, lib: CLibrary, name: str) -> None:
        spec = lib.api["controllers"].get(name)
        if spec is None:
            raise KeyError(f"no generated C controller {name!r}; have "
                           f"{', '.join(lib.api['controllers'])}")
        self.lib, self.name, self.spec = lib, name, spec
        self.prefix: str = spec["prefix"]
        self.n_gains: int = spec["n_gains"]
        self.n_diag: int = spec["n_diag"]
        self.n_theta: int = spec["n_theta"]
        self.gain_names: tuple[str, ...] = tuple(spec["gains"])
        self.diag_names: tuple[str, ...] = tuple(spec["diag"])
        self.struct_type = self._struct(_fields(spec["state_layout"], lib.ctype))
        arr = ctypes.POINTER(lib.ctype)
        sp = ctypes.POINTER(self.struct_type)
        self._init = self._fn(spec["init"], [arr, arr, sp])
        self._set_params = self._fn(spec["set_params"], [arr, sp])
        self._set_theta = self._fn(spec["set_theta"], [arr, sp]) if spec["set_theta"] else None
        self._step = self._fn(spec["step"], [sp, arr, arr, arr] + ([arr] if self.n_diag else []))
        self.default_gains = self._read(spec["default_gains"], self.n_gains)
        self.theta0 = self._read(spec["theta0"], self.n_theta) if spec["theta0"] else np.zeros(0)

    def new_state(self) -> State:
        """A zeroed (uninitialised) state."""
        return State(self.struct_type(), self)

    def init(self, state: State, params: Any, gains: Any) -> int:
        """``<prefix>_init``: the status code."""
        n_p = self.lib.api["n_params"]
        return int(self._init(self._array(params, n_p, "params"),
                              self._array(gains, self.n_gains, "gains"),
                              ctypes.byref(state.struct)))

    def set_params(self, state: State, params: Any) -> int:
        return int(self._set_params(self._array(params, self.lib.api["n_params"], "params"),
                                    ctypes.byref(state.struct)))

    def set_theta(self, state: State, theta: Any) -> int:
        if self._set_theta is None:
            raise CControllerError(f"{self.name} is not adaptive")
        return int(self._set_theta(self._array(theta, self.n_theta, "theta"),
                                   ctypes.byref(state.struct)))

    def step(self, state: State, x: Any, ref: Any, diag_init: float = 0.0, *,
             with_diag: bool = True) -> tuple[int, np.ndarray, np.ndarray]:
        """``<prefix>_step``: (status, u[n_u], diag[n_diag]). diag_out is pre-filled with
        ``diag_init`` (so a test can see that an error left it untouched); with ``with_diag``
        False the step gets NULL for it (the firmware call) and diag is returned as NaN."""
        api = self.lib.api
        u = (self.lib.ctype * api["n_u"])()
        fill = diag_init if with_diag else float("nan")
        diag = (self.lib.ctype * max(self.n_diag, 1))(*([fill] * max(self.n_diag, 1)))
        extra = ([diag] if with_diag else [None]) if self.n_diag else []
        status = self._step(ctypes.byref(state.struct), self._array(x, api["n_x"], "x"),
                            self._array(ref, api["n_ref"], "ref"), u, *extra)
        return int(status), np.array(u[:], dtype=float), np.array(diag[:self.n_diag],
                                                                   dtype=float)

    def evaluate(self, x: Any, ref: Any, params: Any, gains: Any, theta: Any = None
                 ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """init (+ set_theta) + step on a fresh state: (status, u, theta_next, diag).

        The status is the first non-OK one of the calls; theta_next is the state's theta after
        the step (empty for a non-adaptive controller).
        """
        st = self.new_state()
        status = self.init(st, params, gains)
        if status == 0 and self.n_theta and theta is not None:
            status = self.set_theta(st, theta)
        if status != 0:
            return status, np.zeros(self.lib.api["n_u"]), st.theta, np.zeros(self.n_diag)
        status, u, diag = self.step(st, x, ref)
        return status, u, st.theta, diag


class CEstimator(_Bound):
    """One generated estimator: init / set_params / step on ``EstState`` objects."""

    def __init__(self, lib: CLibrary, name: str) -> None:
        spec = lib.api.get("estimators", {}).get(name)
        if spec is None:
            raise KeyError(f"no generated C estimator {name!r}")
        self.lib, self.name, self.spec = lib, name, spec
        self.prefix: str = spec["prefix"]
        self.n_est: int = spec["n_est"]
        self.n_config: int = spec["n_config"]
        self.bits: dict[str, int] = dict(spec["sample_bits"])
        self.n_z: int = int(spec["n_z"])
        self.z: dict[str, dict[str, int]] = dict(spec["z"])
        self.n_v, self.n_m = int(spec["n_v"]), int(spec["n_m"])
        real = lib.ctype
        self.struct_type = self._struct([
            ("params", real * lib.api["n_params"]), ("config", real * self.n_config),
            ("est", (real * self.n_est) * 2), ("active", ctypes.c_uint32),
            ("busy", ctypes.c_uint32), ("magic", ctypes.c_uint32)])
        arr = ctypes.POINTER(real)
        sp = ctypes.POINTER(self.struct_type)
        self._init = self._fn(spec["init"], [arr, arr, arr, sp])
        self._set_params = self._fn(spec["set_params"], [arr, sp])
        self._set_config = self._fn(spec["set_config"], [arr, sp])
        self._step = self._fn(spec["step"], [sp, arr, arr, arr, arr, ctypes.c_uint32, arr])
        est = getattr(lib.cdll, lib.symbol(spec["estimate"]))
        est.argtypes, est.restype = [sp], arr
        self._estimate = est
        self.default_config = self._read(spec["default_config"], self.n_config)

    def new_state(self) -> EstState:
        return EstState(self.struct_type(), self)

    def init(self, state: EstState, params: Any, config: Any, x0: Any) -> int:
        return int(self._init(self._array(params, self.lib.api["n_params"], "params"),
                              self._array(config, self.n_config, "config"),
                              self._array(x0, self.lib.api["n_x"], "x0"),
                              ctypes.byref(state.struct)))

    def set_params(self, state: EstState, params: Any) -> int:
        return int(self._set_params(self._array(params, self.lib.api["n_params"], "params"),
                                    ctypes.byref(state.struct)))

    def set_config(self, state: EstState, config: Any) -> int:
        return int(self._set_config(self._array(config, self.n_config, "config"),
                                    ctypes.byref(state.struct)))

    def valid_mask(self, imu: bool = False, encoders: bool = False, **groups: bool) -> int:
        """The bit mask of the delivered sample groups, by group name."""
        on = {"IMU": imu, "ENCODERS": encoders} | {k.upper(): v for k, v in groups.items()}
        return sum(bit for name, bit in self.bits.items() if on.get(name, False))

    def pack(self, **entries: Any) -> np.ndarray:
        """z from its entries by name (``gyro=..., dphi=...``); entries not given are 0."""
        z = np.zeros(self.n_z)
        for name, v in entries.items():
            r = self.z[name]
            z[r["index"]:r["index"] + r["size"]] = np.asarray(v, dtype=float).ravel()
        return z

    def step(self, state: EstState, u: Any, z: Any, valid: int, x_init: float = 0.0, *,
             V: Any = None, m: Any = None) -> tuple[int, np.ndarray]:
        """``<prefix>_step``: (status, x_out[n_x]); x_out is pre-filled with ``x_init`` (so a
        test sees that an error left it untouched). z (``pack``), V and m may be None
        (NULL)."""
        api = self.lib.api
        x_out = (self.lib.ctype * api["n_x"])(*([x_init] * api["n_x"]))
        status = self._step(ctypes.byref(state.struct), self._array(u, api["n_u"], "u"),
                            self._array(V, self.n_v, "V"), self._array(m, self.n_m, "m"),
                            self._array(z, self.n_z, "z"), ctypes.c_uint32(valid), x_out)
        return int(status), np.array(x_out[:], dtype=float)

    def estimate(self, state: EstState) -> np.ndarray | None:
        ptr = self._estimate(ctypes.byref(state.struct))
        if not ptr:
            return None
        return np.array(ptr[:self.n_est], dtype=float)


class CFunction:
    """One flat generated function (model, sensors, motors, drive): inputs and outputs sized
    by the manifest; a call returns (status, outputs), status 0 for the functions that return
    none (``void``)."""

    def __init__(self, lib: CLibrary, name: str, spec: dict[str, Any]) -> None:
        self.lib, self.name, self.spec = lib, name, spec
        self.args: tuple[tuple[str, int], ...] = tuple((a, int(n)) for a, n in spec["args"])
        self.outs: tuple[tuple[str, int], ...] = tuple((a, int(n)) for a, n in spec["outs"])
        self._fn = getattr(lib.cdll, lib.symbol(spec["function"]))
        arr = ctypes.POINTER(lib.ctype)
        self._fn.argtypes = [arr] * (len(self.args) + len(self.outs))
        self._fn.restype = ctypes.c_int32 if spec.get("returns") else None

    def __call__(self, *inputs: Any) -> tuple[int, list[np.ndarray]]:
        if len(inputs) != len(self.args):
            raise ValueError(f"{self.name} takes {len(self.args)} inputs "
                             f"({', '.join(a for a, _ in self.args)}); got {len(inputs)}")
        ins = [self.lib.array(v, n, a) for v, (a, n) in zip(inputs, self.args, strict=True)]
        outs = [(self.lib.ctype * n)() for _, n in self.outs]
        status = self._fn(*ins, *outs)
        return int(status or 0), [np.array(o[:], dtype=float) for o in outs]


class CLibrary:
    """Every generated C unit of a folder compiled for one precision and loaded."""

    def __init__(self, real: str = "double", directory: Path | None = None,
                 extra_flags: tuple[str, ...] = ()) -> None:
        flags = real_flags(real)
        self.real = real
        self.ctype, self.dtype = REALS[real]
        self.directory = c_dir(directory)
        self.api = manifest(self.directory)
        self.units = units(self.directory)
        self.path = cbuild.build_shared(sources(self.directory), "sbtwr_c",
                                        extra_flags=(*flags, *extra_flags))
        self.cdll = ctypes.CDLL(str(self.path))
        self.status: dict[str, int] = dict(self.api["status"])
        self.suffix: str = self.api["abi_suffix"][real]
        self._bound: dict[tuple[str, str], Any] = {}

    def symbol(self, name: str) -> str:
        """The linker's name of an API name (the ABI guard appends the precision)."""
        return name + self.suffix

    def array(self, values: Any, n: int, what: str) -> ctypes.Array:
        """``values`` rounded to ``sbtwr_real[n]``; ValueError naming ``what`` if the size
        differs."""
        v = np.asarray(values, dtype=float).ravel()
        if v.shape != (n,):
            raise ValueError(f"{what} must have {n} entries, got {v.shape}")
        with np.errstate(over="ignore"):  # a double beyond float's range becomes inf, as in C
            return (self.ctype * n)(*v.astype(self.dtype))

    def _get(self, kind: str, name: str, make: Any) -> Any:
        if (kind, name) not in self._bound:
            self._bound[kind, name] = make()
        return self._bound[kind, name]

    def controller(self, name: str = "smc") -> CController:
        return self._get("controller", name, lambda: CController(self, name))

    def estimator(self, name: str = "ekf") -> CEstimator:
        if "estimator" not in self.units:
            raise CControllerError(f"{self.directory} holds no sbtwr_estimator.c")
        return self._get("estimator", name, lambda: CEstimator(self, name))

    def function(self, name: str) -> CFunction:
        """A flat function of the model, sensor, motor or drive units by its manifest name."""
        for unit in self.units:
            for group in UNITS[unit][2]:
                spec = self.api.get(group, {}).get(name)
                if spec is not None:
                    return self._get("function", name, lambda s=spec: CFunction(self, name, s))
        raise KeyError(f"no generated C function {name!r} in {self.directory}")

    def status_name(self, code: int) -> str:
        for name, value in self.status.items():
            if value == code:
                return name
        return f"unknown status {code}"


@functools.cache
def _library(real: str, directory: str, stamp: float) -> CLibrary:
    return CLibrary(real, Path(directory))


def library(real: str = "double", directory: Path | None = None) -> CLibrary:
    """The compiled library for ``real`` ("float" or "double"), loaded once per process (and
    rebuilt if a unit's source changed)."""
    real_flags(real)
    d = c_dir(directory)
    stamp = max((d / UNITS[u][1]).stat().st_mtime for u in units(d))
    return _library(real, str(d.resolve()), stamp)
