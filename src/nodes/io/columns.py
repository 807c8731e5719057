"""Column mappings of tables (text files and ``.npy`` arrays): which column holds x, y,
z and each attribute."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

from curveflow.graph.errors import InputError
from curveflow.nodes.io.common import colour_keys

__all__ = ["ColumnSpec", "column_map", "show_header"]

#: a column given by 0-based number or header name, or a list of them (rgb, normals).
ColumnSpec = int | str | Sequence[int | str]

#: a plausible column name: what a header line of a point table holds.
_NAME = re.compile(r"[A-Za-z_][\w .()\[\]/%+-]{0,39}")


def show_header(header: Sequence[str]) -> str:
    """The header's names for a message, or a note if they do not look like column names
    (an error must not echo a line of whatever file the reader was pointed at)."""
    if len(header) <= 40 and all(_NAME.fullmatch(h) for h in header):
        return str(list(header))
    return "(a first line that is not a list of column names)"


def _resolve_column(path: str, spec: int | str, header: list[str] | None, ncols: int,
                    key: str) -> int:
    if isinstance(spec, bool) or not isinstance(spec, int | str):
        raise InputError(f"{path}: columns[{key!r}] must be a column number or header "
                         f"name (got {spec!r})")
    if isinstance(spec, str):
        if header is None:
            raise InputError(f"{path}: columns[{key!r}] = {spec!r} names a column, but the "
                             f"file has no header line; use 0-based column numbers instead")
        low = [h.lower() for h in header]
        if spec.lower() not in low:
            raise InputError(f"{path}: columns[{key!r}] = {spec!r} is not a column of the "
                             f"header (columns are {show_header(header)})")
        return low.index(spec.lower())
    if not -ncols <= spec < ncols:
        raise InputError(f"{path}: columns[{key!r}] = {spec} is out of range: the file has "
                         f"{ncols} column(s), numbered 0..{ncols - 1}")
    return spec % ncols


def column_map(path: str, columns: Mapping[str, ColumnSpec] | None, header: list[str] | None,
               ncols: int, defaults: Mapping[int, list[str]] | None = None
               ) -> dict[str, list[int]]:
    """{target: [column indices]}: 'x', 'y', optional 'z', then attributes.

    columns : the user's mapping (see :func:`~curveflow.nodes.io.points_io.read_points`).
    header : the file's column names, or None.
    ncols : the number of columns of the data.
    defaults : without a mapping or a header: number of columns → the names of the
        format's standard columns (e.g. ``{6: ["x", "y", "z", "nx", "ny", "nz"]}``);
        the largest entry that fits is used, else x, y (and z).
    """
    out: dict[str, list[int]] = {}
    if columns:
        for key, spec in columns.items():
            specs = list(spec) if isinstance(spec, list | tuple) else [spec]
            out[str(key)] = [_resolve_column(path, s, header, ncols, str(key)) for s in specs]
        missing = [k for k in ("x", "y") if k not in out]
        if missing:
            raise InputError(f"{path}: the columns mapping must give 'x' and 'y' "
                             f"(missing {missing}); e.g. columns={{'x': 0, 'y': 1, 'z': 2}}")
        groups = colour_keys(list(out))
        for key, idx in groups.items():
            names = list(out)
            out[key] = [out.pop(names[i])[0] for i in idx]
        return out
    if header is not None:
        names = [h.lower() for h in header]
        if len(names) != ncols:
            raise InputError(f"{path}: the header has {len(names)} names but the data lines "
                             f"have {ncols} columns; fix the header or pass columns=")
        if "x" not in names or "y" not in names:
            raise InputError(f"{path}: the header {show_header(header)} has no 'x' and 'y' "
                             f"columns; pass "
                             f"columns= to say which columns hold the coordinates")
        used = {names.index("x"), names.index("y")}
        out["x"], out["y"] = [names.index("x")], [names.index("y")]
        if "z" in names:
            out["z"] = [names.index("z")]
            used.add(names.index("z"))
        for key, idx in colour_keys(names).items():
            out[key] = idx
            used.update(idx)
        for i, n in enumerate(names):
            if i not in used and n:
                out[re.sub(r"\W+", "_", n).strip("_") or f"column_{i}"] = [i]
        return out
    names_by_count = defaults or {}
    known = [k for k in sorted(names_by_count) if k <= ncols]
    names = names_by_count[known[-1]] if known else ["x", "y", "z"][: min(ncols, 3)]
    if ncols < 2:
        raise InputError(f"{path}: the data lines have {ncols} column(s); point files "
                         f"need at least x and y (check delimiter=)")
    for key, idx in colour_keys(names).items():
        out[key] = idx
    for i, n in enumerate(names):
        if n in ("x", "y", "z", "intensity"):
            out[n] = [i]
    return out
