"""The ``curveflow`` command line: one module per command.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``; adding a command is one module and one entry in ``COMMANDS``.

Exit codes: 0 success; 2 a user error (invalid graph, bad params, missing or unreadable
file, bad input data — :func:`curveflow.graph.errors.is_user_error`), printed as one
message without a traceback; 1 an internal error (a bug), said to be one, its traceback
written to a file whose path is printed; 130 interrupted; 141 the reader of the output
went away (``curveflow schema | head -1``), which ends quietly as it does for other Unix
tools.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import traceback
from collections.abc import Sequence
from types import ModuleType

from curveflow.cli import cache, catalogue, draw, examples, fit, run, serve, validate
from curveflow.graph.errors import RunError, is_user_error

__all__ = ["COMMANDS", "entry", "main"]

COMMANDS: tuple[ModuleType, ...] = (run, validate, catalogue.nodes, catalogue.schema, draw,
                                    cache, fit, serve, examples)
EXIT_BROKEN_PIPE = 128 + 13  # as if killed by SIGPIPE


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("curveflow")
    except PackageNotFoundError:
        from curveflow import __version__

        return __version__


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="curveflow", description="Node-based curve fitting for "
                                "point clouds (HBIM).")
    p.add_argument("--version", action="version", version=f"curveflow {_version()}")
    sub = p.add_subparsers(dest="command", required=True)
    for cmd in COMMANDS:
        cmd.add_arguments(sub.add_parser(cmd.NAME, help=cmd.HELP))
    return p


def _quiet_pipe() -> int:
    """The reader closed stdout: point it at /dev/null so that the interpreter's final
    flush cannot complain, and end as a killed-by-SIGPIPE tool would."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return EXIT_BROKEN_PIPE


def _internal(exc: BaseException, command: str) -> int:
    from curveflow.cli.common import write_traceback

    text = "".join(traceback.format_exception(exc))
    try:
        where = f"the traceback is in {write_traceback(text, command)}"
    except OSError:
        where = f"traceback:\n{text}"
    print(f"internal error (a bug, not a problem with your graph or data): "
          f"{type(exc).__name__}: {exc}\n  {where}; please report it", file=sys.stderr)
    return 1


def _run_failed(exc: RunError) -> int:
    from curveflow.cli.common import write_traceback

    for f in exc.failures:
        print(f"error: {f}", file=sys.stderr)
        if not f.user_error and f.traceback:
            print(f"  the traceback is in {write_traceback(f.traceback, f.node_id)}; "
                  "please report it", file=sys.stderr)
    return 2 if exc.user_error else 1


def entry() -> int:
    """The ``curveflow`` program (console script, ``python -m curveflow``): :func:`main`
    on ``sys.argv``, then ``gc.freeze()`` before the interpreter exits.

    At exit the interpreter's last collections traverse every object the run left (a
    Dask run: the whole of ``distributed``); frozen, they are left to the operating
    system, which frees the process at once: ``curveflow run`` ends 0.25-0.4 s sooner
    (measured, 2 workers, processes and dask). Nothing waits on those collections: the
    outputs are written and closed by then (atomic writes), the standard streams are
    flushed by the interpreter, and ``atexit`` handlers still run. Not done in
    :func:`main`, which tests and other programs call in their own long-lived process.
    """
    code = main()
    gc.freeze()
    return code


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except BrokenPipeError:  # --help into a closed pipe
        return _quiet_pipe()
    command = {cmd.NAME: cmd for cmd in COMMANDS}[args.command]
    try:
        code = command.run(args)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        return _quiet_pipe()
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except RunError as exc:
        return _run_failed(exc)
    except Exception as exc:
        if is_user_error(exc):
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return _internal(exc, args.command)
