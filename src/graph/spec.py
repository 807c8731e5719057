"""Node specifications: one declaration per node type.

A node type has a dotted name, a version, typed input and output ports, a frozen
pydantic params model and a pure ``run(params, **inputs) -> {port: value}`` body::

    class ScaleParams(Params):
        factor: float = Field(1.0, gt=0, description="Scale factor.")

    @node("transform.scale", version="1",
          inputs={"points": Input(Points)}, outputs={"points": Output(Points)})
    def scale(params: ScaleParams, points: Points) -> dict[str, Any]:
        "Scale a cloud about the origin."
        return {"points": points.with_xyz(points.xyz * params.factor)}

The params model is taken from the annotation of ``run``'s first argument. File paths in
params are declared with :data:`InputPath` (files the node reads: the engine
fingerprints their content into the cache key) or :data:`OutputPath` (files it writes:
the engine records them and re-runs the node when they are deleted or changed).
Relative paths are resolved by the engine against the graph file's folder before
``run`` sees them.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import re
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError

__all__ = ["Input", "InputPath", "NodeSpec", "Output", "OutputPath", "Params", "first_sentence",
           "node", "plain_text"]


class Params(BaseModel):
    """Base of every params model: unknown fields rejected, immutable once validated, and
    ``true``/``false`` refused where a number is expected (pydantic would read them as
    1 and 0)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="before")
    @classmethod
    def _no_flag_for_a_number(cls, value: Any, info: ValidationInfo) -> Any:
        if isinstance(value, bool) and info.field_name is not None \
                and _numbers_only(cls.model_fields[info.field_name].annotation):
            raise PydanticCustomError("bool_for_number", "must be a number, not a flag")
        return value


@functools.cache
def _numbers_only(annotation: Any) -> bool:
    """Does ``annotation`` take numbers (int, float) but no flags?"""
    args = typing.get_args(annotation) if typing.get_origin(annotation) in (
        typing.Union, types.UnionType, Annotated) else (annotation,)
    if typing.get_origin(annotation) is Annotated:
        args = args[:1]
    flat = [a for arg in args for a in (typing.get_args(arg) if typing.get_origin(arg) in (
        typing.Union, types.UnionType) else (arg,))]
    return bool(flat) and bool not in flat and any(a in (int, float) for a in flat)


@dataclass(frozen=True)
class PathRole:
    """Annotation marker of a path param: ``"read"`` or ``"write"``."""

    role: str


InputPath = Annotated[str, PathRole("read")]
OutputPath = Annotated[str, PathRole("write")]


@dataclass(frozen=True)
class Input:
    """An input port accepting values of ``types``.

    optional : the node runs without it (``run`` gets ``None``).
    many : the port takes a whole list at once; otherwise a list arriving here makes the
        engine map the node over the list's items.
    """

    types: type | tuple[type, ...]
    doc: str = ""
    optional: bool = False
    many: bool = False

    @property
    def classes(self) -> tuple[type, ...]:
        return self.types if isinstance(self.types, tuple) else (self.types,)


@dataclass(frozen=True)
class Output:
    """An output port producing values of ``type`` (a list of them when ``many``)."""

    type: type
    doc: str = ""
    many: bool = False


@dataclass(frozen=True)
class NodeSpec:
    """Everything the engine knows about a node type."""

    type_name: str
    version: str
    inputs: Mapping[str, Input]
    outputs: Mapping[str, Output]
    params: type[Params]
    run: Callable[..., Mapping[str, Any]]
    doc: str
    requires: Mapping[str, str] = field(default_factory=dict)
    expander: Callable[..., Any] | None = None  # see curveflow.graph.expansion

    @property
    def summary(self) -> str:
        """The docstring's first sentence, whole, as plain text."""
        return first_sentence(self.doc)

    def path_params(self, role: str) -> list[str]:
        """Names of params annotated as paths with ``role`` ("read" or "write")."""
        return list(_path_params(self.params, role))

    def describe(self) -> dict[str, Any]:
        """JSON-able description: ports, params (with defaults, bounds, docs), which params
        are file paths (``paths``: read / write), docstring."""
        from curveflow.graph.ports import type_name

        def port_types(classes: tuple[type, ...]) -> list[str]:
            return [type_name(c) for c in classes]

        return {
            "type": self.type_name,
            "version": self.version,
            "summary": self.summary,
            "doc": self.doc,
            "inputs": {n: {"types": port_types(p.classes), "optional": p.optional,
                           "many": p.many, "doc": p.doc} for n, p in self.inputs.items()},
            "outputs": {n: {"type": type_name(p.type), "many": p.many, "doc": p.doc}
                        for n, p in self.outputs.items()},
            "params": self.params.model_json_schema(),
            "paths": {"read": self.path_params("read"), "write": self.path_params("write")},
            "requires": dict(self.requires),
        }


