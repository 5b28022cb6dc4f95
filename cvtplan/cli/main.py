"""The ``cvtplan`` command line (docs/cli.md).

Every command is a subparser whose ``handler`` (``set_defaults(handler=...)``) takes the
parsed arguments and returns the exit code; handlers are imported only when their command
runs, so ``cvtplan --help`` imports neither CasADi nor matplotlib.

Conventions, the same on every command: ``--version``; ``-q/--quiet`` (no progress
messages; ``reproduce``, whose results are files, then prints nothing); ``-v/--verbose``
(an internal failure prints its traceback, as ``CVTPLAN_DEBUG=1``); ``--json -`` writes the
JSON document to stdout, and the report that would go there goes to stderr instead.

Exit codes: 0 success; 2 bad usage, bad input, an infeasible mission or a solver that did
not converge (the message says what to change); 3 a design check that fails, or a
``reproduce --strict`` claim outside its tolerance; 1 an internal failure; 130 an
interrupt.  Errors are one line on stderr, never a traceback.
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import importlib
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from cvtplan._version import __version__
from cvtplan.messages.errors import ConvergenceError, InfeasibleError, InputError
from cvtplan.ocp.options import CLI_DESTS, CLI_FLAGS, SCHEMES, RefusedOption, cli_type

DESCRIPTION = ("Optimal CVT shift schedules for battery-powered ground robots, and whether a "
               "CVT is worth its mass against a fixed-ratio direct drive.")
EPILOG = ("Run 'cvtplan COMMAND --help' for a command's options. Exit codes: 0 success, 2 bad "
          "input or an infeasible mission, 3 a failed check (or reproduce --strict), 1 an "
          "internal failure, 130 interrupted.")

#: Exit code of ``check`` when a requirement fails and of ``reproduce --strict`` when a
#: claim is outside its tolerance.
EXIT_FAILED_CHECK = 3


class _HelpFormatter(argparse.HelpFormatter):
    """Shows a planner option's default, read from PlanOptions/SolverOptions (ocp.options)
    only when that help is printed, so that building the parser imports no CasADi."""

    def _expand_help(self, action):
        key = getattr(action, "planner_key", None)
        if key is not None:
            from cvtplan.ocp.options import planner_defaults
            action = copy.copy(action)
            action.default = planner_defaults()[key]
        return super()._expand_help(action)


#: The planner options on the command line: help text and argparse arguments per key of
#: ocp.options.KEYS (the defaults are the dataclasses', filled in by ocp.options).
_PLANNER_OPTIONS = {
    "degree": ({"type": int}, "collocation degree, 1-9 (default %(default)s)"),
    "scheme": ({"choices": SCHEMES}, "collocation points: Radau IIA or Gauss-Legendre (default %(default)s)"),
    "max_iter": ({"type": int}, "IPOPT iteration cap (default %(default)s)"),
    "refine": ({"type": int}, "split each mission interval into N (default %(default)s)"),
    "max_interval_s": ({"type": float, "metavar": "S"},
                       "split intervals longer than S seconds (default %(default)s; sparse missions)"),
    "tol": ({"type": float, "metavar": "REL"},
            "mesh refinement: split intervals where a limit breaks between collocation points or the "
            "energy error estimate is large, and re-solve, until both robots' estimated energy error "
            "is at most REL relative (default 1e-4; 0: no refinement, the error is still reported)"),
}


def _add_planner_options(p: argparse.ArgumentParser, keys: tuple[str, ...]) -> None:
    """The planner options ``keys`` on ``p``; left out, an option is None (its default)."""
    for key in keys:
        kwargs, text = _PLANNER_OPTIONS[key]
        if "type" in kwargs:   # the word checked by the option's rule (ocp.options.RULES)
            kwargs = {**kwargs, "type": cli_type(key, CLI_FLAGS[key])}
        action = p.add_argument(CLI_FLAGS[key], dest=CLI_DESTS[key], default=None, help=text, **kwargs)
        action.planner_key = key


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):  # one line, exit 2, as argparse does, but with the hint
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


class _Lazy:
    """A handler ``module:function`` imported when called (keeps ``--help`` light)."""

    def __init__(self, module: str, function: str):
        self.module, self.function = module, function

    def __call__(self, args) -> int:
        return getattr(importlib.import_module(self.module), self.function)(args)

    def __repr__(self) -> str:
        return f"{self.module}:{self.function}"


def _add_params(p):
    p.add_argument("--params", metavar="F",
                   help="parameter TOML file (docs/parameters.md; default: the paper preset)")


def _add_json(p, what="the results"):
    p.add_argument("--json", metavar="F", help=f"also write {what} as JSON to F ('-': to stdout only)")


def _add_mpc(p):
    p.add_argument("--dt", type=float, default=0.5, metavar="S",
                   help="the controller's sample grid (s, default 0.5); steps and horizons are multiples of it")
    p.add_argument("--max-iter", type=cli_type("max_iter", "--max-iter"), default=3000,
                   help="IPOPT iteration cap per solve (default 3000)")


def _add_common(p) -> None:
    """--version, -q, -v on a (sub)command parser, unless it has them already."""
    have = p._option_string_actions
    if "--version" not in have:
        p.add_argument("--version", action="version", version=f"cvtplan {__version__}",
                       help="print the version and exit")
    if "--quiet" not in have and "-q" not in have:
        p.add_argument("-q", "--quiet", action="store_true", help="no progress messages")
    if "--verbose" not in have and "-v" not in have:
        p.add_argument("-v", "--verbose", action="store_true",
                       help="print the traceback of an internal failure (as CVTPLAN_DEBUG=1)")


def leaf_parsers(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """Every parser that runs a command: the subparsers without subparsers of their own."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield parser
        return
    for action in subs:
        for child in dict.fromkeys(action.choices.values()):
            yield from leaf_parsers(child)


