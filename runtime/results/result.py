"""The result of running a scenario: named time series, metrics, targets, and their export
(timeseries.npz, CSV, a pandas DataFrame, metrics.json, figures), and reading a results folder
back (``load``).

The series a run may hold are listed once, in ``SERIES``: each is an attribute of the
simulator's ``SimResult`` with its time base and column names. A series a run does not have
(the adaptive parameters of a sliding-mode run; an estimate, motor voltages or currents from
a simulator that logs them) is simply absent: files hold what the run has, figures draw what
the result has (``Result.has``).

``timeseries.npz`` (compressed) holds every series once: ``<key>`` the samples (rows are
times), ``<key>_names`` its column names, the time bases ``t`` (sampling instants t_k),
``t_u`` (starts of the control periods: held torques and the controller's outputs) and
``theta_t``; ``meta`` is a JSON text naming the time base and units of each series, the run
(scenario, controller, plant parameters, plant events) and ``log_every``: a folder written with
``log_every = m`` keeps every m-th sample (the metrics are always those of the full run).
"""

from __future__ import annotations

import csv
import json
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import layout
from ..core.errors import InputError, describe, did_you_mean, one_line
from ..sim.loop import MOTOR_SERIES, SimResult
from ..sim.result import reading_names
from . import export
from . import plots as figs

if TYPE_CHECKING:
    import pandas

    from ..scenario.scenarios import Scenario

#: Version of the timeseries.npz layout (``meta["format"]``).
FORMAT = 2


@dataclass(frozen=True)
class Series:
    """One kind of time series: the ``SimResult`` attribute that holds it (rows are times),
    its time base (``"t"``: the instants t_k; ``"t_u"``: the control periods' starts;
    ``"theta_t"``: the adaptive parameters' log times), its column names and units."""

    key: str
    time: str
    names: Callable[[Result], tuple[str, ...]]
    units: Callable[[Result], tuple[str, ...]]
    what: str


def _blank(res: Result, key: str) -> tuple[str, ...]:
    return ("",) * int(np.shape(getattr(res.sim, key))[1])


#: Every series a result can hold, in file and table order. Another simulator output joins by
#: a row here (e.g. ``Series("xhat", "t_u", ...)``: the figures and files then carry it).
SERIES: tuple[Series, ...] = (
    Series("x", "t", lambda r: layout.state().names, lambda r: layout.state().units,
           "state at t_k"),
    Series("ref", "t", lambda r: layout.reference().names, lambda r: layout.reference().units,
           "reference at t_k"),
    Series("u", "t_u", lambda r: layout.inputs().names, lambda r: layout.inputs().units,
           "wheel torques applied over [t_k, t_k+1) [N m]"),
    Series("diag", "t_u", lambda r: r.diag_names, lambda r: _blank(r, "diag"),
           "the controller's diagnostics at t_k"),
    Series("theta", "theta_t", lambda r: r.theta_names, lambda r: _blank(r, "theta"),
           "adaptive parameters"),
    Series("xhat", "t_u", lambda r: tuple(f"{n}_hat" for n in layout.state().names),
           lambda r: layout.state().units,
           "a measured run: the state estimate the controller used at t_k"),
    Series("readings", "t_u", lambda r: r.reading_names, lambda r: _reading_units(r),
           "a measured run: the sensor readings at t_k (gyro, accelerometer with their "
           "errors, encoder counts)"),
    Series("est", "theta_t", lambda r: r.est_names, lambda r: _blank(r, "est"),
           "a measured run: the estimator's state (estimate, biases, covariance diagonal)"),
    Series("motor", "t_u", lambda r: tuple(n for n, _ in MOTOR_SERIES),
           lambda r: tuple(u for _, u in MOTOR_SERIES),
           "motors (voltage output): voltages and duties held over [t_k, t_k+1), currents and "
           "wheel torques at t_k+1, 1 where a limit kept the torque from the command"),
    Series("dither", "t_u", lambda r: tuple(f"dither_{n}" for n in layout.inputs().names),
           lambda r: layout.inputs().units,
           "the torque dither ([reference] dither) added to the controller's output over "
           "[t_k, t_k+1) [N m]: already in u and the motor voltages"),
)


