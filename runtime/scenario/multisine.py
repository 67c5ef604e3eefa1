"""``shape = "multisine"``: speed and yaw-rate references as sums of sines, for experiments
that excite a robot for identification (``sbtwr excite`` designs them).

```toml
[reference]
shape = "multisine"
speed = 0.0                      # mean speed [m/s]
frequencies = [0.2, 0.5, 1.1]    # [Hz]
speed_amplitudes = [0.2, 0.1, 0.05]   # [m/s], one per frequency
yaw_amplitudes = [0.8, 0.0, 0.4]      # [rad/s], one per frequency
phases = [0.0, 1.3, 2.1]         # [rad], optional: Schroeder's phases by default
ramp = 2.0                       # [s] the envelope rises from rest (quintic smoothstep)
dither = { amplitude = 0.02, band = [5.0, 40.0] }   # optional torque dither [N m], [Hz]
```

v_r(t) = e(t) (speed + sum_i a_i sin(2 pi f_i t + phi_i)) and omega_r(t) = e(t) sum_i b_i
sin(2 pi f_i t + phi_i + pi/2) with the envelope e the quintic smoothstep over ``ramp``; their
derivatives analytic; the pose integrates (8) (theta_r' = omega_r, x_r' = v_r cos theta_r,
y_r' = v_r sin theta_r) by the trapezoidal rule on a 0.5 ms grid from t = 0, interpolated.
Schroeder's phases phi_i = -pi i (i - 1) / n keep the crest factor low (Schroeder 1970).

The optional torque ``dither`` is added to the controller's output torques (before the motors'
output stage; ``sbtwr.sim.step``, host backend), so that the wheels accelerate relative to the
body above the controller's bandwidth (the rotor inertia's and the friction's information):
per wheel, d(t) = e(t) sum_j c sin(2 pi g_j t + psi_j) over ``DITHER_COMPONENTS`` frequencies
g_j spaced geometrically over ``band``, c = amplitude sqrt(2 / n) so that the dither's RMS is
``amplitude``, psi_j Schroeder's phases on the right wheel and those plus pi / 2 on the left
(the sum and the difference of the wheels, pitch and yaw, both excited).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..sim.dither import Dither
from .trajectory import Reference, ReferenceSpecError

KEYS = {"shape", "ramp", "allow_infeasible", "speed", "frequencies", "speed_amplitudes",
        "yaw_amplitudes", "phases", "dither"}
GRID = 5e-4  # s, the pose's integration step
#: Sines of the torque dither.
DITHER_COMPONENTS = 8


def schroeder(n: int) -> np.ndarray:
    """Schroeder's low-crest-factor phases for n components [rad]."""
    i = np.arange(1, n + 1)
    return -np.pi * i * (i - 1) / n