def command_parsers() -> dict[str, argparse.ArgumentParser]:
    """Every command's parser, by its words: ``{"plan": ..., "mission import": ...}``."""
    return {leaf.prog.split(" ", 1)[1]: leaf for leaf in leaf_parsers(build_parser())}


#: The mission commands' one-line help, so that the top-level listing (``cvtplan --help``)
#: need not import :mod:`missions` and numpy; a test holds them equal to cli.mission_commands's.
MISSION_COMMANDS = {
    "missions": "list the built-in missions and routes",
    "mission": "make mission files: synthesise one or import a robot log (CSV or ROS bag)",
}


def _command_word(argv) -> str | None:
    """The command named in ``argv`` (its first word that is not an option), if any."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser; with ``argv``, only what parsing ``argv`` needs (the mission
    commands are then registered only when ``argv`` names one of them)."""
    parser = _Parser(prog="cvtplan", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"cvtplan {__version__}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    p = sub.add_parser("plan", help="optimal CVT schedule vs direct drive on a mission",
                       description="Plan the optimal CVT ratio schedule over a mission by direct "
                                   "collocation and compare it with direct drive.")
    p.add_argument("mission", help="mission file (CSV or TOML) or built-in name (see 'cvtplan missions')")
    _add_params(p)
    p.add_argument("--out", default=None, metavar="DIR", help="write plan.json, schedule.csv and plan.png here")
    _add_json(p, "plan.json")
    _add_planner_options(p, ("degree", "scheme", "max_iter", "refine", "max_interval_s", "tol"))
    p.add_argument("--method", default=None, choices=("collocation", "dp"),
                   help="collocation NLP (the default) or dp: dynamic programming on --dp-levels ratio levels, "
                        "a quick feasible schedule above the optimum by its grid error")
    p.add_argument("--dp-levels", type=cli_type("dp_levels", "--dp-levels"), default=None, metavar="N",
                   help="ratio levels of --method dp (default: PlanOptions.dp_levels, 81)")
    p.add_argument("--nlp-solver", default=None, choices=("auto", "interior", "ipopt"),
                   help="what solves the collocation NLP: auto (the default: the banded interior-point "
                        "method, IPOPT if it does not converge), interior (that method only) or ipopt "
                        "(IPOPT with MUMPS, the reference); plan.json's solver.nlp_solver says which ran")
    p.add_argument("--endurance", action="store_true",
                   help="also report how long each robot runs the mission repeated on a full pack")
    p.add_argument("--policy", action="store_true",
                   help="also drive the causal ratio policy (cvtplan policy) over the mission and compare")
    p.add_argument("--policy-file", metavar="F", help="the policy.json to drive (implies --policy)")
    p.add_argument("--break-even", action="store_true",
                   help="also find the CVT mass and the constant CVT efficiency at which the CVT "
                        "robot's battery energy equals direct drive's (re-plans the mission ~20 times)")
    p.add_argument("--time-budget", type=cli_type("time_budget_s", "--time-budget"), default=None, metavar="S",
                   help="a route only: the trip's time budget in s (overrides the file's time_budget_s)")
    p.add_argument("--pareto", type=cli_type("pareto", "--pareto"), default=None, metavar="N",
                   help="a route only: N points of the energy against trip-time front of both robots "
                        "(plan.json's pareto; pareto.csv and pareto.png with --out)")
    p.set_defaults(handler=_Lazy("cvtplan.cli.plan_command", "plan_command"))

    p = sub.add_parser("mpc", help="receding-horizon (MPC) ratio control with a speed preview",
                       description="Run the planner as a receding-horizon controller: every --step-s, "
                                   "plan the next --horizon-s of the mission from the current ratio and "
                                   "apply the first step; report its energy against the optimum and the "
                                   "solve time per step (docs/mpc.md).  On a route (--horizon-m D): "
                                   "every mesh interval, plan speed and ratio over the next D metres "
                                   "of the route, against the full-route optimum, both robots.")
    p.add_argument("mission", help="mission file (CSV or TOML), route TOML, or built-in name")
    _add_params(p)
    _add_mpc(p)
    p.add_argument("--horizon-s", type=float, default=None, metavar="H",
                   help="preview horizon (s) on a speed mission (required there)")
    p.add_argument("--horizon-m", type=cli_type("horizon_m", "--horizon-m"), default=None, metavar="D",
                   help="preview distance (m) on a route (required there): speed and ratio replanned every "
                        "mesh interval over the next D metres")
    p.add_argument("--step-s", type=float, default=0.5, metavar="S",
                   help="control step: the part of each plan applied (s, default 0.5)")
    p.add_argument("--out", default=None, metavar="DIR", help="write mpc.json, schedule.csv and mpc.png here")
    _add_json(p, "mpc.json")
    p.set_defaults(handler=_Lazy("cvtplan.cli.mpc_command", "mpc_command"))

    p = sub.add_parser("preview", help="value of preview: energy against the MPC horizon",
                       description="Battery energy against the preview horizon (the causal policy, "
                                   "receding horizons, the full-mission optimum) on missions (docs/mpc.md).")
    p.add_argument("missions", nargs="+", metavar="MISSION", help="mission files or built-in names")
    _add_params(p)
    _add_mpc(p)
    p.add_argument("--horizons", default="2,5,10,30", metavar="H1,H2,...",
                   help="horizons in s (default 2,5,10,30)")
    p.add_argument("--step-s", type=float, default=0.5, metavar="S", help="control step (s, default 0.5)")
    p.add_argument("--out", default=None, metavar="DIR", help="write preview.json, preview.csv, preview.png here")
    p.add_argument("--plot", default=None, metavar="PNG", help="also draw the figure to this file")
    _add_json(p, "the table")
    p.set_defaults(handler=_Lazy("cvtplan.cli.mpc_command", "preview_command"))

    p = sub.add_parser("sensitivity", help="d(optimal CVT battery energy)/d(parameter)",
                       description="Sensitivity of the optimal CVT battery energy to every "
                                   "parameter, by the envelope theorem at the optimum.")
    p.add_argument("mission", help="mission file (CSV or TOML) or built-in name")
    _add_params(p)
    _add_json(p, "the sensitivities")
    _add_planner_options(p, ("max_iter", "max_interval_s"))
    p.set_defaults(handler=_Lazy("cvtplan.cli.sensitivity_command", "sensitivity_command"))

    p = sub.add_parser("sweep", help="parameter/mission sweeps (grid of plans)",
                       description="Plan every mission and parameter combination of a sweep file "
                                   "(docs/sweep.md).")
    p.add_argument("config", help="sweep TOML file")
    p.add_argument("--workers", type=cli_type("workers", "--workers"), default=1, help="parallel worker processes (default 1)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a Dask distributed scheduler address (needs the 'dask[distributed]' extra)")
    p.add_argument("--resume", action="store_true", help="skip cases already in the output folder")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: from the config)")
    p.set_defaults(handler=_Lazy("cvtplan.cli.sweep_command", "sweep_command"))

    p = sub.add_parser("check", help="design requirements, each pass/fail with its margin (exit 3 on a fail)",
                       description="Check a design against the requirements of a TOML file "
                                   "(docs/check.md); exit 3 when any fails.")
    p.add_argument("config", help="requirements TOML file")
    _add_json(p, "every requirement's verdict")
    p.set_defaults(handler=_Lazy("cvtplan.cli.check_command", "check_command"))

    p = sub.add_parser("optimize", help="each powertrain designed at its best for missions and requirements",
                       description="Optimise the direct-drive and the CVT robot (gear ratios, CVT ratio "
                                   "range, battery count, design speed) for a mission mix under design "
                                   "requirements (docs/optimize.md); the fair CVT saving and break-even.")
    p.add_argument("config", help="optimize TOML file (a check file plus [[mission]], [objective], [design.*])")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="write design.json, optimized-direct.toml, optimized-cvt.toml, design.md and figures")
    _add_json(p, "the design document")
    p.set_defaults(handler=_Lazy("cvtplan.cli.optimize_command", "optimize_command"))

    p = sub.add_parser("calibrate", help="fit parameters to logs' measured current; charge prediction intervals",
                       description="Fit parameter keys (terrain constants, motor constants, ...) to the measured "
                                   "motor current of robot logs by weighted least squares, cross-validate the "
                                   "charge by leaving each log out, and give each terrain a prediction interval "
                                   "(docs/calibrate.md).")
    p.add_argument("logs", nargs="+", metavar="M.csv",
                   help="mission files with measured current (cvtplan mission import LOG --current-cols ...)")
    _add_params(p)
    p.add_argument("--fit", required=True, metavar="KEYS",
                   help="comma-separated parameter keys to fit (e.g. motor.no_load_current_A, "
                        "terrain.snow.k_m_s2), or the word terrain: k and b (and turning_m2_s2 when "
                        "robot.turning is on) of every terrain of the logs")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="write calibrated.toml, calibration.json, calibration.md and the figures here")
    _add_json(p, "calibration.json")
    p.set_defaults(handler=_Lazy("cvtplan.cli.calibrate_command", "calibrate_command"))

    p = sub.add_parser("validate", help="logs' measured charge against a calibration's prediction intervals "
                                        f"(exit {EXIT_FAILED_CHECK} outside)",
                       description="Predict each log's charge with a calibrated parameter file and check the "
                                   "measured charge against its terrain's prediction interval, read from the "
                                   f"calibration.json beside the file; exit {EXIT_FAILED_CHECK} when a log is "
                                   "outside (docs/calibrate.md).")
    p.add_argument("logs", nargs="+", metavar="M.csv", help="mission files with measured current")
    p.add_argument("--params", metavar="F", default=None,
                   help="the calibrated.toml that cvtplan calibrate wrote (its calibration.json must be beside it)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write heldout.png (measured against predicted charge, with the intervals) and "
                        "residuals.png (each log's current residual over time) here")
    _add_json(p, "every log's verdict")
    p.set_defaults(handler=_Lazy("cvtplan.cli.calibrate_command", "validate_command"))

    p = sub.add_parser("curves", help="quasi-static efficiency against speed",
                       description="Quasi-static efficiency, voltage and battery power against "
                                   "speed, for direct drive and the CVT (the paper's Figs. 2-4).")
    _add_params(p)
    p.add_argument("--terrain", default=None, help="a Table I terrain (default: the design terrain)")
    p.add_argument("--speeds", default=None, metavar="V1,V2,...",
                   help="speeds in m/s (default: 0 to 10 %% past the faster top speed)")
    _add_json(p, "the curves")
    p.add_argument("--plot", metavar="PNG", help="also draw the curves to this file")
    p.set_defaults(handler=_Lazy("cvtplan.cli.core_commands", "curves_command"))

    p = sub.add_parser("design", help="the sizing loop (eqs. 17-26) and its iterations",
                       description="Size the motor and gearbox (eqs. 17-26) and print every iteration.")
    _add_params(p)
    _add_json(p, "the design")
    p.set_defaults(handler=_Lazy("cvtplan.cli.core_commands", "design_command"))

    p = sub.add_parser("params", help="a parameter file: the one in use, or a commented template",
                       description="Print the full parameter set in use as TOML, or, with "
                                   "--template, a commented parameter file with every key, unit, "
                                   "range and default (examples/robot.toml).")
    _add_params(p)
    p.add_argument("--template", action="store_true",
                   help="the commented template with every key instead of the parameters in use")
    p.add_argument("--out", metavar="F", default=None, help="write to F instead of stdout")
    p.set_defaults(handler=params_command)

    p = sub.add_parser("reproduce", help="every figure and claim of the paper",
                       description="Recompute every figure and claim of the paper: "
                                   "reproduction.json, reproduction.md and PNG figures.")
    p.add_argument("--out", default="reproduction", metavar="DIR",
                   help="output folder (default: reproduction)")
    _add_params(p)
    p.add_argument("--strict", action="store_true",
                   help=f"exit {EXIT_FAILED_CHECK} when a claim is outside its tolerance "
                        "(default: exit 0 and report it)")
    p.set_defaults(handler=reproduce_handler)

    from cvtplan.cli import policy_command
    policy_command.add_subcommand(sub)

    if argv is None or _command_word(argv) in MISSION_COMMANDS:
        from cvtplan.cli import mission_commands as mcli
        mcli.add_subcommands(sub)
    else:  # listed in the top-level help only; never parsed (argv names another command)
        for name, text in MISSION_COMMANDS.items():
            sub.add_parser(name, help=text)
    for leaf in leaf_parsers(parser):
        _add_common(leaf)
    return parser


