"""Rewrite the generated built-in missions: ``python -m cvtplan.missions.regenerate_builtins [FOLDER]``.

FOLDER defaults to the package's own ``data`` folder (a maintainer's checkout with an
editable install); a test writes into a temporary folder and compares.

Only ``eod-paper.toml`` is generated (from missions.EOD_PAPER_HISTOGRAM and
EOD_PAPER_SYNTHESIS, fixed seed); the other built-ins are written by hand.  The tests check
that the stored file is exactly what this produces.
"""
from __future__ import annotations

from pathlib import Path

from cvtplan.missions._files import write_text_atomic
from cvtplan.missions.catalog import eod_paper_mission
from cvtplan.missions.toml_format import to_toml_text

GENERATED = {"eod-paper.toml": eod_paper_mission}


def regenerate(folder: Path) -> list[Path]:
    """Write every generated built-in into ``folder``; returns the paths written."""
    written = []
    for file_name, make in GENERATED.items():
        write_text_atomic(folder / file_name, to_toml_text(make()))
        written.append(folder / file_name)
    return written


def main(argv: list[str] | None = None) -> int:
    """The entry point: FOLDER (default: this package's ``data`` folder); prints each path written."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) > 1:
        print("usage: python -m cvtplan.missions.regenerate_builtins [FOLDER]", file=sys.stderr)
        return 2
    folder = Path(args[0]) if args else Path(__file__).resolve().parent / "data"
    if not folder.is_dir():
        print(f"cvtplan.missions.regenerate_builtins: {folder}: not a folder", file=sys.stderr)
        return 2
    for path in regenerate(folder):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
