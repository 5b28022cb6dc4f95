"""``python -m cvtplan``: the ``cvtplan`` command line."""
import sys

from cvtplan.ocp.cli import main

if __name__ == "__main__":
    sys.exit(main())