# ------------------------------------------------------------------------------ handlers
def params_command(args: argparse.Namespace) -> int:
    """``cvtplan params [--params F] [--template] [--out F]``."""
    if args.template:
        if args.params is not None:
            raise InputError("--template and --params: the template is always the paper preset; "
                             "give one of them")
        from cvtplan.parameters.schema import template_toml
        text = template_toml()
    else:
        from cvtplan.parameters.params import load, to_toml
        text = to_toml(load(args.params))
    if args.out is None:
        sys.stdout.write(text)
        return 0
    from cvtplan.ocp.outputs import output as _io
    path = _io.check_output_file(args.out, "--out")
    _io.write_text_atomic(path, text)
    if not args.quiet:
        print(f"cvtplan: wrote {path}", file=sys.stderr)
    return 0


def reproduce_handler(args: argparse.Namespace) -> int:
    """``cvtplan reproduce``; with ``-q`` nothing is printed, with ``--strict`` a claim
    outside its tolerance exits 3 (the files are written either way)."""
    from cvtplan.cli import core_commands
    from cvtplan.ocp.studies import claims as R
    with contextlib.ExitStack() as stack:
        if args.quiet:
            devnull = stack.enter_context(open(os.devnull, "w"))
            stack.enter_context(contextlib.redirect_stdout(devnull))
            stack.enter_context(contextlib.redirect_stderr(devnull))
        rc = core_commands.reproduce_command(args)
    if rc or not args.strict:
        return rc
    import json
    doc = json.loads((Path(args.out) / "reproduction.json").read_text(encoding="utf-8"))
    bad = R.claims_outside_tolerance(doc)
    if bad:
        print(f"cvtplan reproduce: --strict: {R.strict_summary(bad)}", file=sys.stderr)
        return EXIT_FAILED_CHECK
    return 0


