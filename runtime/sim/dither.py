"""The torque dither stage's data: ``[reference] dither`` (``sbtwr.scenario.multisine``) as the
block ``csrc/sbtwr_dither.h`` evaluates each period in the compiled loop, the C SIL and the
firmware, and its twin in numpy (``Dither.torques``: the same arithmetic in double, for the
VM loop and the tests).

The multisine's frequencies g_j become phase increments per period in units of 2^-32 cycles,
inc_j = round(g_j dt 2^32) mod 2^32, and Schroeder's phases psi_j offsets off_j =
round(psi_j / (2 pi) 2^32) mod 2^32, so that the angle of period k, 2 pi ((k inc_j + off_j) mod
2^32) / 2^32, is exact in integer arithmetic on every target; the frequencies move by at most
2^-33 / dt (1.2e-7 Hz at 1 kHz) from the multisine's (derived: the rounding of inc_j). The
amplitude per sine is c = amplitude sqrt(2 / n) (the multisine's RMS per wheel), the envelope
the multisine's quintic smoothstep over its ramp, in periods.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

#: Sines the C block holds at most (``SBTWR_DITHER_MAX``).
MAX_SINES = 8
_TURN = 2.0 ** 32


class DitherBlock(ctypes.Structure):
    """``sbtwr_dither`` (csrc/sbtwr_dither.h): 4-byte fields only, the same layout on the host
    and the Cortex-M4F."""

    _fields_ = [("n", ctypes.c_int32), ("inc", ctypes.c_uint32 * MAX_SINES),
                ("off", ctypes.c_uint32 * MAX_SINES), ("amplitude", ctypes.c_float),
                ("ramp", ctypes.c_float)]


@dataclass(frozen=True)
class Dither:
    """The stage's data: ``inc``, ``off`` (n,) uint32 (module docstring), ``amplitude`` c of
    each sine [N m] and ``ramp`` [periods] (both as float32, as the block holds them)."""

    inc: np.ndarray
    off: np.ndarray
    amplitude: float
    ramp: float

    @classmethod
    def of(cls, frequencies: np.ndarray, phases: np.ndarray, amplitude: float, ramp: float,
           dt: float) -> Dither:
        """The block of sines of ``frequencies`` [Hz] and ``phases`` [rad] (n <=
        ``MAX_SINES``), each of amplitude ``amplitude`` [N m], under the envelope's ``ramp``
        [s], at the control period ``dt`` [s] (``MultisineReference.dither_stage``)."""
        g, psi = np.asarray(frequencies, dtype=float), np.asarray(phases, dtype=float)
        if not 1 <= g.size <= MAX_SINES or psi.shape != g.shape:
            raise ValueError(f"a dither has 1 to {MAX_SINES} sines, each with a phase")
        inc = np.mod(np.rint(g * dt * _TURN), _TURN).astype(np.uint32)
        off = np.mod(np.rint(psi / (2 * np.pi) * _TURN), _TURN).astype(np.uint32)
        return cls(inc, off, float(np.float32(amplitude)),
                   float(np.float32(max(ramp, 0.0) / dt)))

    def block(self) -> DitherBlock:
        """The C block (``sbtwr_dither``)."""
        b = DitherBlock()
        b.n = len(self.inc)
        b.inc[:len(self.inc)] = [int(v) for v in self.inc]
        b.off[:len(self.off)] = [int(v) for v in self.off]
        b.amplitude, b.ramp = self.amplitude, self.ramp
        return b

    def torques(self, n: int, start: int = 0) -> np.ndarray:
        """(n, 2) the dither [N m] on [right, left] of periods start .. start + n - 1: the C
        stage's arithmetic in double (``csrc/sbtwr_dither.h``)."""
        k = np.arange(start, start + n, dtype=np.uint64)
        ph = (k[:, None] * self.inc[None, :].astype(np.uint64)
              + self.off[None, :]) % np.uint64(_TURN)
        a = np.where(ph >= 2 ** 31, ph.astype(np.float64) - _TURN, ph.astype(np.float64))
        a = a * (2 * np.pi / _TURN)
        e = np.ones(n)
        if self.ramp > 0:
            s = np.minimum(k.astype(np.float64) / self.ramp, 1.0)
            e = s ** 3 * (10.0 + s * (-15.0 + 6.0 * s))
        return np.stack([e * self.amplitude * np.sin(a).sum(1),
                         e * self.amplitude * np.cos(a).sum(1)], axis=1)
