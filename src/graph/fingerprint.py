"""Code fingerprints: which code computed a node's result, as part of its cache key.

A node's fingerprint is a digest of

- the source of the module that declares its ``run`` function and of every *first-party*
  module that module imports, transitively (found by static analysis of ``import``
  statements with :mod:`ast`, relative imports included, also those inside functions);
- the versions of the third-party distributions those modules import (numpy, scipy,
  open3d, …), from :mod:`importlib.metadata`;
- the Python version (``major.minor``).

So editing any helper a node's numbers depend on, or upgrading a library it imports,
changes the node's key and the keys of everything downstream, while nodes that do not
import the edited module keep theirs. The hand-bumped ``version`` of a node stays in the
key as an extra salt.

Rules, chosen to be conservative where it costs little and precise where it matters:

- *First-party* means the ``curveflow`` package and the top-level package of the
  declaring module (a plugin's own package). The engine, ``curveflow.graph``, is not
  followed: it schedules and stores values but computes none of a node's numbers (a
  change to how it stores results bumps the cache format instead).
- ``from P import n`` depends on the submodule ``P.n`` when there is one, else on ``P``
  itself (its ``__init__``, whose own imports are then followed: this is how a name
  re-exported by a package ``__init__`` is traced to the module that defines it).
  Parent packages are not dependencies by themselves: their ``__init__`` only registers
  and re-exports.
- Dynamic imports are followed where they can be seen: a dotted name in a string
  constant that is an importable module (``importlib.import_module("open3d")``,
  ``require("laspy")``, ``requires={"ezdxf": "cad"}``, ``"curveflow.nodes.x.y"``), and a
  module that imports :mod:`pkgutil` depends on every module of each first-party package
  it imports (the plugin-folder pattern ``for m in pkgutil.iter_modules(formats.__path__):
  import_module(...)``).
- Third-party means any other top-level module outside the standard library that the
  closure imports or names as above. Its version is that of the distribution(s) that
  provide it; ``"absent"`` for an imported module that is not installed (so installing
  it later changes the key).
- What cannot be read (a node declared in ``__main__`` of an interactive session with no
  source) gets a random fingerprint for the process: a miss in every new process, never
  a false hit. Dynamic imports (``importlib.import_module`` of a computed name) are not
  seen.

Fingerprints are computed once per process and cached; :func:`clear` forgets them.
"""

from __future__ import annotations

import ast
import functools
import importlib.machinery
import importlib.metadata
import importlib.util
import pkgutil
import re
import secrets
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from curveflow.graph.keys import canonical_json, digest

__all__ = ["ENGINE_PACKAGE", "CodeFingerprint", "clear", "code_fingerprint",
           "module_closure", "spec_fingerprint"]

ENGINE_PACKAGE = "curveflow.graph"
_ROOT = "curveflow"


@dataclass(frozen=True)
class _Module:
    name: str
    is_package: bool
    source_digest: str
    imports: tuple[str, ...]  # absolute dotted names of the modules imported
    names: tuple[str, ...]  # dotted names quoted in the source (dynamic import candidates)
    scans_packages: bool  # imports pkgutil: may import every module of a package


@dataclass(frozen=True)
class CodeFingerprint:
    """The fingerprint of one module's closure: ``modules`` maps each first-party module
    to its source digest, ``libraries`` each third-party distribution to its version."""

    digest: str
    modules: dict[str, str]
    libraries: dict[str, str]


@functools.cache
def _find(name: str) -> importlib.machinery.ModuleSpec | None:
    """The spec of module ``name`` without importing it (or its parents)."""
    mod = sys.modules.get(name)
    spec = getattr(mod, "__spec__", None) if mod is not None else None
    if spec is not None:
        return spec
    parent, _, _ = name.rpartition(".")
    if not parent:
        try:
            return importlib.util.find_spec(name)
        except (ImportError, ValueError):
            return None
    pspec = _find(parent)
    locations = pspec.submodule_search_locations if pspec is not None else None
    if not locations:
        return None
    try:
        return importlib.machinery.PathFinder.find_spec(name, list(locations))
    except (ImportError, ValueError):
        return None


def _source(spec: importlib.machinery.ModuleSpec) -> bytes | None:
    origin = spec.origin
    if not origin or not spec.has_location:
        return None
    try:
        with open(origin, "rb") as fh:
            return fh.read()
    except OSError:
        return None