def _json_to_stdout(args) -> int:
    """``--json -``: the handler writes its JSON to a private file, its report goes to
    stderr, and the JSON document alone is copied to stdout when the handler has finished."""
    with tempfile.TemporaryDirectory(prefix="cvtplan-json-") as tmp:
        args.json = str(Path(tmp) / "out.json")
        with contextlib.redirect_stdout(sys.stderr):
            rc = args.handler(args)
        doc = Path(args.json)
        if doc.exists():
            text = doc.read_text(encoding="utf-8")
            sys.stdout.write(text if text.endswith("\n") else text + "\n")
            sys.stdout.flush()
    return rc


#: The command-line arguments (argparse dests) that name input files, and what each is.  Every
#: file a command reads is an input (runtime.files.watching notes each as it is checked); these
#: are noted before the command starts, so that an output naming one fails before any work.
INPUT_DESTS = {"mission": "mission file", "missions": "mission file", "logs": "log", "log": "log",
               "config": "config file", "params": "parameter file", "policy_file": "policy file",
               "bag": "ROS bag"}
#: The arguments that name output files or folders (checked against every input).
OUTPUT_DESTS = ("out", "json", "plot")


def _declared_inputs(args) -> list[tuple[str, str]]:
    """``(path, what)`` of the input files named on the command line that exist (a built-in
    mission name is not a file), with the calibration.json beside ``--params``."""
    found = []
    for dest, what in INPUT_DESTS.items():
        value = getattr(args, dest, None)
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, str) and v and "\x00" not in v and os.path.isfile(v):
                found.append((v, what))
    params = getattr(args, "params", None)
    if isinstance(params, str) and params and "\x00" not in params:
        beside = Path(params).parent / "calibration.json"
        if beside.is_file():
            found.append((str(beside), "calibration (beside --params)"))
    return found