_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`(?:([^`<]*?)\s*<[^`>]*>|~?([^`]*))`")
_LITERAL = re.compile(r"``(.+?)``")
_EMPHASIS = re.compile(r"(?<![\w*])\*{1,2}([^*\s][^*]*?)\*{1,2}(?![\w*])")
_LINK = re.compile(r"`([^`<]+?)\s*(?:<[^`>]*>)?`_{1,2}")
_ABBREVIATIONS = {"e.g", "i.e", "cf", "etc", "vs", "approx", "fig", "eq", "no", "al", "resp"}


def _role(m: re.Match[str]) -> str:
    if m.group(1) is not None:
        return m.group(1)
    target = m.group(2)
    return target.rsplit(".", 1)[-1] if m.group(0).split("`", 1)[1].startswith("~") else target


def plain_text(doc: str) -> str:
    """``doc`` without reStructuredText/Sphinx markup: ``:func:`~a.b.f``` → ``f``,
    ``:class:`a.B``` → ``a.B``, ````x```` → ``x``, ``*x*`` → ``x``, ```x <url>`_`` → ``x``."""
    text = _ROLE.sub(_role, doc)
    text = _LINK.sub(r"\1", text)
    text = _LITERAL.sub(r"\1", text)
    return _EMPHASIS.sub(r"\1", text)


def first_sentence(doc: str) -> str:
    """The first sentence of ``doc``'s first paragraph, whole, on one line and without
    markup (the whole paragraph when it has no sentence end). Abbreviations such as
    "e.g." do not end a sentence."""
    paragraph = " ".join(plain_text(doc).strip().split("\n\n", 1)[0].split())
    for m in re.finditer(r"[.!?](?=\s+[^a-z\s]|$)", paragraph):
        word = re.search(r"([\w.]+)$", paragraph[: m.start()])
        if word is None or word.group(1).lower() not in _ABBREVIATIONS:
            return paragraph[: m.end()]
    return paragraph


@functools.cache
def _path_params(model: type[Params], role: str) -> tuple[str, ...]:
    return tuple(name for name, info in model.model_fields.items()
                 if role in _path_roles(info.annotation, info.metadata))


def _path_roles(annotation: Any, metadata: list[Any]) -> set[str]:
    """Path roles declared on a field, also inside ``OutputPath | None`` or lists."""
    roles = {m.role for m in metadata if isinstance(m, PathRole)}
    if typing.get_origin(annotation) is Annotated:
        roles |= {m.role for m in annotation.__metadata__ if isinstance(m, PathRole)}
    for arg in typing.get_args(annotation):
        if arg is not annotation:
            roles |= _path_roles(arg, [])
    return roles


def _params_model(fn: Callable[..., Any]) -> type[Params]:
    first = next(iter(inspect.signature(fn).parameters), None)
    hints = typing.get_type_hints(fn, include_extras=True)
    model = hints.get(first) if first else None
    if not (isinstance(model, type) and issubclass(model, Params)):
        raise TypeError(f"{fn.__qualname__}: first argument must be annotated with a Params model")
    return model


def node(
    type_name: str,
    *,
    version: str,
    inputs: Mapping[str, Input] | None = None,
    outputs: Mapping[str, Output],
    requires: Mapping[str, str] | None = None,
    params: type[Params] | None = None,
    registry: Any = None,
    expands: bool = False,
) -> Callable[[Callable[..., Mapping[str, Any]]], NodeSpec]:
    """Declare a node type and register it (in the default registry unless given one).

    params : the params model; by default the annotation of ``run``'s first argument.
    requires : importable module → pip extra, e.g. ``{"ezdxf": "cad"}``; a graph using the
        node fails validation with an install hint when the module is missing.
    expands : the body returns a :class:`~curveflow.graph.expansion.Expansion` (a graph
        fragment chosen at run time) that the scheduler runs as nodes of the graph;
        called directly, the node runs its fragment in memory.
    """

    def deco(fn: Callable[..., Any]) -> NodeSpec:
        spec = NodeSpec(
            type_name=type_name,
            version=str(version),
            inputs=dict(inputs or {}),
            outputs=dict(outputs),
            params=params or _params_model(fn),
            run=fn,
            doc=inspect.cleandoc(fn.__doc__ or ""),
            requires=dict(requires or {}),
            expander=fn if expands else None,
        )
        from curveflow.graph.registry import REGISTRY

        if expands:
            from curveflow.graph.expansion import run_direct

            spec = dataclasses.replace(spec, run=run_direct(spec, registry or REGISTRY))
        (registry or REGISTRY).register(spec)
        return spec

    return deco
