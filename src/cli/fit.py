"""``curveflow fit [INPUT]``: measure a cloud, choose and run a method chain, write the
curves and the equivalent graph."""

from __future__ import annotations

import argparse

from curveflow.cli.common import add_cache_dir

NAME = "fit"
HELP = "fit curves to a point-cloud file in one command"


def add_arguments(f: argparse.ArgumentParser) -> None:
    f.add_argument("input", nargs="?", help="point-cloud file (a built-in sample if omitted)")
    f.add_argument("--goal", choices=["sketch", "accurate", "topology"], default="accurate")
    f.add_argument("--out", help="curves file (.dxf, .ifc, .3dm, .svg, .json)")
    f.add_argument("--plot", help="PNG picture of the result")
    f.add_argument("--graph", dest="graph_out", help="write the equivalent graph here")
    add_cache_dir(f)
    f.add_argument("--quiet", action="store_true")


def run(args: argparse.Namespace) -> int:
    from curveflow.nodes.analyze.fit_cli import fit_command

    return fit_command(args)
