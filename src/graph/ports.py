"""Port types: the registry of value classes that may travel along graph edges.

The engine knows nothing about geometry. A port type is any class registered here with
a stable name; to be stored in the disk cache it provides

- ``encode(self) -> (meta: dict, arrays: dict[str, ndarray])`` (JSON metadata + arrays),
- ``decode(cls, meta, arrays)`` (classmethod, the inverse),
- optionally ``summary(self) -> str`` for run tables.

``float``, ``int``, ``str`` and ``bool`` are built in as ``Number``, ``Integer``,
``Text`` and ``Flag``; :class:`Files` records the files a writer node produced.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

__all__ = ["Files", "PortCodec", "codec_for", "decode_value", "encode_value", "plain_number",
           "port_type", "type_name"]

T = TypeVar("T", bound=type)


@dataclass(frozen=True)
class PortCodec:
    name: str
    cls: type
    encode: Callable[[Any], tuple[dict[str, Any], dict[str, np.ndarray]]]
    decode: Callable[[Mapping[str, Any], Mapping[str, np.ndarray]], Any]
    summary: Callable[[Any], str]


_BY_NAME: dict[str, PortCodec] = {}
_BY_CLASS: dict[type, PortCodec] = {}


def _register(codec: PortCodec) -> None:
    old = _BY_NAME.get(codec.name)
    if old is not None and old.cls is not codec.cls:
        raise ValueError(f"port type name {codec.name!r} is already used by {old.cls!r}")
    _BY_NAME[codec.name] = codec
    _BY_CLASS[codec.cls] = codec


def port_type(name: str) -> Callable[[T], T]:
    """Class decorator registering a port type under ``name``."""

    def deco(cls: T) -> T:
        summary = getattr(cls, "summary", None) or (lambda v: type(v).__name__)
        _register(PortCodec(name, cls, cls.encode, cls.decode, summary))
        return cls

    return deco


def _scalar(name: str, cls: type) -> None:
    _register(PortCodec(name, cls, lambda v: ({"value": v}, {}),
                        lambda m, a: cls(m["value"]), repr))


_scalar("Number", float)
_scalar("Integer", int)
_scalar("Text", str)
_scalar("Flag", bool)


@port_type("Files")
@dataclass(frozen=True)
class Files:
    """Absolute paths of the files a writer node wrote (the engine checks they persist)."""

    paths: tuple[str, ...]

    def encode(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        return {"paths": list(self.paths)}, {}

    @classmethod
    def decode(cls, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Files:
        return cls(tuple(meta["paths"]))

    def summary(self) -> str:
        return ", ".join(self.paths)


def codec_for(value: Any) -> PortCodec:
    """The codec of ``value``'s class (exact class first, then base classes)."""
    codec = _BY_CLASS.get(type(value))
    if codec is None:
        for cls in type(value).__mro__:
            if cls in _BY_CLASS:
                return _BY_CLASS[cls]
        raise TypeError(f"{type(value).__name__} is not a registered port type")
    return codec


def type_name(cls: type) -> str:
    """The registered name of a port class (its ``__name__`` when unregistered)."""
    codec = _BY_CLASS.get(cls)
    return codec.name if codec else cls.__name__


def encode_value(value: Any) -> tuple[str, dict[str, Any], dict[str, np.ndarray]]:
    codec = codec_for(value)
    meta, arrays = codec.encode(value)
    return codec.name, meta, arrays


def decode_value(name: str, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Any:
    codec = _BY_NAME.get(name)
    if codec is None:
        raise TypeError(f"unknown port type {name!r} in cache entry")
    return codec.decode(meta, arrays)


def plain_number(value: Any) -> str:
    """A number as a person writes it in a summary: whole numbers whole (``3000``, not
    ``3e+03``), others with about four significant digits and no exponent between 0.001
    and 10¹⁵ (``86.19``, ``0.01234``); anything else as ``str``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(value):
        return str(value)
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    size = abs(value)
    if 1e-3 <= size < 1e15:
        decimals = max(0, 3 - math.floor(math.log10(size)))
        return f"{value:.{decimals}f}".rstrip("0").rstrip(".")
    return f"{value:.3g}"


def summarize(value: Any) -> str:
    try:
        return codec_for(value).summary(value)
    except Exception:  # a summary must never fail a run
        return type(value).__name__
