"""``python -m curveflow``: the command line."""

import sys

from curveflow.cli import entry

sys.exit(entry())
