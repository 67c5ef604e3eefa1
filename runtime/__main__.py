"""`python -m runtime`: command-line entry points (`demo`, `audit`)."""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from runtime.generated import load_json


def audit_summary() -> str:
    """One line per printed quantity that does not match the derivation."""
    recs = load_json("model_check.json")["records"]
    counts = Counter(r["verdict"] for r in recs)
    lines = ["Audit of the printed equations (generated/model_check.md): "
             + ", ".join(f"{n} {v}" for v, n in counts.items())]
    for r in recs:
        if r["verdict"] != "matches":
            lines.append(f"  {r['equation']:>6} {r['quantity']:<20} {r['verdict']:<15} "
                         f"{r['repair'][:90]}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m runtime")
    sub = parser.add_subparsers(dest="cmd", required=True)
    demo = sub.add_parser("demo", help="the paper's scenarios, results and plots")
    demo.add_argument("--out", type=Path, default=Path("results"))
    sub.add_parser("audit", help="print the audit summary")
    args = parser.parse_args(argv)
    if args.cmd in ("demo", "audit"):
        print(audit_summary())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
