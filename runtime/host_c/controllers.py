"""Former home of the generated C controllers' ctypes binding: the names now live in
``sbtwr.host_c.library`` (one binding for every generated C unit) and are re-exported here."""

from __future__ import annotations

from .library import (
    REALS,
    CController,
    CControllerError,
    CLibrary,
    State,
    c_dir,
    library,
    manifest,
    real_flags,
    sources,
)

__all__ = ["REALS", "CController", "CControllerError", "CLibrary", "State", "c_dir",
           "library", "manifest", "real_flags", "sources"]
