"""``python -m curveflow``: the command line."""

import sys

from curveflow.cli import main

sys.exit(main())
