"""The generated state estimators (``derive/estimation/filters.py``) behind one interface.

An estimator maps (est, u, V, m, z, valid, p, config) -> (est_next, xhat), est its whole state
(``est_names``), u the torques applied over the last period, V the motor voltages and m the
motor parameters (read only by a measurement of the motors), z the measurement vector and valid
its sample groups (``sbtwr.estimation.measurement``: the generated layout), xhat the estimate of
x the controllers take; ``<name>_init`` gives
est from an initial estimate x0 and the config. Layouts (est, config with defaults and units,
the covariance's packing) are read from ``generated/estimators.json``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

import casadi as ca
import numpy as np

from ..core import artifacts
from . import measurement
from .sensors import SensorSpec


@dataclass(frozen=True)
class Estimator:
    """A generated estimator: its CasADi functions and layouts."""

    name: str  # "ekf" or "cf"
    function: ca.Function
    init_function: ca.Function
    est_names: tuple[str, ...]
    config_names: tuple[str, ...]
    config_defaults: tuple[float, ...]
    config_positive: tuple[bool, ...]
    covariance_blocks: tuple[tuple[str, ...], ...]
    covariance_offset: int

    @property
    def n_est(self) -> int:
        return len(self.est_names)

    def config(self, spec: SensorSpec | None = None, dt: float | None = None,
               overrides: dict[str, float] | None = None) -> np.ndarray:
        """The settings vector: defaults, then what the sensor spec says (mount, noise
        densities, one count), the sampling period ``dt``, then ``overrides`` by name."""
        vals = dict(zip(self.config_names, self.config_defaults, strict=True))
        if spec is not None:
            imu = spec.imu
            floor = 1e-9  # a noiseless sensor still needs a positive measurement variance
            vals.update(m_x=imu.mount[0], m_y=imu.mount[1], m_z=imu.mount[2],
                        gyro_noise=max(imu.gyro_noise, floor),
                        accel_noise=max(imu.accel_noise, floor),
                        enc_resolution=spec.encoders.resolution)
            if spec.current is not None and "current_noise" in vals:
                vals["current_noise"] = max(spec.current.noise, floor)
        if dt is not None:
            vals["dt"] = dt
        for k, v in (overrides or {}).items():
            if k not in vals:
                raise KeyError(f"{self.name} has no setting {k!r}; have "
                               f"{', '.join(self.config_names)}")
            vals[k] = float(v)
        return np.array([vals[n] for n in self.config_names])

    def init(self, x0: np.ndarray, config: np.ndarray) -> np.ndarray:
        """est at the initial estimate x0 (7,)."""
        return np.asarray(self.init_function(x0, config), dtype=float).ravel()

    def step(self, est: np.ndarray, u: np.ndarray, V: np.ndarray, m: np.ndarray,
             z: np.ndarray, valid: np.ndarray, p: np.ndarray, config: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """One numeric evaluation: (est_next, xhat); shapes as the module docstring."""
        est_n, xhat = self.function(est, u, V, m, z, valid, p, config)
        return (np.asarray(est_n, dtype=float).ravel(), np.asarray(xhat, dtype=float).ravel())

    def pack(self, **entries: np.ndarray) -> np.ndarray:
        """z from its entries by name (``gyro=..., dphi=...``; the generated layout); entries
        not given are 0."""
        z = np.zeros(self.function.size1_in(4))
        for name, v in entries.items():
            z[measurement.entry(name).slice] = np.asarray(v, dtype=float).ravel()
        return z

    def idle_motors(self) -> tuple[np.ndarray, np.ndarray]:
        """(V, m) for a step without motors: zeros (no measurement then reads them)."""
        return np.zeros(self.function.size1_in(2)), np.zeros(self.function.size1_in(3))

    @property
    def covariance_states(self) -> tuple[str, ...]:
        """The states with a variance, in the covariance's order (block after block)."""
        return tuple(n for b in self.covariance_blocks for n in b)

    def covariance(self, est: np.ndarray) -> np.ndarray:
        """The covariance (m, m) of ``covariance_states`` unpacked from est (block diagonal;
        m = 0 for an estimator without one)."""
        m = len(self.covariance_states)
        out = np.zeros((m, m))
        k, base = self.covariance_offset, 0
        for b in self.covariance_blocks:
            for i in range(len(b)):
                for j in range(i, len(b)):
                    out[base + i, base + j] = out[base + j, base + i] = est[k]
                    k += 1
            base += len(b)
        return out

    def index(self, name: str) -> int:
        return self.est_names.index(name)


def names() -> tuple[str, ...]:
    """The generated estimators, the default first."""
    return tuple(artifacts.load_json("estimators.json"))


@cache
def load(name: str = "ekf") -> Estimator:
    """A generated estimator by name ("ekf", "cf")."""
    layout: dict[str, Any] = artifacts.load_json("estimators.json")
    if name not in layout:
        raise KeyError(f"no generated estimator {name!r}; have {', '.join(layout)}")
    spec = layout[name]
    return Estimator(
        name=name,
        function=artifacts.function(name),
        init_function=artifacts.function(f"{name}_init"),
        est_names=tuple(spec["est"]),
        config_names=tuple(c["name"] for c in spec["config"]),
        config_defaults=tuple(float(c["default"]) for c in spec["config"]),
        config_positive=tuple(bool(c["positive"]) for c in spec["config"]),
        covariance_blocks=tuple(tuple(b) for b in spec["covariance"]["blocks"]),
        covariance_offset=int(spec["covariance"]["offset"]),
    )
