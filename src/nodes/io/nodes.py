"""Node declarations of the io job: ``io.read_points`` and ``io.write_points``."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from curveflow.graph.ports import Files
from curveflow.graph.progress import report_progress
from curveflow.graph.spec import Input, InputPath, Output, OutputPath, Params, node
from curveflow.nodes.io import registry
from curveflow.nodes.io.points_io import read_points as _read
from curveflow.nodes.io.points_io import write_points as _write
from curveflow.nodes.types import Points

Format = Literal[registry.format_names()]  # type: ignore[valid-type]
_EXTENSIONS = " ".join(sorted(registry.extensions()))


def _check_format(params: Params, verb: str) -> Params:
    """Validation of a graph: the file's format is known and its libraries are installed
    (from the format registry), reported on the ``path`` param with the pip line."""
    path, fmt = params.path, params.format  # type: ignore[attr-defined]
    try:
        entry = registry.detect_format(path, fmt)
        problems = registry.missing_libraries(entry, verb)
    except ValueError as exc:
        problems = [str(exc)]
    if problems:
        raise ValidationError.from_exception_data(type(params).__name__, [
            InitErrorDetails(type=PydanticCustomError("point_format", msg), loc=("path",),
                             input=path) for msg in problems])
    return params


class ReadPointsParams(Params):
    path: InputPath = Field(description=f"Point file to read ({_EXTENSIONS}).")
    format: Format | None = Field(None, description="Format; default from the extension.")
    columns: dict[str, int | str | list[int | str]] | None = Field(
        None, description="Text/npy column mapping, e.g. {'x': 0, 'y': 1, 'z': 2} or header "
                          "names; 'r','g','b' → rgb, 'nx','ny','nz' → normals, other keys "
                          "become attributes. Default: header names, else first columns.")
    delimiter: str | None = Field(None, description="Text column separator; default ',' for "
                                                    "csv, else sniffed (',', ';', tab, space).")
    skip_rows: int = Field(0, ge=0, description="Text lines to skip before header/data.")
    dim: Literal["auto", 2, 3] = Field("auto", description="2 drops z; 3 requires it.")
    ordered: bool = Field(False, description="The rows are an ordered point sequence.")
    scan: int | None = Field(None, ge=0, description="E57: read only this scan (0-based); "
                                                     "default all scans merged, poses applied.")

    @model_validator(mode="after")
    def _format_usable(self) -> ReadPointsParams:
        return _check_format(self, "reading")


@node("io.read_points", version="2", outputs={"points": Output(Points, "The cloud read.")})
def read_points(params: ReadPointsParams) -> dict[str, Any]:
    """Read a point cloud file (format by extension or ``format``).

    Colours (``rgb`` in [0, 1]), normals, intensity and other per-point fields come
    along as point attributes. A file without points (0 bytes, only a header) and a
    broken, truncated or non-regular file are errors naming the file. Optional
    libraries (laspy for LAS/LAZ, pye57 for E57) are imported only for their format;
    when one is missing, validating the graph already fails with the pip line. Long
    reads report their progress (text, LAS/LAZ and E57 in blocks).
    """
    pts = _read(params.path, params.format, columns=params.columns,
                delimiter=params.delimiter, skip_rows=params.skip_rows, dim=params.dim,
                ordered=params.ordered, scan=params.scan,
                progress=lambda f: report_progress(f, "reading"))
    return {"points": pts}


class WritePointsParams(Params):
    path: OutputPath = Field(description="Target file; the extension picks the format.")
    format: Format | None = Field(None, description="Format; default from the extension.")

    @model_validator(mode="after")
    def _format_usable(self) -> WritePointsParams:
        return _check_format(self, "writing")


@node("io.write_points", version="1",
      inputs={"points": Input(Points, "The cloud to write.")},
      outputs={"files": Output(Files, "The absolute path written.")})
def write_points(params: WritePointsParams, points: Points) -> dict[str, Any]:
    """Write a point cloud atomically (temp file + rename; never half-written).

    Text formats keep full float64 precision; csv/txt carry the attributes as named
    columns. LAS/LAZ use a 0.1 mm scale and an offset at the cloud's minimum corner.
    """
    return {"files": Files((_write(points, params.path, params.format),))}
