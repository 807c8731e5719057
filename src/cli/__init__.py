"""The ``curveflow`` command line: one module per command.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``; adding a command is one module and one entry in ``COMMANDS``.

Exit codes: 0 success; 2 a user error (invalid graph, bad params, missing file, bad
input data), printed as a message without a traceback; 1 an internal failure of a node
(printed with its traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from types import ModuleType

from curveflow.cli import cache, catalogue, draw, examples, fit, run, serve, validate
from curveflow.graph.errors import UserError

__all__ = ["COMMANDS", "main"]

COMMANDS: tuple[ModuleType, ...] = (run, validate, catalogue.nodes, catalogue.schema, draw,
                                    cache, fit, serve, examples)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="curveflow", description="Node-based curve fitting for "
                                "point clouds (HBIM).")
    sub = p.add_subparsers(dest="command", required=True)
    for cmd in COMMANDS:
        cmd.add_arguments(sub.add_parser(cmd.NAME, help=cmd.HELP))
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    command = {cmd.NAME: cmd for cmd in COMMANDS}[args.command]
    try:
        return command.run(args)
    except (UserError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
