"""``python -m cvtplan``: the ``cvtplan`` command line (:mod:`cvtplan.cli.entry`, whose import
installs the signal handlers before the command line and its numerical packages are imported)."""
import sys

from cvtplan.cli.entry import run

if __name__ == "__main__":
    sys.exit(run())
