"""The ``sbtwr`` command: the parser built from the table of subcommands
(``commands/table.py``), the options checked by their specs, and one exit status per outcome
(``core.errors.EXIT``: 0 every target met, 1 fell or missed, 2 user error, 3 internal error, 4 a
missing tool, 5 a broken ``generated/``, 130 interrupted). The commands themselves are in
``commands/``; the experiment design is data (``runtime/studies/designs/*.toml``).
"""

from __future__ import annotations

import sys

try:  # Ctrl-C while the command starts: the one line and status 130, no traceback
    import argparse
    import os
    import threading
    import traceback

    from .commands import output
    from .commands.options import Opt, Parser, checked, scenario_help
    from .commands.output import shown_paths
    from .commands.table import commands
    from .core import interrupts
    from .core.errors import EXIT, MAX_ERRORS, Error, library_warnings, one_line
except KeyboardInterrupt:
    print("sbtwr: interrupted", file=sys.stderr)
    raise SystemExit(130) from None

__all__ = ["build_parser", "check_options", "commands", "main", "shown_paths"]


def _version() -> str:
    from . import __version__

    return __version__


def build_parser() -> Parser:
    parser = Parser(prog="sbtwr", description="sbtwr: the self-balancing two-wheeled robot, "
                    "from first-principles model to controller (README.md).",
                    formatter_class=argparse.RawDescriptionHelpFormatter,
                    epilog="exit status: 0 completed and every [targets] entry met; 1 a robot "
                           "fell or a target was missed; 2 user error; 3 internal error")
    parser.add_argument("--version", action="version", version=f"sbtwr {_version()}")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an error (default: off)")
    sub = parser.add_subparsers(dest="cmd", required=True, parser_class=Parser)
    for name, (help_, fn, options) in commands().items():
        p = sub.add_parser(name, help=help_, description=help_,
                           formatter_class=argparse.RawDescriptionHelpFormatter,
                           epilog=scenario_help() if name == "simulate" else None)
        for o in options:
            kw = dict(o.kw)
            if o.spec is not None:
                d = o.spec.default
                kw.setdefault("default", list(d) if isinstance(d, list | tuple) else d)
            if o.dest == "debug":
                kw["default"] = argparse.SUPPRESS  # keep the top-level flag's value
            p.add_argument(*o.flags, help=o.help_text(), **kw)
        p.set_defaults(fn=fn, _options=tuple(options))
    return parser


def check_options(args: argparse.Namespace) -> None:
    """Every option given on the command line checked by its spec (InputError naming the
    flag)."""
    for o in getattr(args, "_options", ()):
        value = getattr(args, o.dest, None)
        if o.spec is None or value is None:
            continue
        if isinstance(value, list):
            setattr(args, o.dest, [checked(Opt(o.flags, o.help, getattr(o.spec, "item", o.spec)),
                                            v) for v in value])
        else:
            setattr(args, o.dest, checked(o, value))


def main(argv: list[str] | None = None) -> int:
    """Run the ``sbtwr`` command; returns the exit status."""
    import signal

    # Building the parser imports the studies (numpy, scipy, casadi: seconds on a loaded
    # machine, in C calls that see no KeyboardInterrupt). Nothing is written yet, so Ctrl-C
    # there ends the process at once (by SIGINT: a shell reports 130), unless the caller
    # chose its own handling of SIGINT.
    default = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    main_thread = threading.current_thread() is threading.main_thread()
    if default and main_thread:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
    try:
        args = build_parser().parse_args(argv)
    except KeyboardInterrupt:
        print("sbtwr: interrupted", file=sys.stderr)
        return EXIT["interrupted"]
    finally:
        if default and main_thread:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    with interrupts.installed():  # a Ctrl-C that CasADi swallows is delivered again
        return _dispatch(args)


def _dispatch(args: argparse.Namespace) -> int:
    """Run the parsed command; its errors as one line and an exit status."""
    debug = bool(getattr(args, "debug", False))
    output.set_stream(sys.stderr if getattr(args, "json", False) else sys.stdout)
    from .core import progress
    from .results import style

    try:
        progress.quiet(bool(getattr(args, "quiet", False)))
        check_options(args)
        if getattr(args, "figure_format", None) is not None:
            style.set_output(style.parse_formats(args.figure_format), args.dpi)
        with library_warnings(show=debug):  # none on stderr (--debug: one line each)
            return int(args.fn(args))
    except Error as err:
        if debug or err.exit_code == EXIT["internal"]:
            traceback.print_exc()
        for e in getattr(err, "errors", [err])[:MAX_ERRORS]:  # one line each
            print(f"sbtwr: error: {shown_paths(one_line(str(e)))}", file=sys.stderr)
        if len(getattr(err, "errors", ())) > MAX_ERRORS:
            print(f"sbtwr: error: ... and {len(err.errors) - MAX_ERRORS} more errors",
                  file=sys.stderr)
        return err.exit_code
    except BrokenPipeError:  # stdout closed early (| head): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as err:
        if debug:
            traceback.print_exc()
        print(f"sbtwr: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        interrupts.taken()
        print("sbtwr: interrupted", file=sys.stderr)
        return EXIT["interrupted"]
    except Exception:
        traceback.print_exc()
        print("sbtwr: internal error (a bug: please report it with the traceback above)",
              file=sys.stderr)
        return EXIT["internal"]
    finally:
        output.set_stream(sys.stdout)
        progress.quiet(False)
        style.set_output(("png",), style.DPI)


if __name__ == "__main__":
    raise SystemExit(main())