def _dispatch(args) -> int:
    from cvtplan.runtime import files

    for path, what in _declared_inputs(args):
        files.note_input(path, what)
    if getattr(args, "json", None) == "-":
        return _json_to_stdout(args)
    return args.handler(args)


def _choose_backend() -> None:
    """The CLI only writes figures to files: matplotlib's Agg backend, whatever the user's."""
    os.environ["MPLBACKEND"] = "Agg"
    if "matplotlib" in sys.modules:
        sys.modules["matplotlib"].use("Agg")


def one_line(message: object) -> str:
    """The message on one line (a multi-line text from a library would break the contract)."""
    return " ".join(part.strip() for part in str(message).splitlines() if part.strip())


def _interrupted() -> int:
    from cvtplan.runtime import interrupts

    interrupts.finishing()   # a second signal no longer cuts the report short
    word, code = interrupts.outcome()
    interrupts.final_line(f"cvtplan: {word}")
    return code


def _late_note(signum: int) -> str:
    import signal

    return (f"cvtplan: {signal.Signals(signum).name} came after the outputs were complete; they are "
            "in place and the command finished")


def _main(argv: list[str]) -> int:
    from cvtplan.runtime import interrupts

    try:
        parser = build_parser(argv)
        try:
            args = parser.parse_args(argv)
        except RefusedOption as e:   # an option's rule (ocp.options.RULES): one line, exit 2
            print(f"cvtplan {_command_word(argv) or ''}: error: {e}".replace(" : ", ": "), file=sys.stderr)
            return 2
        _choose_backend()
        code = _run(args)
        late = interrupts.late()
        if late is not None:        # the outputs were in place: the command succeeded
            interrupts.finishing()
            interrupts.final_line(_late_note(late))
        elif interrupts.received():
            raise KeyboardInterrupt
        interrupts.finishing()
        return code
    except KeyboardInterrupt:
        pass
    while True:
        try:
            return _interrupted()
        except KeyboardInterrupt:   # a second signal while the first is reported
            continue


