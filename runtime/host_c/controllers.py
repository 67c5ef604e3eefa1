"""The generated C controllers (``generated/c/``) on the host, through ctypes.

``library(real)`` compiles ``sbtwr_controller.c`` into a shared library (float or double,
``-DSBTWR_DOUBLE``), cached by content hash (``runtime.cbuild``), and returns a ``CLibrary``;
``CLibrary.controller(name)`` binds one controller by its Program name ("smc",
"fbfn", ...) from the API manifest ``generated/c/sbtwr_c.json``. The state struct
is mirrored as a ctypes Structure and checked against the compiler's ``sizeof``/``offsetof``
(a tiny shim compiled with the library), so a layout mismatch fails loudly.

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


def _shim(api: dict[str, Any]) -> str:
    """C returning sizeof/offsetof of every state struct (checked against ctypes)."""
    lines = ["#include <stddef.h>", '#include "sbtwr_controller.h"']
    for spec in api["controllers"].values():
        t, p = spec["state_type"], spec["prefix"]
        lines.append(f"size_t {p}_host_sizeof(void) {{ return sizeof({t}); }}")
        lines.append(f"size_t {p}_host_offset_magic(void) {{ return offsetof({t}, magic); }}")
    return "\n".join(lines) + "\n"


def sources(directory: Path | None = None) -> dict[str, str]:
    """The controller's C sources (file name -> text) plus the layout shim."""
    d = c_dir(directory)
    api = manifest(d)
    return {"sbtwr_common.h": (d / "sbtwr_common.h").read_text(),
            "sbtwr_controller.h": (d / "sbtwr_controller.h").read_text(),
            "sbtwr_controller.c": (d / "sbtwr_controller.c").read_text(),
            "sbtwr_host_shim.c": _shim(api)}


def real_flags(real: str) -> tuple[str, ...]:
    if real not in REALS:
        raise ValueError(f"real must be 'float' or 'double', got {real!r}")
    return ("-DSBTWR_DOUBLE",) if real == "double" else ()


@dataclass
class State:
    """A controller state owned by Python (the C struct) and its controller."""

    struct: ctypes.Structure
    controller: CController

    def raw(self) -> bytes:
        """The struct's bytes (to check that a call left it untouched)."""
        return ctypes.string_at(ctypes.addressof(self.struct), ctypes.sizeof(self.struct))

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
        active = int(self.struct.active)
        if active not in (0, 1):
            raise CControllerError(f"state.active = {active} (not 0 or 1): state not set up")
        return np.array(self.struct.theta[active][:], dtype=float)

    @property
    def magic(self) -> int:
        return int(self.struct.magic)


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


class CController:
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
        self.struct_type = type(f"{self.prefix}_state", (ctypes.Structure,),
                                {"_fields_": _fields(spec["state_layout"], lib.ctype)})
        c = lib.cdll
        size = getattr(c, f"{self.prefix}_host_sizeof")
        off = getattr(c, f"{self.prefix}_host_offset_magic")
        size.restype = off.restype = ctypes.c_size_t
        if (size(), off()) != (ctypes.sizeof(self.struct_type),
                               self.struct_type.magic.offset):
            raise CControllerError(f"{self.prefix}_state layout differs between C and ctypes")
        arr = ctypes.POINTER(lib.ctype)
        sp = ctypes.POINTER(self.struct_type)
        self._init = self._fn(spec["init"], [arr, arr, sp])
        self._set_params = self._fn(spec["set_params"], [arr, sp])
        self._set_theta = self._fn(spec["set_theta"], [arr, sp]) if spec["set_theta"] else None
        self._step = self._fn(spec["step"], [sp, arr, arr, arr] + ([arr] if self.n_diag else []))
        self.default_gains = self._read(spec["default_gains"], self.n_gains)
        self.theta0 = self._read(spec["theta0"], self.n_theta) if spec["theta0"] else np.zeros(0)

    def _fn(self, name: str, argtypes: list[Any]) -> Any:
        fn = getattr(self.lib.cdll, self.lib.symbol(name))
        fn.argtypes, fn.restype = argtypes, ctypes.c_int32  # sbtwr_status is int32_t
        return fn

    def _read(self, symbol: str, n: int) -> np.ndarray:
        arr = (self.lib.ctype * n).in_dll(self.lib.cdll, self.lib.symbol(symbol))
        return np.array(arr[:], dtype=float)

    def _array(self, values: Any, n: int, what: str) -> ctypes.Array:
        v = np.asarray(values, dtype=float).ravel()
        if v.shape != (n,):
            raise ValueError(f"{what} must have {n} entries, got {v.shape}")
        with np.errstate(over="ignore"):  # a double beyond float's range becomes inf, as in C
            return (self.lib.ctype * n)(*v.astype(self.lib.dtype))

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
            return status, np.zeros(2), st.theta, np.zeros(self.n_diag)
        status, u, diag = self.step(st, x, ref)
        return status, u, st.theta, diag


class CLibrary:
    """``sbtwr_controller.c`` compiled for one precision and loaded."""

    def __init__(self, real: str = "double", directory: Path | None = None,
                 extra_flags: tuple[str, ...] = ()) -> None:
        flags = real_flags(real)
        self.real = real
        self.ctype, self.dtype = REALS[real]
        self.directory = c_dir(directory)
        self.api = manifest(self.directory)
        self.path = cbuild.build_shared(sources(self.directory), "sbtwr_controller",
                                        extra_flags=(*flags, *extra_flags))
        self.cdll = ctypes.CDLL(str(self.path))
        self.status: dict[str, int] = dict(self.api["status"])
        self.suffix: str = self.api["abi_suffix"][real]
        self._controllers: dict[str, CController] = {}

    def symbol(self, name: str) -> str:
        """The linker's name of an API name (the ABI guard appends the precision)."""
        return name + self.suffix

    def controller(self, name: str = "smc") -> CController:
        if name not in self._controllers:
            self._controllers[name] = CController(self, name)
        return self._controllers[name]

    def status_name(self, code: int) -> str:
        for name, value in self.status.items():
            if value == code:
                return name
        return f"unknown status {code}"


@functools.cache
def _library(real: str, directory: str, mtime: float) -> CLibrary:
    return CLibrary(real, Path(directory))


def library(real: str = "double", directory: Path | None = None) -> CLibrary:
    """The compiled library for ``real`` ("float" or "double"), loaded once per process (and
    rebuilt if ``sbtwr_controller.c`` changed)."""
    real_flags(real)
    d = c_dir(directory)
    return _library(real, str(d.resolve()), (d / "sbtwr_controller.c").stat().st_mtime)