def _reading_units(res: Result) -> tuple[str, ...]:
    return tuple(u for _, u in reading_names())


@dataclass(frozen=True)
class RunInfo:
    """What was run, stored beside the series so a results folder can be drawn and animated
    without its scenario file."""

    scenario: str
    description: str = ""
    source: str = ""
    dt: float = 1e-3  # control period [s]
    plant: tuple[float, ...] = ()  # plant parameters at t = 0 (parameters.json order)
    events: tuple[tuple[float, str], ...] = ()  # (t [s], what changes) of the plant
    theta_names: tuple[str, ...] = ()
    log_every: int = 1  # the stored series keep every log_every-th sample

    @classmethod
    def of(cls, sc: Scenario, theta_names: tuple[str, ...] = ()) -> RunInfo:
        """The description of a run of scenario ``sc``."""
        events = tuple((float(ev.t), ", ".join(f"{k} x{v:g}" for k, v in ev.scale))
                       for ev in sorted(sc.plant_events, key=lambda e: e.t))
        return cls(scenario=sc.name, description=sc.description, source=sc.source,
                   dt=float(sc.sim.dt), plant=tuple(map(float, sc.plant.vector())),
                   events=events, theta_names=tuple(theta_names))


@dataclass
class Result:
    """One run of a scenario.

    Attributes
    ----------
    scenario : Scenario or None
        What was run (None for a result read back from a folder: ``info`` describes it).
    controller : str
        The function that ran (``smc``, ``fbfn``, ``lqr``, or a rule-count variant such as
        ``fbfn_r9``; ``summary()`` calls it ``function``, its ``controller`` is the name).
    variant : str
        The controller with its options as run (``"fbfn:nominal_weight=1"``; ``run.Variant``).
    gains : dict
        Every gain by name, as run.
    gain_set : str
        ``"paper"`` (the generated defaults) or ``"scenario"`` (the scenario's overrides).
    metrics : dict
        Status and scalar metrics (``sbtwr.results.metrics.METRICS``), with the adaptive
        controller's
        parameter drift when it has one.
    targets : dict
        Per ``[targets]`` entry of the scenario: ``{"limit", "value", "met"}``.
    verdict : str
        ``"met"``, ``"fell"``, ``"non-finite"`` or ``"missed: <target>, ..."``.
    sim : SimResult
        The raw time series.
    info : RunInfo
        The scenario's name, description, plant and events, as stored with the series.
    """

    scenario: Scenario | None
    controller: str
    variant: str
    gains: dict[str, float]
    gain_set: str
    metrics: dict[str, Any]
    targets: dict[str, dict[str, Any]]
    verdict: str
    sim: SimResult
    info: RunInfo = field(default_factory=lambda: RunInfo(""))
    #: time bases read from a file (a folder written with log_every > 1), else computed
    times: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    #: read back from a folder: the run's estimator and sensors as metrics.json held them
    stored_run: dict[str, Any] = field(default_factory=dict, repr=False)
    #: backend "sil" or "pil": the firmware's run (``sbtwr.target.pil_loop.FirmwareRun``)
    firmware: Any = field(default=None, repr=False)

    def __repr__(self) -> str:
        """One line: scenario, variant, simulated time, samples, status and verdict (the
        arrays are ``sim``'s; ``summary()`` has every metric)."""
        t = self.t
        span = f"{t[-1] - t[0]:g} s" if t.size else "no samples"
        every = f", every {self.info.log_every}th" if self.info.log_every > 1 else ""
        return (f"Result({self.name!r}, {self.variant!r}, {span}, {t.size} samples{every}, "
                f"{self.status}, verdict {self.verdict!r})")

    @property
    def t(self) -> np.ndarray:
        """Sample times, shape (n+1,) [s]."""
        return self.sim.t

    @property
    def x(self) -> np.ndarray:
        """States at ``t``, shape (n+1, n_state), columns ``state_names``."""
        return self.sim.x

    @property
    def u(self) -> np.ndarray:
        """Wheel torques applied over [t_k, t_k+1), shape (n, n_input) [N m]."""
        return self.sim.u

    @property
    def ref(self) -> np.ndarray:
        """Reference at ``t``, shape (n+1, n_ref), columns ``ref_names``."""
        return self.sim.ref

    @property
    def diag(self) -> np.ndarray:
        """Controller diagnostics at t_k, shape (n, n_diag), columns ``diag_names``."""
        return self.sim.diag

    @property
    def theta(self) -> np.ndarray | None:
        """Adaptive parameters at ``theta_t``, shape (m, n_theta), or None."""
        return self.sim.theta

    @property
    def theta_t(self) -> np.ndarray:
        """Times of the rows of ``theta`` [s]."""
        return self.time("theta_t")

    def time(self, base: str) -> np.ndarray:
        """The times [s] of a time base: ``"t"`` (n+1,), ``"t_u"`` (n,) or ``"theta_t"``."""
        if base in self.times:
            return self.times[base]
        if base == "t":
            return self.sim.t
        if base == "t_u":
            return self.sim.t[:-1]
        if base == "theta_t":
            return self.sim.theta_t
        return np.asarray(getattr(self.sim, base))

    def has(self, key: str) -> bool:
        """The run holds series ``key`` (``SERIES``) with at least one sample."""
        value = getattr(self.sim, key, None)
        return value is not None and np.size(value) > 0

    def series_list(self) -> list[Series]:
        """The ``SERIES`` this run holds."""
        return [s for s in SERIES if self.has(s.key)]

    @property
    def measured(self) -> bool:
        """The controller was closed on an estimate from sensors (the scenario's [sensors])."""
        return self.sim.measured

    @property
    def xhat(self) -> np.ndarray | None:
        """A measured run: the estimate the controller used at t_k, shape (n, n_state)."""
        return self.sim.xhat

    @property
    def readings(self) -> np.ndarray | None:
        """A measured run: the sensor readings at t_k, shape (n, len(reading_names))."""
        return self.sim.readings

    @property
    def est(self) -> np.ndarray | None:
        """A measured run: the estimator's state at ``theta_t``, columns ``est_names``."""
        return self.sim.est

    @property
    def est_names(self) -> tuple[str, ...]:
        return self.sim.est_names

    @property
    def status(self) -> str:
        return self.sim.status

    @property
    def fell(self) -> bool:
        """The run did not complete (the robot fell or a value became non-finite)."""
        return self.sim.fell

    @property
    def message(self) -> str:
        return self.sim.message

    @property
    def passed(self) -> bool:
        """Completed with every target met."""
        return self.verdict == "met"

    @property
    def name(self) -> str:
        """The scenario's name."""
        return self.info.scenario or (self.scenario.name if self.scenario else "")

    @property
    def state_names(self) -> tuple[str, ...]:
        return layout.state().names

    @property
    def input_names(self) -> tuple[str, ...]:
        return layout.inputs().names

    @property
    def ref_names(self) -> tuple[str, ...]:
        return layout.reference().names

    @property
    def diag_names(self) -> tuple[str, ...]:
        return self.sim.diag_names

    @property
    def theta_names(self) -> tuple[str, ...]:
        return self.info.theta_names

    @property
    def title(self) -> str:
        gains = {"paper": "the paper's gains", "scenario": "the scenario's gains",
                 "default": "default weights"}.get(self.gain_set, self.gain_set)
        return f"{self.name}: {self.variant} ({gains})"

    def series(self, name: str) -> np.ndarray:
        """One column by name: ``t``, a state, a reference, an input or a diagnostic (the
        latter two (n,), the others (n+1,))."""
        if name == "t":
            return self.t
        for s in self.series_list():
            if s.time in ("t", "t_u") and name in s.names(self):
                return getattr(self.sim, s.key)[:, s.names(self).index(name)]

        names = self.columns()[0]
        raise InputError(describe(None, "series", name, f"not a column; "
                                  f"{did_you_mean(name, names)}columns: {', '.join(names)}"))

    @property
    def reading_names(self) -> tuple[str, ...]:
        """The columns of ``sim.readings`` (a measured run): the entries of the generated
        measurement vector z as the estimator got them (errors included), the encoders as
        counts (``sbtwr.sim.result.reading_names``)."""
        return tuple(n for n, _ in reading_names())

    def columns(self) -> tuple[list[str], np.ndarray]:
        """Column names and the (n+1, k) table: t, then every series sampled at t_k (states,
        references, inputs, diagnostics; those defined over periods padded with NaN at the
        last row)."""
        names, parts = ["t"], [self.t[:, None]]
        for s in self.series_list():
            if s.time not in ("t", "t_u"):
                continue
            data = getattr(self.sim, s.key)
            if data.shape[0] == self.t.size - 1:
                data = np.vstack([data, np.full((1, data.shape[1]), np.nan)])
            names += list(s.names(self))
            parts.append(data)
        return names, np.hstack(parts)

    def summary(self) -> dict[str, Any]:
        """What metrics.json holds: metrics, the run's description, targets and verdict."""
        return {**self.metrics,
                "scenario": self.name, "source": self.info.source,
                "description": self.info.description,
                "controller": self.variant.partition(":")[0],
                "options": self.variant.partition(":")[2], "variant": self.variant,
                "function": self.controller,
                "gain_set": self.gain_set, "gains": self.gains,
                **self._estimation_summary(),
                "targets": self.targets, "verdict": self.verdict, "passed": self.passed}

    def _estimation_summary(self) -> dict[str, Any]:
        sc = self.scenario
        if sc is None:  # read back from a folder: as stored
            return dict(self.stored_run) if self.stored_run else {}
        if sc.sensors is None:
            return {"estimator": "none (the true state)"}
        return {"estimator": sc.estimator, "sensors": asdict(sc.sensors)}

    def every(self, m: int) -> Result:
        """This result with every ``m``-th sample (and the last), for compact files; the
        metrics stay those of the full run."""
        if m == 1:
            return self
        n1 = self.t.size
        rows = {"t": np.unique(np.r_[np.arange(0, n1, m), n1 - 1])}
        rows["t_u"] = rows["t"][rows["t"] < n1 - 1]
        if self.theta is not None or self.sim.est is not None:
            tt = self.theta_t
            step = max(1, round(m * self.info.dt / (tt[1] - tt[0]))) if tt.size > 1 else 1
            rows["theta_t"] = np.unique(np.r_[np.arange(0, tt.size, step), tt.size - 1])
        sim = replace(self.sim, t=self.t[rows["t"]])
        for s in self.series_list():
            setattr(sim, s.key, getattr(self.sim, s.key)[rows[s.time]])
        times = {base: self.time(base)[k] for base, k in rows.items()}
        return replace(self, sim=sim, times=times,
                       info=replace(self.info, log_every=self.info.log_every * m))

    def column_units(self) -> list[str]:
        """The unit of each of ``columns()``'s names (``""`` where a series has none)."""
        units = {"t": "s"}
        for s in self.series_list():
            if s.time in ("t", "t_u"):
                units.update(zip(s.names(self), s.units(self), strict=True))
        return [units.get(n, "") for n in self.columns()[0]]

    def to_csv(self, path: str | Path) -> Path:
        """The ``columns()`` table as CSV (empty cells for the padding), each header
        ``<name> [<unit>]`` where the column has a unit (``t [s]``, ``x [m]``); returns the
        path."""
        path = Path(path)
        names, data = self.columns()
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([f"{n} [{u}]" if u and u != "1" else n
                        for n, u in zip(names, self.column_units(), strict=True)])
            for row in data:
                w.writerow(["" if np.isnan(v) else f"{v:.9g}" for v in row])
        return path

    def to_npz(self, path: str | Path) -> Path:
        """Every series once, with its names and time base, compressed (module docstring)."""
        path = Path(path)
        arrays: dict[str, np.ndarray] = {}
        series_meta = {}
        for s in self.series_list():
            # float32 (7 significant digits: 0.1 mm at 1 km, 1e-7 of any angle or torque)
            # halves the file; the time bases stay float64 (t_k = k dt exactly)
            arrays[s.key] = np.asarray(getattr(self.sim, s.key), dtype=np.float32)
            arrays[f"{s.key}_names"] = np.array(s.names(self), dtype=str)
            arrays.setdefault(s.time, np.asarray(self.time(s.time), dtype=float))
            series_meta[s.key] = {"time": s.time, "units": list(s.units(self)),
                                  "what": s.what}
        meta = {"format": FORMAT, "series": series_meta, "info": _info_json(self.info),
                "run": {k: v for k, v in self.summary().items()},
                "status": self.status, "message": self.message}
        arrays["meta"] = np.array(json.dumps(meta))
        np.savez_compressed(path, **arrays)
        return path

    def to_dataframe(self) -> pandas.DataFrame:
        """The ``columns()`` table as a pandas DataFrame indexed by ``t`` (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Result.to_dataframe needs pandas (pip install pandas); "
                              "Result.columns() gives the same table as numpy") from None
        names, data = self.columns()
        return pd.DataFrame(data, columns=names).set_index("t")

    def save(self, out: str | Path, plots: bool = True, log_every: int | None = None,
             csv: bool = False) -> list[Path]:
        """Write into the directory ``out``: timeseries.npz (every ``log_every``-th sample;
        default the scenario's ``[simulation] log_every``, 1 for a result read back), metrics.json,
        with ``csv`` timeseries.csv, and with ``plots`` the figures of
        ``sbtwr.results.plots.kinds_for`` (summary, xy, learned for an adaptive controller;
        in ``style.formats()``), drawn from the full run. Returns the paths written."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if log_every is None:
            log_every = self.scenario.log_every if self.scenario is not None else 1
        stored = self.every(log_every)
        written = [stored.to_npz(out / "timeseries.npz")]
        if csv:
            written.append(stored.to_csv(out / "timeseries.csv"))
        summary = {**self.summary(), "series": {
            "file": "timeseries.npz", "log_every": stored.info.log_every,
            "log_period_s": stored.info.log_every * self.info.dt,
            "keys": [s.key for s in stored.series_list()]}}
        (out / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
        written.append(out / "metrics.json")
        if plots:
            for kind in figs.kinds_for(self):
                written += figs.save_kind(self, kind, out / f"{kind}.png")
        return written


def _info_json(info: RunInfo) -> dict[str, Any]:
    return {"scenario": info.scenario, "description": info.description,
            "source": info.source, "dt": info.dt, "plant": list(info.plant),
            "plant_names": list(layout.parameters().names),
            "events": [list(e) for e in info.events], "theta_names": list(info.theta_names),
            "log_every": info.log_every}


def load(path: str | Path) -> Result:
    """A run read back from a results folder (or its timeseries.npz) that ``Result.save``
    wrote: its series (as stored: every ``info.log_every``-th sample), metrics, targets and
    description; ``scenario`` is None. InputError (one line) for a folder that does not exist,
    holds no run, holds incomplete results (an interrupted run), or a file that is truncated,
    corrupt or of another version."""
    path = Path(path)
    if not path.exists():
        raise InputError(describe(str(path), None, None, "does not exist (a folder "
                                  "written by `sbtwr simulate` or `sbtwr demo`)"))
    if path.is_dir():
        export.check_complete(path)
    npz = path / "timeseries.npz" if path.is_dir() else path
    if not npz.is_file():
        raise InputError(describe(str(path), None, None, "holds no timeseries.npz (a "
                                  "folder written by `sbtwr simulate` or `sbtwr demo`)"))
    try:
        with npz.open("rb") as fh, np.load(fh, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        meta = json.loads(str(arrays["meta"]))
        fmt = meta.get("format")
        if fmt == FORMAT:
            return _from_arrays(arrays, meta)
    except (KeyError, TypeError, IndexError) as err:  # read, but not what sbtwr writes
        raise InputError(describe(str(npz), None, None, (
            f"is not a timeseries.npz of this version of sbtwr (no {one_line(str(err))}); "
            "simulate it again"))) from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as err:
        raise InputError(describe(str(npz), None, None, (
            f"is truncated or corrupt ({one_line(str(err)) or type(err).__name__}); "
            "simulate it again"))) from None
    raise InputError(describe(str(npz), None, None, f"has format {fmt!r}; this sbtwr "
                              f"reads {FORMAT}: simulate it again"))


def verify(folder: str | Path) -> None:
    """InputError (one line) unless ``folder`` holds a complete run whose metrics.json and
    timeseries.npz read back (every member's checksum; without loading the series)."""
    folder = Path(folder)
    export.check_complete(folder)
    try:
        json.loads((folder / "metrics.json").read_text())
    except (OSError, ValueError, UnicodeDecodeError) as err:
        raise InputError(describe(str(folder / "metrics.json"), None, None, (
            f"is truncated or corrupt ({one_line(str(err))})"))) from None
    npz = folder / "timeseries.npz"
    try:
        with zipfile.ZipFile(npz) as z:
            bad = z.testzip()
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as err:
        bad = one_line(str(err)) or type(err).__name__
    if bad is not None:
        raise InputError(describe(str(npz), None, None, (
            f"is truncated or corrupt ({bad}); simulate it again")))


def _from_arrays(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Result:
    """The Result of a timeseries.npz's arrays and meta (KeyError where one is missing)."""
    inf = meta["info"]
    info = RunInfo(scenario=inf["scenario"], description=inf["description"],
                   source=inf["source"], dt=float(inf["dt"]), plant=tuple(inf["plant"]),
                   events=tuple((float(t), str(w)) for t, w in inf["events"]),
                   theta_names=tuple(inf["theta_names"]), log_every=int(inf["log_every"]))
    as64 = {k: (v.astype(float) if v.dtype == np.float32 else v) for k, v in arrays.items()}
    nd = len(as64["diag_names"]) if "diag_names" in as64 else 0
    sim = SimResult(t=as64["t"], x=as64["x"], u=as64["u"],
                    diag=as64.get("diag", np.zeros((as64["u"].shape[0], nd))),
                    ref=as64["ref"], theta=as64.get("theta"), status=meta["status"],
                    message=meta["message"],
                    diag_names=tuple(map(str, as64.get("diag_names", ()))))
    for s in SERIES:
        if s.key in as64:
            setattr(sim, s.key, as64[s.key])
    if "est_names" in as64:
        sim.est_names = tuple(map(str, as64["est_names"]))
    run = meta["run"]
    times = {k: as64[k] for k in ("t", "t_u", "theta_t") if k in as64}
    metric_keys = set(run) - {"scenario", "source", "description", "controller", "options",
                              "variant", "function", "gain_set", "gains", "targets",
                              "verdict", "passed", "estimator", "sensors"}
    return Result(scenario=None, controller=run["function"], variant=run["variant"],
                  gains=dict(run["gains"]), gain_set=run["gain_set"],
                  metrics={k: run[k] for k in metric_keys}, targets=dict(run["targets"]),
                  verdict=run["verdict"], sim=sim, info=info, times=times,
                  stored_run={k: run[k] for k in ("estimator", "sensors") if k in run})
