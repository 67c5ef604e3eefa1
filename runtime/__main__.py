"""`python -m runtime`: simulate a scenario, run the demo, print the audit summary."""

from __future__ import annotations

import argparse
import json
import sys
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
            lines.append(f"  {r['equation']:>6} {r['quantity']:<22} {r['verdict']:<15} "
                         f"{r['repair'][:80]}")
    return "\n".join(lines)


METRIC_COLUMNS = (
    ("scenario", "{}"), ("controller", "{}"), ("gain_set", "{}"), ("status", "{}"),
    ("rms_position_error_m", "{:.4f}"), ("final_position_error_m", "{:.4f}"),
    ("max_abs_alpha_rad", "{:.3f}"), ("max_abs_torque_nm", "{:.1f}"),
    ("control_effort_n2m2s", "{:.0f}"),
)


def metrics_table(rows: list[dict[str, object]]) -> str:
    """A Markdown table of runs."""
    head = "| " + " | ".join(c for c, _ in METRIC_COLUMNS) + " |"
    sep = "|" + "---|" * len(METRIC_COLUMNS)
    body = ["| " + " | ".join(f.format(r[c]) for c, f in METRIC_COLUMNS) + " |" for r in rows]
    return "\n".join([head, sep, *body])


def _scenario_help() -> str:
    from runtime.scenarios import available

    return "bundled scenarios:\n" + "\n".join(f"  {k:<10} {v}" for k, v in available().items())


def cmd_simulate(args: argparse.Namespace) -> int:
    from runtime.run import simulate_to_dir
    from runtime.scenarios import load

    sc = load(args.scenario)
    if args.duration:
        sc = sc.with_changes(duration=args.duration)
    row = simulate_to_dir(sc, args.out, paper_gains=args.paper_gains, kind=args.controller,
                          plots=not args.no_plots)
    print(metrics_table([row]))
    print(f"results in {args.out}/ (timeseries.npz, timeseries.csv, metrics.json"
          + ("" if args.no_plots else ", summary.png, xy.png") + ")")
    if row["fell"]:
        print(row["message"], file=sys.stderr)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from runtime.run import simulate_to_dir
    from runtime.scenarios import load

    print(audit_summary())
    print()
    rows = []
    for name in ("line", "circle", "figure8"):
        sc = load(name)
        rows.append(simulate_to_dir(sc, args.out / name))
        if sc.gains:  # tuned gains in the scenario: the paper's beside them
            rows.append(simulate_to_dir(sc, args.out / f"{name}-paper-gains", paper_gains=True))
    table = metrics_table(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics.md").write_text(
        "# Closed-loop runs (`make demo`)\n\n" + table + "\n\nPlots: `<scenario>/summary.png`, "
        "`<scenario>/xy.png`; time series: `<scenario>/timeseries.{npz,csv}`.\n")
    (args.out / "metrics.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(table)
    print(f"\nresults, plots and metrics in {args.out}/")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m runtime",
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="cmd", required=True)
    sim = sub.add_parser("simulate", help="simulate one scenario",
                         formatter_class=argparse.RawDescriptionHelpFormatter,
                         epilog=_scenario_help())
    sim.add_argument("--scenario", required=True, help="bundled name or a TOML file")
    sim.add_argument("--out", type=Path, required=True, help="results directory")
    sim.add_argument("--controller", choices=("sliding", "fbfn"),
                     help="override the scenario's controller")
    sim.add_argument("--paper-gains", action="store_true",
                     help="ignore the scenario's gain overrides")
    sim.add_argument("--duration", type=float, help="override the duration [s]")
    sim.add_argument("--no-plots", action="store_true")
    sim.set_defaults(fn=cmd_simulate)
    demo = sub.add_parser("demo", help="the paper's scenarios with plots and a metrics table")
    demo.add_argument("--out", type=Path, default=Path("results"))
    demo.set_defaults(fn=cmd_demo)
    aud = sub.add_parser("audit", help="print the audit summary")
    aud.set_defaults(fn=lambda _a: print(audit_summary()) or 0)
    args = parser.parse_args(argv)
    return int(args.fn(args))


if __name__ == "__main__":
    raise SystemExit(main())
