"""The ``cvtplan`` command line (INTERFACE.md).

Exit codes: 0 success; 2 bad usage, bad input, an infeasible mission or a solver that did
not converge (the message says what to change); 3 a design check that fails; 1 an
internal failure.  Errors are one line on stderr, never a traceback.
"""
from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("MPLBACKEND", "Agg")

from models.errors import ConvergenceError, InfeasibleError, InputError  # noqa: E402


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as argparse does, but with the hint
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_params(p):
    p.add_argument("--params", metavar="F", help="parameter TOML file (default: the paper preset)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="cvtplan", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("reproduce", help="every figure and table of the paper")
    p.add_argument("--out", default="reproduction", metavar="DIR")
    _add_params(p)

    p = sub.add_parser("curves", help="quasi-static efficiency against speed")
    _add_params(p)
    p.add_argument("--terrain", default=None, help="a Table I terrain (default: the design terrain)")
    p.add_argument("--speeds", default=None, metavar="V1,V2,...", help="speeds in m/s")
    p.add_argument("--json", metavar="F")
    p.add_argument("--plot", metavar="PNG", help="also draw the curves to this file")

    p = sub.add_parser("design", help="the sizing loop (eqs. 17-26) and its iterations")
    _add_params(p)
    p.add_argument("--json", metavar="F")

    p = sub.add_parser("plan", help="optimal CVT schedule vs direct drive on a mission")
    p.add_argument("mission", help="mission file (CSV or TOML) or built-in name")
    _add_params(p)
    p.add_argument("--out", default=None, metavar="DIR", help="write plan.json, schedule.csv and figures here")
    p.add_argument("--json", metavar="F")
    p.add_argument("--degree", type=int, default=3, help="collocation degree (default 3)")
    p.add_argument("--scheme", default="radau", choices=("radau", "legendre"))
    p.add_argument("--max-iter", type=int, default=3000, help="IPOPT iteration cap")
    p.add_argument("--refine", type=int, default=1, help="split each mission interval into N (default 1)")
    p.add_argument("--max-interval", type=float, default=2.0, metavar="S",
                   help="split intervals longer than S seconds (default 2; sparse missions)")
    p.add_argument("--endurance", action="store_true",
                   help="also report how long each robot runs the mission repeated on a full pack")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--policy", action="store_true",
                   help="also drive the causal ratio policy (cvtplan policy) over the mission and compare")
    p.add_argument("--policy-file", metavar="F", help="the policy.json to drive (implies --policy)")

    p = sub.add_parser("sensitivity", help="d(optimal CVT battery energy)/d(parameter)")
    p.add_argument("mission", help="mission file (CSV or TOML) or built-in name")
    _add_params(p)
    p.add_argument("--json", metavar="F")
    p.add_argument("--max-iter", type=int, default=3000, help="IPOPT iteration cap")
    p.add_argument("--quiet", action="store_true", help="no progress output")

    p = sub.add_parser("sweep", help="parameter/mission sweeps (grid of plans)")
    p.add_argument("config", help="sweep TOML file")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (default 1)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a Dask distributed scheduler address (needs the 'dask[distributed]' extra)")
    p.add_argument("--resume", action="store_true", help="skip cases already in the output folder")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: from the config)")
    p.add_argument("--quiet", action="store_true", help="no progress output")

    p = sub.add_parser("check", help="design requirements, each pass/fail with its margin (exit 3 on a fail)")
    p.add_argument("config", help="requirements TOML file")
    p.add_argument("--json", metavar="F")
    p.add_argument("--quiet", action="store_true", help="no progress output")

    from . import policy_command
    policy_command.add_subcommand(sub)

    try:
        from missions import cli as mcli
    except ImportError:  # pragma: no cover - missions package always present when installed
        mcli = None
    if mcli is not None and hasattr(mcli, "add_subcommands"):
        mcli.add_subcommands(sub)
    return parser


def _dispatch(args) -> int:
    cmd = args.command
    if cmd in ("reproduce", "curves", "design"):
        from . import core_commands
        return getattr(core_commands, f"{cmd}_command")(args)
    if cmd == "plan":
        from . import plan_command
        return plan_command.plan_command(args)
    if cmd == "sweep":
        from . import sweep
        return sweep.sweep_command(args)
    if cmd == "check":
        from . import check
        return check.check_command(args)
    if cmd == "sensitivity":
        from . import sensitivity_command
        return sensitivity_command.sensitivity_command(args)
    if hasattr(args, "handler"):
        return args.handler(args)
    raise InputError(f"unknown command {cmd!r}")  # pragma: no cover


def _one_line(message) -> str:
    """The message on one line (a multi-line text from a library would break the contract)."""
    return " ".join(part.strip() for part in str(message).splitlines() if part.strip())


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # No np.errstate here: bad input is rejected where it is read (models.params ranges,
    # missions caps, ocp._io path checks) before any arithmetic, and tests calling main()
    # must still see any numpy warning (filterwarnings = error).
    try:
        return int(_dispatch(args) or 0)
    except (InputError, InfeasibleError, ConvergenceError) as e:
        print(f"cvtplan {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `cvtplan curves | head`: the reader left, nothing is wrong
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except KeyboardInterrupt:
        print("cvtplan: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # an internal failure: one line, exit 1
        if os.environ.get("CVTPLAN_DEBUG"):
            raise
        print(f"cvtplan {args.command}: internal error: {type(e).__name__}: {_one_line(e)} "
              "(set CVTPLAN_DEBUG=1 for a traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