def main(argv: Sequence[str] | None = None) -> int:
    from cvtplan.ocp.outputs.output import interrupt_warnings_dropped
    from cvtplan.runtime import files, interrupts

    final = argv is None   # the console command: the process ends when this returns
    argv = sys.argv[1:] if argv is None else list(argv)
    # SIGINT exits 130, SIGTERM 143, with one line and no output file (runtime.interrupts);
    # an interrupt that CasADi turned into a failed solve is still an interrupt.  After the
    # exit code is known, a signal exits with it at once (``final``).
    with interrupts.handling(final=final), interrupt_warnings_dropped(), files.watching():
        code = _main(argv)
        interrupts.set_exit_code(code)
    if final and interrupts.abandoned():   # a computation left inside a C++ call: do not wait
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(code)
    return code


def _stopped_by_interrupt(e: BaseException) -> bool:
    """An interrupt was received, or IPOPT stopped because its iteration callback raised
    KeyboardInterrupt ("User_Requested_Stop", also through a wrapping error's cause)."""
    from cvtplan.runtime import interrupts

    seen = set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if getattr(getattr(e, "outcome", None), "status", None) == "User_Requested_Stop":
            return True
        e = e.__cause__ or e.__context__
    return interrupts.received() is not None


def _run(args) -> int:
    # No np.errstate here: bad input is rejected where it is read (parameters.params ranges,
    # missions caps, ocp.outputs.output path checks) before any arithmetic, and tests calling main()
    # must still see any numpy warning (filterwarnings = error).
    try:
        return int(_dispatch(args) or 0)
    except (InputError, InfeasibleError, ConvergenceError) as e:
        if _stopped_by_interrupt(e):
            raise KeyboardInterrupt from None
        print(f"cvtplan {args.command}: error: {one_line(e)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `cvtplan curves | head`: the reader left, nothing is wrong
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115  (replaces stdout until exit)
        return 0
    except Exception as e:  # an internal failure: one line, exit 1
        if _stopped_by_interrupt(e):
            raise KeyboardInterrupt from None
        if os.environ.get("CVTPLAN_DEBUG") or getattr(args, "verbose", False):
            raise
        print(f"cvtplan {args.command}: internal error: {type(e).__name__}: {one_line(e)} "
              "(set CVTPLAN_DEBUG=1 for a traceback)", file=sys.stderr)
        return 1


def run() -> int:
    """The console script and ``python -m cvtplan``: :func:`main`, then SIGINT and SIGTERM
    ignored while the interpreter exits.  When ``main`` has returned, its outputs are in
    place (or none were started); a signal landing during the interpreter's teardown, after
    Python has restored the default handlers, would otherwise kill the process (status -2)
    instead of letting it exit with the code ``main`` returned."""
    import signal

    rc = main()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    return rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run())
