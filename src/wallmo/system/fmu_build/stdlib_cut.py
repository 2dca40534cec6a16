"""The part of a CPython standard library that a bundle imports: the closure of its imports.

Starting from the bundle's own sources, every import statement (at any depth: in functions,
on every platform's branch) is followed into the standard library's modules and from there
on, as far as the library has them.  Only the imports in an ``if __name__ == "__main__":``
block, and in a private top-level function (``_test``) that only that block calls, are not
followed: no import of the module runs them (heapq's and pickle's doctest there would pull in
unittest, asyncio and pydoc).  Every other import counts, called or not, which over-approximates
a run (bytes, never a missing module).  Optional imports (in a ``try`` that catches
ImportError) count too: the library runs without them, but maybe slowly (uuid without
``_uuid`` runs ``ipconfig /all`` for every uuid1(), which pythonfmu calls in every
instantiation); a caller that knows a module is not needed leaves it out of what ``find``
knows.  Imports by a computed name are invisible here: what CPython itself imports that way
(the codecs of ``encodings``) the caller adds as roots.
"""
from __future__ import annotations

import ast
from typing import Callable, Iterable, Iterator, NamedTuple


class Module(NamedTuple):
    """One module: its source (None for an extension module or one without source) and
    whether it is a package."""
    source: bytes | None
    package: bool


#: What the caller's library has: a module's dotted name -> Module, None if it has no such module.
Finder = Callable[[str], "Module | None"]


def _is_main_block(node: ast.AST) -> bool:
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Compare) and isinstance(test.left, ast.Name) and test.left.id == "__name__"
            and len(test.comparators) == 1 and isinstance(test.comparators[0], ast.Constant)
            and test.comparators[0].value == "__main__")


def _main_only_functions(tree: ast.Module) -> set[str]:
    """Private top-level functions that the module's ``__main__`` block names and nothing else does."""
    main = [node for node in tree.body if _is_main_block(node)]
    in_main = {n.id for block in main for n in ast.walk(block) if isinstance(n, ast.Name)}
    private = {node.name for node in tree.body if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
               and node.name.startswith("_") and node.name in in_main}
    elsewhere = {n.id for node in tree.body if not _is_main_block(node)
                 for n in ast.walk(node) if isinstance(n, ast.Name)}
    return private - elsewhere


def imports_of(source: bytes, where: str = "<module>") -> Iterator[tuple[int, str, tuple[str, ...]]]:
    """(level, name, fromlist) of every import in ``source`` that is followed (level 0:
    absolute), but for those that only the ``__main__`` block runs."""
    tree = ast.parse(source, filename=where)
    skipped = _main_only_functions(tree)

    def walk(node: ast.AST) -> Iterator[tuple[int, str, tuple[str, ...]]]:
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield 0, alias.name, ()
        elif isinstance(node, ast.ImportFrom):
            yield node.level, node.module or "", tuple(a.name for a in node.names)
        children = node.orelse if _is_main_block(node) else ast.iter_child_nodes(node)
        for child in children:
            yield from walk(child)

    for node in tree.body:
        if not (isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name in skipped):
            yield from walk(node)


def _absolute(level: int, name: str, importer: str, is_package: bool) -> str | None:
    """The absolute name of ``name`` imported at ``level`` by module ``importer`` ("" for
    the top level itself, None if it reaches outside)."""
    if level == 0:
        return name
    parts = importer.split(".") if is_package else importer.split(".")[:-1]
    if level - 1 > len(parts):
        return None
    base = parts[:len(parts) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def imported_modules(roots: Iterable[tuple[str, Module]], find: Finder) -> set[str]:
    """The dotted names of the library's modules (as ``find`` knows them) that the ``roots``
    (the bundle's modules: name and Module) import, directly or through each other: each with
    its parent packages, and a ``from package import name`` taking the submodule ``name``."""
    found: set[str] = set()
    todo = list(roots)

    def add(name: str) -> None:
        parts = name.split(".")
        for i in range(1, len(parts) + 1):
            dotted = ".".join(parts[:i])
            if dotted in found:
                continue
            module = find(dotted)
            if module is None:
                return
            found.add(dotted)
            todo.append((dotted, module))

    while todo:
        importer, module = todo.pop()
        if module.source is None:
            continue
        for level, name, fromlist in imports_of(module.source, importer):
            target = _absolute(level, name, importer, module.package)
            if target is None:
                continue
            if target:
                add(target)
            for item in fromlist:
                if item != "*":
                    add(f"{target}.{item}" if target else item)
    return found
