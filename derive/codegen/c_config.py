"""Settings of the C target: names, where each Program comes from, what the defaults are.

One ``CConfig`` drives the whole render (as SymForce's per-language codegen configs do); the
defaults describe this project, tests pass their own.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

#: Program name -> short C prefix (``sbtwr_<prefix>_step``). Others use their own name.
CONTROLLER_PREFIXES: Mapping[str, str] = MappingProxyType({
    "controller": "smc",
    "fbfn_controller": "fbfn",
})

#: Program name -> the derivation it comes from (module and function), for file headers.
PROGRAM_SOURCES: Mapping[str, str] = MappingProxyType({
    "controller": "derive/control/laws.py (controller_program)",
    "fbfn_controller": "derive/control/adaptive.py (fbfn_program), derive/control/fbfn.py",
    "dynamics": "derive/functions.py (model_programs: dynamics)",
    "f": "derive/functions.py (model_programs: f)",
    "g": "derive/functions.py (model_programs: g)",
    "energy": "derive/functions.py (model_programs: energy)",
    "decoupled": "derive/functions.py (model_programs: decoupled)",
})

#: Program name -> one-line title for the header documentation.
PROGRAM_TITLES: Mapping[str, str] = MappingProxyType({
    "controller": "backstepping sliding-mode tracking controller (Section III)",
    "fbfn_controller": "fuzzy basis function network adaptive controller (Section IV)",
})


@dataclass(frozen=True)
class CConfig:
    """Names and settings of the generated C library."""

    directory: str = "c"  # under generated/
    command: str = "make derive"
    default_real: str = "float"  # without -DSBTWR_DOUBLE
    double_macro: str = "SBTWR_DOUBLE"
    prefixes: Mapping[str, str] = field(default_factory=lambda: CONTROLLER_PREFIXES)
    sources: Mapping[str, str] = field(default_factory=lambda: PROGRAM_SOURCES)
    titles: Mapping[str, str] = field(default_factory=lambda: PROGRAM_TITLES)
    #: Model Programs rendered into sbtwr_model.c (in this order), by name.
    model_functions: tuple[str, ...] = ("dynamics", "f", "g", "energy", "decoupled")
    #: Write REPORT.md by cross-compiling and running under QEMU (if the toolchain is present).
    embedded_report: bool = True

    def prefix(self, program_name: str) -> str:
        """``sbtwr_smc`` for ``controller``; ``sbtwr_<name>`` for unknown Programs."""
        return "sbtwr_" + self.prefixes.get(program_name, program_name)

    def source(self, program_name: str) -> str:
        return self.sources.get(program_name,
                                f"the {program_name!r} Program given to derive.codegen.c_backend")

    def title(self, program_name: str, doc: str) -> str:
        return self.titles.get(program_name, doc or program_name)
