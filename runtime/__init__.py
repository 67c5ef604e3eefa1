"""sbtwr: the self-balancing two-wheeled robot, from first-principles mechanics to controllers.

The runtime loads what ``make derive`` generated (CasADi functions, JSON layouts, the C
library) and simulates the closed loop; it never imports SymPy. The public API::

    import sbtwr

    sc = sbtwr.load_scenario("circle", {"duration": 10.0})   # bundled name, file or mapping
    res = sbtwr.run_scenario(sc, "fbfn")                     # -> sbtwr.Result
    res.t, res.x, res.u, res.ref, res.diag, res.metrics      # named arrays and metrics
    fig = sbtwr.plot(res)                                    # a matplotlib Figure
    f = sbtwr.function("smc")                                # a generated casadi.Function
    sys = sbtwr.linearize(v=0.5, omega=0.0)                  # a control.StateSpace
    ident = sbtwr.identify("log.csv", "prior.toml", "out")  # robot file, intervals, verdict

Every user-input error is an ``sbtwr.InputError`` with a one-line message naming the file,
the field, the value and what is allowed. Names are imported on first use, so ``import sbtwr``
(and the derivation, ``sbtwr.derive``) loads nothing else.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__all__ = [  # noqa: RUF022 - grouped: types, then functions
    "Error",
    "GeneratedError",
    "InputError",
    "ToolMissingError",
    "ParameterSet",
    "Result",
    "Scenario",
    "__version__",
    "function",
    "identify",
    "linearize",
    "load_parameters",
    "load_result",
    "load_scenario",
    "plot",
    "bundled_scenarios",
    "run_scenario",
]

# public name -> (module, attribute)
_EXPORTS = {
    "Error": ("core.errors", "Error"),
    "GeneratedError": ("core.errors", "GeneratedError"),
    "InputError": ("core.errors", "InputError"),
    "ToolMissingError": ("core.errors", "ToolMissingError"),
    "ParameterSet": ("robot.params", "ParameterSet"),
    "Result": ("results.result", "Result"),
    "Scenario": ("scenario.scenarios", "Scenario"),
    "function": ("core.artifacts", "function"),
    "identify": ("identify.run", "identify"),
    "linearize": ("control.linear", "linearize"),
    "load_result": ("results.result", "load"),
    "load_parameters": ("robot.params", "load"),
    "load_scenario": ("scenario.scenarios", "load"),
    "plot": ("results.plots", "plot"),
    "run_scenario": ("run", "run_scenario"),
    "bundled_scenarios": ("scenario.scenarios", "available"),
}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("sbtwr")
    except PackageNotFoundError:  # a checkout that is not installed
        return "0+unknown"


__version__ = _version()


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        module, attr = _EXPORTS[name]
        value = getattr(import_module(f".{module}", __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sbtwr' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
