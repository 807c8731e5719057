"""IFC read back for the tests: IfcOpenShell's validator and its geometry iterator."""

from __future__ import annotations

import numpy as np


def validate_ifc(f) -> None:
    """The file passes ``ifcopenshell.validate`` with its EXPRESS rules, no statement."""
    import ifcopenshell.validate

    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(f, logger, express_rules=True)
    assert logger.statements == []


def shown_curves(f) -> dict[int, np.ndarray]:
    """What IfcOpenShell's geometry iterator (curves on) draws: product id → vertices."""
    import ifcopenshell.geom

    st = ifcopenshell.geom.settings()
    st.set("dimensionality", ifcopenshell.ifcopenshell_wrapper.CURVES)
    st.set("use-world-coords", True)
    it = ifcopenshell.geom.iterator(st, f, 1)
    out = {}
    if it.initialize():
        while True:
            sh = it.get()
            out[sh.id] = np.array(sh.geometry.verts).reshape(-1, 3)
            if not it.next():
                break
    return out
