"""init refuses gains the step cannot use, naming the gain; set_theta refuses a theta outside
the update's projection box; the runtime refuses the same gains (issue #13, defect 4).

The relations are data (``derive/control/gain_rules.py`` -> ``gain_rules`` in sbtwr_c.json and
controllers.json): width_min <= width_max, r1 and r2 not both 0, and the precision-dependent
floor of the 1/Delta_p regularisation (eps_delta^2 must stay a normal number). The reported
eps_e3_floor = 1e-20 case went with the regularisations of (15): the periodic kinematic law
(main, issue #12) has none.
"""

from __future__ import annotations

import c_support
import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.control.controllers import GainError
from sbtwr.host_c import controllers as cctl
from sbtwr.robot.params import table_i

X = np.array([0.0, -0.3, -0.2, 0.02, 0.1, 0.3, 0.05])
REF = np.array([0.1, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
CONTROLLERS = ("smc", "fbfn")


@pytest.fixture(scope="module")
def libs():
    return {real: cctl.library(real) for real in c_support.REALS}


def _gains(c, **changes):
    g = c.default_gains.copy()
    for k, v in changes.items():
        g[c.gain_names.index(k)] = v
    return g


def _gain_check(c, gains) -> int:
    import ctypes

    fn = getattr(c.lib.cdll, c.lib.symbol(c.spec["gain_check"]))
    fn.argtypes, fn.restype = [ctypes.POINTER(c.lib.ctype)], ctypes.c_int32
    return int(fn(c._array(gains, c.n_gains, "gains")))


CASES = [  # (controller, changes, real -> refused?, the gain named)
    ("fbfn", {"width_min": 60.0}, {"float": True, "double": True}, "width_min"),
    ("fbfn", {"width_min": 50.0}, {"float": False, "double": False}, None),  # = width_max
    ("smc", {"r1": 0.0, "r2": 0.0}, {"float": True, "double": True}, "r1"),
    ("fbfn", {"r1": 0.0, "r2": 0.0}, {"float": True, "double": True}, "r1"),
    ("smc", {"r1": 0.0}, {"float": False, "double": False}, None),
    ("smc", {"eps_delta": 1e-25}, {"float": True, "double": False}, "eps_delta"),
    ("fbfn", {"eps_delta": 1e-25}, {"float": True, "double": False}, "eps_delta"),
    ("smc", {"eps_delta": 1e-160}, {"float": True, "double": True}, "eps_delta"),
    ("smc", {"eps_delta": 1.1e-19}, {"float": False, "double": False}, None),  # the float floor
    ("fbfn", {"tau_max": -1.0}, {"float": True, "double": True}, "tau_max"),
    ("fbfn", {"sigma_y5": float("nan")}, {"float": True, "double": True}, "sigma_y5"),
]


@pytest.mark.parametrize(("name", "changes", "refused", "named"), CASES)
@pytest.mark.tools("cc")
def test_init_refuses_unusable_gains_and_names_the_gain(libs, name, changes, refused, named):
    for real in c_support.REALS:
        c = libs[real].controller(name)
        g = _gains(c, **changes)
        st = c.new_state()
        status = c.init(st, table_i().vector(), g)
        first = _gain_check(c, g)
        if refused[real]:
            assert libs[real].status_name(status) == "SBTWR_ERR_GAIN", (real, changes)
            assert c.gain_names[first] == named, (real, changes, first)
        else:
            assert status == 0 and first == -1, (real, changes, status)


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.tools("cc")
def test_what_the_floor_protects(libs, name):
    """With Delta_p = 0 (here r1 = r2 = 0, written into an initialised state behind init's
    back, then set_params so that the values of params and gains alone the state keeps are
    those of the new gains) the regularised 1/Delta_p is 0 / eps_delta^2: finite at eps_delta's
    float floor, but at 1e-25 eps_delta^2 underflows in float and every step fails (the
    reported r1 = r2 = 0 with a tiny eps_delta), which is why init refuses both."""
    spec = cctl.manifest()["controllers"][name]
    floor = next(r["floor"] for r in spec["gain_rules"] if r["gains"] == ["eps_delta"])
    c = libs["float"].controller(name)
    for eps, ok in ((floor["float"], True), (1e-25, False)):
        st = c.new_state()
        assert c.init(st, table_i().vector(), c.default_gains) == 0
        for k, v in (("r1", 0.0), ("r2", 0.0), ("eps_delta", eps)):
            st.struct.gains[c.gain_names.index(k)] = v
        assert c.set_params(st, table_i().vector()) == 0  # prepares the state's values anew
        status, u, _ = c.step(st, X, REF)
        if ok:
            assert status == 0 and np.all(np.isfinite(u))
        else:
            assert libs["float"].status_name(status) == "SBTWR_ERR_NUMERIC" and not u.any()
        assert c.init(c.new_state(), table_i().vector(),
                      _gains(c, r1=0.0, r2=0.0, eps_delta=eps)) != 0


@pytest.mark.parametrize(("name", "changes", "refused", "named"), CASES)
def test_the_runtime_refuses_the_same_gains_in_one_line(name, changes, refused, named):
    ctl = controllers.load(name)
    finite = {k: v for k, v in changes.items() if np.isfinite(v)}
    if len(finite) < len(changes):
        return  # not a number: refused by the runtime's own type check
    if refused["double"]:
        with pytest.raises(GainError) as err:
            ctl.gains(finite)
        assert named in str(err.value) and "\n" not in str(err.value)
    else:
        ctl.gains(finite)


@pytest.mark.tools("cc")
def test_set_theta_refuses_a_theta_outside_the_projection_box(libs):
    for real in c_support.REALS:
        c = libs[real].controller("fbfn")
        spec = c.spec
        st = c.new_state()
        assert c.init(st, table_i().vector(), c.default_gains) == 0
        theta0 = c.theta0.copy()
        assert c.set_theta(st, theta0) == 0
        g = c.default_gains
        nr = cctl.manifest()["controllers"]["fbfn"]["n_theta"] // 13
        W_max, c_max = g[c.gain_names.index("W_max")], g[c.gain_names.index("c_max")]
        w_min, w_max = (g[c.gain_names.index(n)] for n in ("width_min", "width_max"))
        bad = {"negative width": (5 * nr, -1.0), "zero width": (5 * nr + 3, 0.0),
               "width below width_min": (13 * nr - 1, w_min * 0.5),
               "width above width_max": (5 * nr, w_max * 1.01),
               "weight beyond W_max": (0, W_max * 1.5), "weight below -W_max": (7, -W_max * 2),
               "centre beyond c_max": (nr + 2, c_max + 0.1),
               "yaw centre below -c_max": (7 * nr + 4, -c_max - 1.0),
               "NaN": (11, float("nan"))}
        for what, (k, v) in bad.items():
            th = theta0.copy()
            th[k] = v
            before = st.raw()
            assert libs[real].status_name(c.set_theta(st, th)) == "SBTWR_ERR_INPUT", (real, what)
            assert st.raw() == before, (real, what)
        edge = c_support.project_theta(theta0 + 10.0, g, spec["theta_bounds"])  # on the box
        assert c.set_theta(st, edge) == 0
        assert np.array_equal(st.theta, edge.astype(c.lib.dtype))
