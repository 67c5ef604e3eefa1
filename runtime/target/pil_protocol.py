"""The blocks the host and the PIL firmware exchange (``pil/pil_app.h``), as numpy dtypes.

Every field is 4 bytes (float32, int32, uint32), little-endian, no padding, so a block's bytes
are the C struct's on the Cortex-M4F and on the host alike. Sizes come from the generated
layouts and the C manifest, never literals.

The sample block carries the measurement registry's whole vector z
(``sbtwr.estimation.measurement``: ``z`` with each non-counter entry's reading, ``counts`` with
every counter's counts, of which the firmware forms z's increments) and ``valid``, the
``SBTWR_SAMPLE_*`` bits of the groups delivered: a measurement added to the registry needs no
change here or in the firmware.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import layout
from ..estimation import measurement
from ..host_c import controllers as cctl
from ..robot import motors
from ..sim import dither

MAGIC = 0x5042544C
#: pil_sample.flags (the groups delivered are in pil_sample.valid)
NEW_PARAMS, RESET, OVERRUN, STOP = 1, 2, 4, 8
#: pil_output.events
EV_IN_RESET, EV_BOOTED, EV_OVERRUN, EV_EST_ERROR, EV_SAFE, EV_EST_REINIT = 1, 2, 4, 8, 16, 32
EVENT_NAMES = {EV_IN_RESET: "in_reset", EV_BOOTED: "booted", EV_OVERRUN: "overrun",
               EV_EST_ERROR: "estimator_error", EV_SAFE: "safe_output",
               EV_EST_REINIT: "estimator_reinit"}

F4, I4, U4 = "<f4", "<i4", "<u4"


@dataclass(frozen=True)
class Blocks:
    """The dtypes of one firmware build (controller and estimator)."""

    init: np.dtype
    sample: np.dtype
    output: np.dtype
    report: np.dtype


def blocks(controller: str, estimator: str) -> Blocks:
    """The block dtypes for controller and estimator names as in ``sbtwr_c.json``."""
    api = cctl.manifest()
    spec, est = api["controllers"][controller], api["estimators"][estimator]
    nx, nu = len(layout.state()), len(layout.inputs())
    npar, nref = len(layout.parameters()), len(layout.reference())
    n_c = measurement.n_counts()
    init = np.dtype([("magic", U4), ("delay_d", I4), ("delay_r", I4), ("substeps", I4),
                     ("budget", U4), ("count", F4), ("torque_limit", F4),
                     ("params", F4, npar), ("gains", F4, spec["n_gains"]),
                     ("theta0", F4, max(spec["n_theta"], 1)),
                     ("est_config", F4, est["n_config"]), ("xhat0", F4, nx),
                     ("motors", F4, len(motors.layout())), ("drive", F4, 2),
                     ("counts0", I4, n_c), ("dither_n", I4),
                     ("dither_inc", U4, dither.MAX_SINES), ("dither_off", U4, dither.MAX_SINES),
                     ("dither_amplitude", F4), ("dither_ramp", F4)])
    sample = np.dtype([("flags", U4), ("valid", U4), ("factor", F4),
                       ("z", F4, measurement.n_z()), ("counts", I4, n_c),
                       ("ref", F4, nref), ("params", F4, npar)])
    output = np.dtype([("seq", U4), ("events", U4), ("status_est", I4), ("status_ctl", I4),
                       ("status_stage", I4), ("u", F4, nu), ("act", F4, nu),
                       ("duty", F4, 2), ("tau_expected", F4, nu), ("xhat", F4, nx),
                       ("diag", F4, max(spec["n_diag"], 1)), ("est", F4, est["n_est"]),
                       ("theta", F4, max(spec["n_theta"], 1))])
    report = np.dtype([("magic", U4), ("stack_bytes", U4), ("stack_size", U4),
                       ("periods", U4), ("missed_ticks", U4), ("init_status", I4)])
    return Blocks(init, sample, output, report)


def words(dtype: np.dtype) -> dict[str, slice]:
    """Field name -> its 4-byte words in a block (for flat float32/int32/uint32 views)."""
    out = {}
    for name in dtype.names or ():
        sub, offset = dtype.fields[name][:2]
        n = sub.itemsize // 4
        out[name] = slice(offset // 4, offset // 4 + n)
    return out
