"""Fingerprints of the package's code: a cache key that changes when the code behind a cached
artifact or result changes, not when a comment, a docstring or the layout does.

A module's closure is the module, the packages above it, and every ``rawmpc_lit`` module it
refers to, transitively: by import statements anywhere in it (also inside functions) and by
string constants naming a module or an object in one (``"rawmpc_lit.env.scenarios:Highway"``,
``"rawmpc_lit.agents.loading.build_rawmpc"``: gymnasium entry points, dotted paths). Its
fingerprint hashes the syntax tree of each module of the closure without its string statements
(docstrings), and the versions of the ``LIBRARIES`` that compute with it. It does not see the
config, which the keys hash on their own.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import re
from collections.abc import Iterable, Iterator
from functools import cache
from importlib import metadata
from pathlib import Path

PACKAGE = "rawmpc_lit"
SOURCE_ROOT = Path(__file__).resolve().parents[1]
_DOTTED = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)+(:[A-Za-z_]\w*)?$")

LIBRARIES = ("gymnasium", "highway-env", "lightning", "numpy", "torch")
"""The installed distributions whose code trains, simulates and scores with ours (pinned by
``constraints.txt``): another version may give other weights or routes, so it gives other keys."""


def library_versions() -> dict[str, str]:
    """Each of ``LIBRARIES``' installed version, without its build label (``2.13.0+cpu``:
    ``2.13.0``), so that a CPU and a CUDA build of one torch share their keys."""
    return {name: metadata.version(name).split("+")[0] for name in LIBRARIES}


def module_path(name: str, root: Path = SOURCE_ROOT) -> Path | None:
    """The source file of module ``name`` under ``root`` (a package: its ``__init__.py``)."""
    base = root.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _source(name: str, root: Path) -> Path:
    path = module_path(name, root)
    if path is None:
        raise ModuleNotFoundError(f"no source of {name} under {root}")
    return path


def _longest_module(dotted: str, root: Path) -> str | None:
    """The longest prefix of ``dotted`` (``a.b.c`` or ``a.b:c``) that is a module."""
    parts = dotted.replace(":", ".").split(".")
    for end in range(len(parts), 0, -1):
        name = ".".join(parts[:end])
        if module_path(name, root):
            return name
    return None


def _referenced(tree: ast.AST, package: str) -> Iterator[str]:
    """The dotted names ``tree`` (a module of ``package``, the package it lies in) imports or
    names in a string constant."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = importlib.util.resolve_name("." * node.level + (node.module or ""), package)
            yield base
            yield from (f"{base}.{alias.name}" for alias in node.names)
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and _DOTTED.match(node.value)
        ):
            yield node.value


def _is_string_statement(node: ast.stmt) -> bool:
    return (
        isinstance(node, ast.Expr)
        and isinstance(node.value, ast.Constant)
        and isinstance(node.value.value, str)
    )


def _without_docstrings(tree: ast.Module) -> ast.Module:
    """``tree`` without its string statements: docstrings, and those after an attribute."""
    for node in ast.walk(tree):
        for field in ("body", "orelse", "finalbody"):
            body = getattr(node, field, None)
            if isinstance(body, list) and any(_is_string_statement(s) for s in body):
                kept = [s for s in body if not _is_string_statement(s)]
                setattr(node, field, kept or [ast.Pass()])
    return tree


def closure(modules: Iterable[str], root: Path = SOURCE_ROOT, package: str = PACKAGE) -> list[str]:
    """The sorted names of ``modules`` and of every module of ``package`` they refer to."""
    seen: set[str] = set()
    todo = list(modules)
    while todo:
        dotted = todo.pop()
        name = _longest_module(dotted, root) if dotted.split(".")[0] == package else None
        if name is None or name in seen:
            continue
        seen.add(name)
        path = _source(name, root)
        parts = name.split(".")
        todo.extend(".".join(parts[:end]) for end in range(1, len(parts)))
        parent = name if path.name == "__init__.py" else ".".join(parts[:-1])
        todo.extend(_referenced(ast.parse(path.read_bytes()), parent))
    return sorted(seen)


@cache
def code_fingerprint(
    modules: tuple[str, ...], root: Path = SOURCE_ROOT, package: str = PACKAGE
) -> str:
    """12 hex digits of the code of ``modules``' closure (see the module docstring). Computed once
    per process, at its first use: training and evaluation ask for it before they start, so an
    edit made while they run changes none of their keys. The syntax tree's form is the Python
    version's, so another interpreter version gives other fingerprints."""
    digest = hashlib.sha1(repr(sorted(library_versions().items())).encode())
    for name in closure(modules, root, package):
        tree = _without_docstrings(ast.parse(_source(name, root).read_bytes()))
        digest.update(f"{name}:{ast.dump(tree)}\n".encode())
    return digest.hexdigest()[:12]
