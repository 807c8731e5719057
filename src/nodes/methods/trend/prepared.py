"""What Trend prepares from a cloud independently of the radius — its KD-trees and its
resolution — kept for the next call on the same cloud.

Editing the radius on the canvas re-runs Trend on the very same cloud; building the
working cloud's and the refinement cloud's KD-trees and estimating the resolution again
would repeat identical work on every edit. Entries are keyed by the cloud's content
(a BLAKE2b digest of its bytes, shape and dtype: a changed cloud never hits) and by
whatever else the value depends on; the last ``_KEEP`` entries are kept, least
recently used dropped first. A hit returns the very object built before (a KD-tree is
only ever queried, which is safe from several threads).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from hashlib import blake2b
from typing import Any, TypeVar

import numpy as np

__all__ = ["prepared"]

T = TypeVar("T")
_KEEP = 8
_MEMO: OrderedDict[tuple[Hashable, ...], Any] = OrderedDict()
_LOCK = threading.Lock()


def prepared(kind: str, x: np.ndarray, make: Callable[[], T], *extra: Hashable) -> T:
    """``make()``, or the value it returned before for ``kind``, the same content of
    ``x`` and the same ``extra`` key parts."""
    data = np.ascontiguousarray(x)
    key = (kind, blake2b(data, digest_size=16).digest(), data.shape, data.dtype.str, *extra)
    with _LOCK:
        if key in _MEMO:
            _MEMO.move_to_end(key)
            return _MEMO[key]
    value = make()
    with _LOCK:
        _MEMO[key] = value
        while len(_MEMO) > _KEEP:
            _MEMO.popitem(last=False)
    return value
