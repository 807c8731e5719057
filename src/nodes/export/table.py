"""Tables as Markdown and CSV files (the comparative study's output)."""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Sequence
from typing import Any

from curveflow.nodes.io.atomic import atomic_output

__all__ = ["table_csv", "table_markdown", "write_text"]


def _cell(v: Any) -> str:
    return "" if v is None else str(v)


def table_markdown(columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub-flavoured Markdown table; numbers right-aligned."""
    numeric = [all(isinstance(r[i], (int, float)) or r[i] is None for r in rows)
               for i in range(len(columns))]
    lines = ["| " + " | ".join(columns) + " |",
             "|" + "|".join("---:" if n else "---" for n in numeric) + "|"]
    lines += ["| " + " | ".join(_cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def table_csv(columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows([[_cell(v) for v in r] for r in rows])
    return buf.getvalue()


def write_text(path: str, text: str) -> str:
    """Write ``text`` (UTF-8) atomically; returns the absolute path."""
    with atomic_output(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
    return os.path.abspath(path)
