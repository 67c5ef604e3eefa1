"""MISRA C:2012 deviations of the generated C, as data; rendered into ``generated/c/MISRA.md``.

Every finding of ``cppcheck --addon=misra`` on the generated library that is not fixed in the
printer or the templates must have a row here (``tests/test_c_misra.py`` checks both ways:
no finding without a row, no row without a finding). Fixed on the way, for the record: operator
precedence made explicit everywhere (12.1, in the printer), one exit per function (15.5),
Boolean-typed conditions without casts (10.5, 14.4), loop counters in the loop scope, one
typedef of ``sbtwr_real`` (5.6: every header includes ``sbtwr_common.h``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Deviation:
    """One permitted deviation (MISRA Compliance:2020 style): rule, category, scope, reason."""

    rule: str  # e.g. "2.5"
    category: str  # advisory / required
    title: str
    where: str
    reason: str


DEVIATIONS: tuple[Deviation, ...] = (
    Deviation(
        "2.5", "advisory", "A project should not contain unused macro declarations",
        "sbtwr_common.h, sbtwr_controller.h, sbtwr_model.h: the layout index macros (SBTWR_X_*, "
        "SBTWR_PARAM_*, SBTWR_MOTOR_*, "
        "SBTWR_REF_*, SBTWR_<CTL>_GAIN_*, SBTWR_<CTL>_DIAG_*), the array sizes and the math "
        "macros of the precision not selected",
        "They are the library's interface: firmware names array entries through them "
        "(state[SBTWR_X_alpha]); the library itself indexes by generated number. Any one "
        "translation unit uses only a few of them."),
    Deviation(
        "2.3", "advisory", "A project should not contain unused type declarations",
        "sbtwr_common.h: sbtwr_status, in a unit whose functions return nothing "
        "(sbtwr_model.c: pure functions)",
        "The status type is part of the header every unit shares (one definition of the "
        "library's types, 5.6); the units with a status use it, the pure model functions "
        "do not, and a per-unit copy would be the twin the shared header removes."),
    Deviation(
        "21.15", "required",
        "The pointer arguments to memcpy shall be pointers to qualified or unqualified "
        "versions of compatible types",
        "sbtwr_common.h: sbtwr_bits_of, sbtwr_all_finite (the bit pattern "
        "of a sbtwr_real copied into a sbtwr_bits of the same size)",
        "Reading the representation is the point: the finiteness checks test the exponent "
        "field as an integer, because a floating-point test (isfinite, v - v, v != v) can be "
        "folded away by -funsafe-math-optimizations or -fno-honor-nans and then a step would "
        "report success with a NaN torque. memcpy is the conversion C99 defines for it "
        "(7.21.2.1, 6.2.6.1); the sizes are equal by construction (uint32_t/float, "
        "uint64_t/double) and compilers emit one register move."),
    Deviation(
        "20.10", "advisory", "The # and ## preprocessor operators should not be used",
        "sbtwr_common.h: SBTWR_R(c), defined as (c##f) in the float build",
        "Every literal must have the type of the selected precision so that the float build "
        "never promotes to double (-Wdouble-promotion) and reads each constant as the float "
        "nearest to its decimal value; a cast (float)0.1 would round twice. The operator is "
        "applied only to the printer's own decimal literals, so the pasted token is always a "
        "valid floating constant."),
)


def markdown() -> str:
    """Body of ``generated/c/MISRA.md``."""
    lines = [
        "# MISRA C:2012 compliance of the generated C",
        "",
        "Checked with `cppcheck --addon=misra` (Debian's cppcheck; the addon checks the "
        "decidable rules it implements) on `sbtwr_controller.c`, `sbtwr_model.c` and "
        "`sbtwr_track.c`, in the "
        "float and the double configuration, by `tests/test_c_misra.py`. Findings are fixed in "
        "the printer (`derive/codegen/c/printer.py`) or the templates (`templates/c/`) where "
        "reasonable; what remains is listed here as a deviation with its reason, as MISRA "
        "Compliance:2020 asks. The test fails on a finding without a row and on a row without a "
        "finding. The table is generated from `derive/codegen/c/misra.py`.",
        "",
        "Fixed rather than deviated: explicit operator precedence in every generated "
        "expression (12.1), a single exit per function (15.5), Boolean conditions without "
        "casts (10.5, 14.4), one typedef of `sbtwr_real` (5.6).",
        "",
        "| rule | category | rule text | where | reason |",
        "|---|---|---|---|---|",
    ]
    for d in DEVIATIONS:
        lines.append(f"| {d.rule} | {d.category} | {d.title} | {d.where} | {d.reason} |")
    lines += ["", "Not covered by the tool: the directives (Dir 4.x) and the undecidable "
              "rules; the generated code is straight-line arithmetic on `sbtwr_real` with "
              "bounded loops over fixed-size arrays, no recursion, no dynamic memory, no "
              "library functions other than `<math.h>`."]
    return "\n".join(lines) + "\n"
