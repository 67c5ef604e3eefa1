"""SymPy -> standalone C (issue #5): renders ``templates/c/`` into ``generated/c/``.

Being written; see the issue #5 contract. ``write_c`` is called by the codegen stage of
``derive.pipeline`` with the derived model and the controller Programs.
"""

from __future__ import annotations

from derive.codegen.program import Program
from derive.model import Model
from derive.output import Writer


def write_c(writer: Writer, model: Model, controllers: list[Program]) -> None:
    """Render the C library for ``controllers`` and the plant model into ``generated/c/``."""
    return None
