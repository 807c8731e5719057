"""``python -m curveflow.cli``."""

import sys

from curveflow.cli import entry

sys.exit(entry())