def _is_module(name: str) -> bool:
    return _find(name) is not None


_STRING_NAME = re.compile(r"""["']([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)["']""")
_BLOCKS = ("body", "orelse", "finalbody", "handlers", "cases")


def _statements(tree: ast.Module) -> Iterator[ast.AST]:
    """Every statement, nested ones included (imports are statements: no need to walk
    expressions)."""
    stack: list[ast.AST] = list(tree.body)
    while stack:
        node = stack.pop()
        yield node
        for block in _BLOCKS:
            sub = getattr(node, block, None)
            if isinstance(sub, list):
                stack.extend(sub)


def _scan(source: bytes, name: str, is_package: bool) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The modules a module imports, and the dotted names quoted in its source
    (candidates for dynamic imports)."""
    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError):
        tree = ast.Module(body=[], type_ignores=[])
    package = name if is_package else name.rpartition(".")[0]
    found: list[str] = []
    for node in _statements(tree):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(package, node.level, node.module)
            if not base:
                continue
            # only first-party names need resolving to a submodule (libraries count by
            # their top-level name; resolving theirs would stat their folders for nothing)
            ours = base.partition(".")[0] in (_ROOT, name.partition(".")[0])
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.append(sub if ours and alias.name != "*" and _is_module(sub) else base)
    names = set(_STRING_NAME.findall(source.decode("utf-8", "replace")))
    return tuple(dict.fromkeys(found)), tuple(sorted(names))


def _absolute(package: str, level: int, module: str | None) -> str:
    """The absolute name of ``from <level dots><module> import``, seen from ``package``."""
    if not level:
        return module or ""
    parts = package.split(".")
    parts = parts[: len(parts) - level + 1]
    return ".".join(p for p in [*parts, module or ""] if p)


@functools.cache
def _module(name: str) -> _Module | None:
    spec = _find(name)
    if spec is None:
        return None
    source = _source(spec)
    if source is None:
        return None
    is_package = spec.submodule_search_locations is not None
    imports, names = _scan(source, name, is_package)
    return _Module(name, is_package, digest(source), imports, names, "pkgutil" in imports)


def _first_party(name: str, roots: frozenset[str]) -> bool:
    top = name.partition(".")[0]
    engine = name == ENGINE_PACKAGE or name.startswith(ENGINE_PACKAGE + ".")
    return top in roots and not engine


@functools.cache
def _distributions() -> dict[str, list[importlib.metadata.Distribution]]:
    """Top-level module → distributions, from the ``top_level.txt`` files (fast: no
    metadata is parsed here)."""
    out: dict[str, list[importlib.metadata.Distribution]] = {}
    for dist in importlib.metadata.distributions():
        for top in (dist.read_text("top_level.txt") or "").split():
            out.setdefault(top, []).append(dist)
    return out


def _name_version(dist: importlib.metadata.Distribution) -> tuple[str, str]:
    """(name, version) of a distribution, from its ``name-version.dist-info`` folder when
    it has one (reading the metadata file is ten times slower)."""
    folder = str(getattr(getattr(dist, "_path", None), "name", ""))
    stem = folder.removesuffix(".dist-info")
    if stem != folder and stem.count("-") == 1:
        name, version = stem.split("-")
        return name.lower().replace("_", "-"), version
    return dist.metadata["Name"], dist.version


@functools.cache
def _records() -> tuple[tuple[importlib.metadata.Distribution, tuple[str, ...], str | None], ...]:
    """Every distribution, the top-level modules it declares (``top_level.txt``) and the
    text of its ``RECORD`` (None when it has none)."""
    return tuple((d, tuple((d.read_text("top_level.txt") or "").split()), d.read_text("RECORD"))
                 for d in importlib.metadata.distributions())


@functools.cache
def _owners(top: str) -> tuple[str, ...]:
    """The names of the distributions that provide top-level module ``top``, for one
    without ``top_level.txt`` (e.g. the namespace package ``mpl_toolkits``).

    The answer of :func:`importlib.metadata.packages_distributions`: a distribution
    provides the modules its ``top_level.txt`` declares or, without one, the first path
    part of each ``.py`` file it installs (``top/...py``, ``top.py``). Found by one search
    of each ``RECORD``'s text instead of a path object for every file of every
    distribution (0.7 s for ~13,500 files here); a distribution without a plain
    ``RECORD`` (``installed-files.txt``, quoted paths) is read file by file, as there."""
    py_file = re.compile(rf"^{re.escape(top)}(?:/[^,\n]*)?\.py,", re.MULTILINE)
    names: list[str] = []
    for dist, declared, record in _records():
        if declared:
            owns = top in declared
        elif record is not None and '"' not in record:
            owns = py_file.search(record) is not None
        else:
            owns = top in {f.parts[0] if len(f.parts) > 1 else f.with_suffix("").name
                           for f in dist.files or () if f.suffix == ".py"}
        if owns:
            names.append(dist.metadata["Name"])
    return tuple(names)


@functools.cache
def _library_versions(top: str) -> tuple[tuple[str, str], ...]:
    fast = _distributions().get(top)
    if not fast:
        try:  # most distributions are named after their module
            fast = [importlib.metadata.distribution(top)]
        except importlib.metadata.PackageNotFoundError:
            fast = []
    if fast:
        return tuple(sorted({_name_version(d) for d in fast}))
    names = sorted(set(_owners(top)))
    if not names:
        return ((top, "absent" if _find(top) is None else "unversioned"),)
    out = []
    for dist in names:
        try:
            out.append((dist, importlib.metadata.version(dist)))
        except importlib.metadata.PackageNotFoundError:
            out.append((dist, "absent"))
    return tuple(out)


def _submodules(package: str) -> list[str]:
    """The modules directly inside ``package`` (none when it is a plain module)."""
    spec = _find(package)
    locations = spec.submodule_search_locations if spec is not None else None
    return [f"{package}.{m.name}" for m in pkgutil.iter_modules(list(locations or []))]


def module_closure(name: str, roots: Iterable[str] = ()) -> tuple[dict[str, str], set[str]]:
    """The first-party modules reachable from module ``name`` (name → source digest) and
    the top-level third-party modules they import. ``roots``: first-party top-level
    packages besides ``curveflow`` and ``name``'s own."""
    first = frozenset({_ROOT, name.partition(".")[0], *roots})
    modules: dict[str, str] = {}
    third: set[str] = set()
    stack = [name]
    while stack:
        current = stack.pop()
        if current in modules:
            continue
        info = _module(current)
        if info is None:
            modules[current] = "unreadable"
            continue
        modules[current] = info.source_digest
        for imp in info.imports:
            if _first_party(imp, first):
                stack.append(imp)
                if info.scans_packages:  # pkgutil.iter_modules(imp.__path__) + import
                    stack += _submodules(imp)
            elif _third_party(imp, first):
                third.add(imp.partition(".")[0])
        for quoted in info.names:
            if _first_party(quoted, first):
                if quoted.count(".") and _find(quoted) is not None:
                    stack.append(quoted)
            elif _third_party(quoted, first) and _find(quoted.partition(".")[0]) is not None:
                third.add(quoted.partition(".")[0])
    return modules, third