def _envelope(t: np.ndarray, ramp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e, e', e'') of the quintic smoothstep over [0, ramp]."""
    if ramp <= 0:
        one = np.ones_like(t)
        return one, 0 * one, 0 * one
    u = np.clip(t / ramp, 0.0, 1.0)
    inside = (t > 0) & (t < ramp)
    e = 10 * u**3 - 15 * u**4 + 6 * u**5
    de = np.where(inside, (30 * u**2 - 60 * u**3 + 30 * u**4) / ramp, 0.0)
    dde = np.where(inside, (60 * u - 180 * u**2 + 120 * u**3) / ramp**2, 0.0)
    return e, de, dde


@dataclass(frozen=True)
class MultisineReference(Reference):
    """The multisine reference (module docstring)."""

    speed: float = 0.0
    frequencies: tuple[float, ...] = ()
    speed_amplitudes: tuple[float, ...] = ()
    yaw_amplitudes: tuple[float, ...] = ()
    phases: tuple[float, ...] = ()
    ramp: float = 2.0
    dither_amplitude: float = 0.0  # N m, RMS per wheel
    dither_band: tuple[float, float] = (0.0, 0.0)  # Hz

    @property
    def has_dither(self) -> bool:
        return self.dither_amplitude > 0.0

    def dither_stage(self, dt: float) -> Dither:
        """The dither as the loops' stage block at the control period ``dt`` [s]
        (``sbtwr.sim.dither``: the frequencies rounded to 2^-32 cycles per period)."""
        n = DITHER_COMPONENTS
        return Dither.of(np.geomspace(self.dither_band[0], self.dither_band[1], n),
                         schroeder(n), self.dither_amplitude * np.sqrt(2.0 / n), self.ramp, dt)

    def dither(self, t: np.ndarray) -> np.ndarray:
        """(n, 2) the torque dither [N m] on [right, left] at t (module docstring)."""
        n = DITHER_COMPONENTS
        g = np.geomspace(self.dither_band[0], self.dither_band[1], n)[:, None]
        psi = schroeder(n)[:, None]
        c = self.dither_amplitude * np.sqrt(2.0 / n)
        e = _envelope(np.asarray(t, dtype=float), self.ramp)[0]
        arg = 2 * np.pi * g * np.asarray(t, dtype=float)[None, :] + psi
        right = c * np.sin(arg).sum(0)
        left = c * np.sin(arg + np.pi / 2).sum(0)
        return np.stack([e * right, e * left], axis=1)

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """(v_r, omega_r, v_r', omega_r') at t."""
        f = np.asarray(self.frequencies)[:, None]
        w = 2 * np.pi * f
        arg = w * t[None, :] + np.asarray(self.phases)[:, None]
        a, b = np.asarray(self.speed_amplitudes)[:, None], np.asarray(self.yaw_amplitudes)[:, None]
        sv, dsv = self.speed + (a * np.sin(arg)).sum(0), (a * w * np.cos(arg)).sum(0)
        sw, dsw = (b * np.cos(arg)).sum(0), (-b * w * np.sin(arg)).sum(0)
        e, de, _ = _envelope(t, self.ramp)
        return e * sv, e * sw, de * sv + e * dsv, de * sw + e * dsw

    def _rows(self, tt: np.ndarray) -> np.ndarray:
        t_end = max(float(np.max(tt)), 0.0)
        grid = np.arange(0.0, t_end + 2 * GRID, GRID)
        v, om, _, _ = self.rates(grid)
        theta = np.concatenate([[0.0], np.cumsum(0.5 * (om[1:] + om[:-1]) * GRID)])
        vx, vy = v * np.cos(theta), v * np.sin(theta)
        x = np.concatenate([[0.0], np.cumsum(0.5 * (vx[1:] + vx[:-1]) * GRID)])
        y = np.concatenate([[0.0], np.cumsum(0.5 * (vy[1:] + vy[:-1]) * GRID)])
        vr, wr, dv, dw = self.rates(tt)
        return np.stack([np.interp(tt, grid, x), np.interp(tt, grid, y),
                         np.interp(tt, grid, theta), vr, wr, dv, dw], axis=1)


def _numbers(spec: Mapping[str, object], key: str, n: int | None) -> tuple[float, ...]:
    val = spec.get(key)
    ok = isinstance(val, list) and all(
        isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v) for v in val)
    if not ok or (n is not None and len(val) != n) or not val:  # type: ignore[arg-type]
        count = f"{n} " if n is not None else ""
        raise ReferenceSpecError(f"reference: {key} = {val!r}: must be a list of {count}"
                                 "finite numbers (one per frequency)")
    return tuple(float(v) for v in val)  # type: ignore[union-attr]


def make(spec: Mapping[str, Any], frozen: tuple, ramp: float, allow: bool) -> MultisineReference:
    """The reference of a checked [reference] table with shape = "multisine"."""
    freqs = _numbers(spec, "frequencies", None)
    if any(f <= 0 for f in freqs):
        raise ReferenceSpecError(f"reference: frequencies = {list(freqs)!r}: must be > 0 [Hz]")
    n = len(freqs)
    zeros = [0.0] * n
    amps_v = _numbers({**spec, "speed_amplitudes": spec.get("speed_amplitudes", zeros)},
                      "speed_amplitudes", n)
    amps_w = _numbers({**spec, "yaw_amplitudes": spec.get("yaw_amplitudes", zeros)},
                      "yaw_amplitudes", n)
    phases = (_numbers(spec, "phases", n) if "phases" in spec else tuple(schroeder(n)))
    amp, band = _dither(spec.get("dither"))
    speed = spec.get("speed", 0.0)
    if isinstance(speed, bool) or not isinstance(speed, int | float) or not np.isfinite(speed):
        raise ReferenceSpecError(f"reference: speed = {speed!r}: must be a finite number [m/s]")
    return MultisineReference("multisine", frozen, speed=float(speed), frequencies=freqs,
                              speed_amplitudes=amps_v, yaw_amplitudes=amps_w, phases=phases,
                              ramp=ramp, allow_infeasible=allow, dither_amplitude=amp,
                              dither_band=band)


def _dither(val: object) -> tuple[float, tuple[float, float]]:
    """(amplitude [N m], band [Hz]) of a checked ``dither`` table (absent: no dither)."""
    if val is None:
        return 0.0, (0.0, 0.0)
    ok = isinstance(val, Mapping) and set(val) <= {"amplitude", "band"} and "amplitude" in val
    amp = val.get("amplitude") if isinstance(val, Mapping) else None
    band = val.get("band", [5.0, 40.0]) if isinstance(val, Mapping) else None
    ok = (ok and isinstance(amp, int | float) and not isinstance(amp, bool)
          and np.isfinite(amp) and amp >= 0 and isinstance(band, list) and len(band) == 2
          and all(isinstance(b, int | float) and not isinstance(b, bool) for b in band)
          and 0 < band[0] < band[1] < np.inf)
    if not ok:
        raise ReferenceSpecError(f"reference: dither = {val!r}: must be {{ amplitude = RMS "
                                 "torque per wheel >= 0 [N m], band = [low, high] with 0 < "
                                 "low < high [Hz] }")
    return float(amp), (float(band[0]), float(band[1]))
