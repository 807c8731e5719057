"""``curveflow examples DIR``: copy the graphs that ship with curveflow into DIR.

The graphs are package data (``curveflow.examples``, the repository's ``graphs/``
folder), so an installed wheel has them. They are copied with their folders
(``DIR/paper/study.json``, ``DIR/hbim/vault_synthetic.json``, …); every relative path
in them stays inside its graph's folder (outputs go to ``<graph folder>/out/``), so a
copied example runs anywhere: ``curveflow run DIR/paper/study.json``.
"""

from __future__ import annotations

import argparse
import shutil
from importlib.resources import as_file, files
from pathlib import Path

from curveflow.graph.errors import UserError

NAME = "examples"
HELP = "copy the shipped example graphs into a folder"

__all__ = ["copy_examples", "shipped_graphs"]


def _graph_files(root: Path) -> list[Path]:
    """The graphs under ``root``, relative to it: one folder deep (``paper/study.json``),
    as the wheel's package data ships them — never the ``out/`` files a run leaves
    beside a graph in a source checkout."""
    return sorted(p.relative_to(root) for p in root.glob("*/*.json"))


def shipped_graphs() -> list[str]:
    """The shipped graphs as paths relative to the examples folder (``paper/study.json``)."""
    with as_file(files("curveflow.examples")) as root:
        return [str(p) for p in _graph_files(Path(root))]


def copy_examples(target: Path, overwrite: bool = False) -> list[Path]:
    """Copy every shipped graph into ``target`` (created if missing), keeping folders.

    Refuses (UserError) to replace an existing file unless ``overwrite``.
    """
    written = []
    with as_file(files("curveflow.examples")) as root:
        rel = _graph_files(Path(root))
        clash = [r for r in rel if (target / r).exists()]
        if clash and not overwrite:
            raise UserError(f"{target / clash[0]} exists (and {len(clash) - 1} more); "
                            f"choose an empty folder or pass --overwrite")
        for r in rel:
            (target / r).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(Path(root) / r, target / r)
            written.append(target / r)
    return written


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", help="folder to copy the graphs into (created if missing)")
    p.add_argument("--overwrite", action="store_true", help="replace existing files")


def run(args: argparse.Namespace) -> int:
    target = Path(args.dir)
    written = copy_examples(target, args.overwrite)
    for path in written:
        print(path)
    print(f"{len(written)} graphs copied; run one with: curveflow run "
          f"{target / 'paper' / 'study.json'}")
    return 0
