"""Mission commands of ``cvtplan``: ``missions``, ``mission synth``, ``mission import``.

:func:`add_subcommands` registers them on ocp.cli's subparsers; each sets ``handler``,
which returns the exit code.  Bad input raises InputError (ocp.cli: one line, exit 2).
Output files are written atomically, their format chosen by extension (.csv or .toml;
TOML needs a segment description, so an imported log is written as CSV).
"""
from __future__ import annotations

from pathlib import Path

from models.errors import InputError
from models.terrain import TERRAINS

from ._files import check_output_file
from .catalog import builtin_summaries
from .csv_format import save_csv
from .importer import import_log
from .mission import SPEED_ALLOWED, Mission
from .synth import measured_percents, speed_edge, synthesize
from .toml_format import save_toml

_SAVERS = {".csv": save_csv, ".toml": save_toml}


def add_subcommands(subparsers) -> None:
    p = subparsers.add_parser("missions", help="list the built-in missions",
                              description="List the built-in missions (usable wherever a mission path is).")
    p.set_defaults(handler=list_command)

    m = subparsers.add_parser("mission", help="make mission files: synthesise one or import a robot log",
                              description="Make mission files.")
    msub = m.add_subparsers(dest="mission_command", required=True, metavar="{synth,import}")

    s = msub.add_parser("synth", help="a profile with bounded acceleration following a speed histogram",
                        description="Synthesise a speed profile whose time-weighted histogram follows "
                                    "the given one, with bounded acceleration (missions.synth).")
    s.add_argument("--bins", required=True, metavar="E0,E1,...",
                   help="speed bin edges in m/s, starting at 0 (e.g. 0,0.1,0.5,1,2.4)")
    s.add_argument("--percents", required=True, metavar="P1,P2,...",
                   help="share of time per bin in percent; with --standstill-percent they add up to 100")
    s.add_argument("--standstill-percent", type=float, default=0.0, metavar="P",
                   help="share of time at exactly 0 m/s (default 0)")
    s.add_argument("--duration-s", type=float, required=True, metavar="S", help="mission duration in s")
    s.add_argument("--accel-limit", type=float, required=True, metavar="A", help="m/s^2")
    s.add_argument("--sample-period-s", type=float, default=1.0, metavar="S", help="default 1 s")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0): same seed, same mission")
    s.add_argument("--terrain", default="asphalt", metavar="T[,T2,...]",
                   help=f"Table I terrain(s), drawn per dwell ({', '.join(TERRAINS)}; default asphalt)")
    s.add_argument("--mean-dwell-s", type=float, default=20.0, metavar="S",
                   help="mean time at one speed (default 20 s)")
    s.add_argument("--name", default=None, help="mission name (default: the output file name)")
    s.add_argument("--out", required=True, metavar="F", help="output mission file, .toml or .csv")
    s.set_defaults(handler=synth_command)

    i = msub.add_parser("import", help="a robot drive log (CSV) as a mission",
                        description="Import a robot drive log: speed = |mean of the speed columns| "
                                    "(reversing by magnitude), resampled to a uniform grid; prints "
                                    "the import report (missions.importer).")
    i.add_argument("log", metavar="LOG", help="log CSV file with a header")
    i.add_argument("--time-col", required=True, metavar="C", help="time column (s)")
    i.add_argument("--speed-cols", required=True, metavar="C1,C2,...", help="speed columns (m/s), averaged")
    i.add_argument("--terrain", default=None, metavar="T",
                   help="Table I terrain of the whole log, or of unlabelled cells with --terrain-col")
    i.add_argument("--terrain-col", default=None, metavar="C",
                   help="log column of terrain labels, mapped to Table I: Table I names as they are, "
                        "flooring->tile, sandy_loam->dirt, snow->brush (missions.importer.LOG_TERRAIN_MAP)")
    i.add_argument("--dt", type=float, default=None, metavar="S",
                   help="sample period (default: the median log period to 2 significant digits)")
    i.add_argument("--name", default=None, help="mission name (default: the output file name)")
    i.add_argument("--out", required=True, metavar="F", help="output mission file (.csv)")
    i.set_defaults(handler=import_command)


def _saver(out: str, allowed=tuple(_SAVERS)):
    """The writer for ``--out``, chosen by its extension; the path is checked first."""
    check_output_file(out, "--out")
    suffix = Path(out).suffix.lower()
    if suffix not in allowed:
        raise InputError(f"--out {out}: the file must end in {' or '.join(allowed)}")
    return _SAVERS[suffix]


def _floats(option: str, text: str) -> list[float]:
    values = []
    for k, item in enumerate(text.split(","), start=1):
        try:
            values.append(float(item))
        except ValueError:
            raise InputError(f"{option} {text}: item {k} {item.strip()!r} is not a number") from None
    return values


def _speeds(option: str, text: str) -> list[float]:
    """Comma-separated speeds, each within the mission speed range (missions.mission)."""
    values = _floats(option, text)
    for k, (item, v) in enumerate(zip(text.split(","), values), start=1):
        try:
            speed_edge(option, v)
        except InputError:
            raise InputError(f"{option} {text}: item {k} {item.strip()!r}: must be {SPEED_ALLOWED}") from None
    return values


def _names(option: str, text: str) -> list[str]:
    names = [t.strip() for t in text.split(",")]
    if not all(names):
        raise InputError(f"{option} {text!r}: an empty name in the list")
    return names


def list_command(args) -> int:
    rows = [(s.name, f"{s.duration_s / 60:.1f} min", f"{s.distance_m:.0f} m", ", ".join(s.terrains),
             s.summary) for s in builtin_summaries()]
    header = ("name", "duration", "distance", "terrains", "description")
    widths = [max(len(r[k]) for r in rows + [header]) for k in range(4)]
    for r in [header, *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(r[:4], widths)) + "  " + r[4])
    return 0


def _summary(mission: Mission, out: str) -> str:
    return (f"wrote {out}: mission {mission.name!r}, {mission.duration_s:.1f} s, "
            f"{mission.distance_m:.1f} m, {mission.sample_count} samples, max "
            f"{mission.max_speed_m_s:.3f} m/s, terrains {', '.join(mission.terrains_used)}")


def synth_command(args) -> int:
    save = _saver(args.out)
    edges = _speeds("--bins", args.bins)
    mission = synthesize(
        edges, _floats("--percents", args.percents), args.duration_s, args.accel_limit,
        sample_period_s=args.sample_period_s, seed=args.seed,
        terrain=_names("--terrain", args.terrain), standstill_percent=args.standstill_percent,
        mean_dwell_s=args.mean_dwell_s, name=args.name or Path(args.out).stem)
    save(mission, args.out)
    print(_summary(mission, args.out))
    stand, moving = measured_percents(mission, edges)
    print(f"  histogram achieved: standstill {stand:.2f} %; "
          + ", ".join(f"{a:g}-{b:g} m/s {p:.2f} %" for a, b, p in zip(edges, edges[1:], moving)))
    return 0


def import_command(args) -> int:
    save = _saver(args.out, allowed=(".csv",))
    mission, report = import_log(
        args.log, args.time_col, _names("--speed-cols", args.speed_cols), terrain=args.terrain,
        terrain_col=args.terrain_col, sample_period_s=args.dt, name=args.name or Path(args.out).stem)
    save(mission, args.out)
    print(report)
    print(_summary(mission, args.out))
    return 0

