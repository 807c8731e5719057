"""Measured and inferred length per section: what of a drawing was measured, and what
was inferred across a gap (bridged or extrapolated), section by section.

A section is the first level of an item's layer path (``section_003_at_2.00m::1`` →
``section_003_at_2.00m``), as in the DXF and IFC layers. Lengths are those of the
exported pieces (:class:`~curveflow.nodes.export.geometry.Item`, ``props["length"]``:
curves sampled at 2,000 points per piece, polylines exactly), in the cloud's units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from curveflow.nodes.export.geometry import Item, layer_levels

__all__ = ["SectionLength", "lengths_text", "section_lengths"]


@dataclass(frozen=True)
class SectionLength:
    """One section's totals: ``measured`` and ``inferred`` length (cloud units) and the
    number of inferred pieces."""

    section: str
    measured: float
    inferred: float
    inferred_pieces: int

    @property
    def inferred_percent(self) -> float:
        total = self.measured + self.inferred
        return 100.0 * self.inferred / total if total > 0 else 0.0


def section_lengths(items: Sequence[Item]) -> list[SectionLength]:
    """Totals per section, in the order the sections first appear."""
    acc: dict[str, list[float]] = {}
    for it in items:
        row = acc.setdefault(layer_levels(it.layer)[0], [0.0, 0.0, 0])
        n = float(it.props.get("length", 0.0))
        if it.inferred:
            row[1] += n
            row[2] += 1
        else:
            row[0] += n
    return [SectionLength(s, m, i, int(k)) for s, (m, i, k) in acc.items()]


def _fmt(x: float, units: str) -> str:
    return f"{x:.2f} {units}".strip()


def lengths_text(rows: Sequence[SectionLength], units: str) -> str:
    """One line for the run summary — the total inferred length, its share and every
    section that has some — then one line per section."""
    measured = sum(r.measured for r in rows)
    inferred = sum(r.inferred for r in rows)
    total = measured + inferred
    share = 100.0 * inferred / total if total > 0 else 0.0
    with_gaps = [r for r in rows if r.inferred > 0]
    head = (f"inferred {_fmt(inferred, units)} of {_fmt(total, units)} ({share:.1f} %) in "
            f"{len(with_gaps)} of {len(rows)} section(s)")
    if with_gaps:
        head += ": " + ", ".join(f"{r.section} {_fmt(r.inferred, units)}" for r in with_gaps)
    body = [f"{r.section}: measured {_fmt(r.measured, units)}, inferred "
            f"{_fmt(r.inferred, units)} ({r.inferred_pieces} piece(s))" for r in rows]
    return "\n".join([head, *body])