def _third_party(name: str, first: frozenset[str]) -> bool:
    top = name.partition(".")[0]
    return top not in first and top not in sys.stdlib_module_names and top not in (
        "__future__", "__main__")


@functools.cache
def code_fingerprint(module_name: str) -> CodeFingerprint:
    """The fingerprint of the code reachable from ``module_name`` (see the module
    docstring); random for the process when the module's source cannot be read."""
    modules, third = module_closure(module_name)
    if modules.get(module_name, "unreadable") == "unreadable":
        token = secrets.token_hex(16)
        return CodeFingerprint(digest("unreadable", module_name, token), {}, {})
    libraries = dict(sorted(v for top in third for v in _library_versions(top)))
    doc = {"modules": modules, "libraries": libraries,
           "python": f"{sys.version_info.major}.{sys.version_info.minor}"}
    return CodeFingerprint(digest("code", canonical_json(doc)), modules, libraries)


def spec_fingerprint(spec: object) -> str:
    """The code fingerprint of a node spec: of the module declaring its ``run``."""
    run = getattr(spec, "expander", None) or getattr(spec, "run", None)  # the author's code
    module = getattr(run, "__module__", None) or "__main__"
    return code_fingerprint(module).digest


def clear() -> None:
    """Forget every fingerprint (as a new process would)."""
    _module.cache_clear()
    code_fingerprint.cache_clear()
    _library_versions.cache_clear()
    _distributions.cache_clear()
    _records.cache_clear()
    _owners.cache_clear()
    _find.cache_clear()
