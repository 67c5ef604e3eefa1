"""Grey-box identification from a robot's sensor log (README.md).

``sbtwr.identify(log, robot, out, valid)`` is ``sbtwr.identify.run.identify``: the package
itself is callable, so the API's function and this subpackage share the name without one
hiding the other (whichever Python binds to ``sbtwr.identify`` first).
"""

from __future__ import annotations

import sys
import types
from typing import Any


class _CallablePackage(types.ModuleType):
    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        from .run import identify

        return identify(*args, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage
