"""Packages that load their modules on first use, with imports every tool can see.

A package's ``__init__.py`` names what it offers in one ``if TYPE_CHECKING:``
block of relative imports (``from . import solvers``, ``from .solvers import
solve``) and its ``__all__``; :func:`attach` reads that block and hands it to
``lazy_loader``, so nothing is imported until first use. Because the imports
are real statements of the package, mypy, IDEs and the import graph
(grimp, import-linter: ``tests/test_architecture.py``) see every edge from the
package to its modules, which a separate ``.pyi`` stub hides from the graph.
"""

from __future__ import annotations

import ast
from collections.abc import Callable
from pathlib import Path
from typing import Any

import lazy_loader

__all__ = ["attach", "lazy_imports"]


def lazy_imports(init_file: str | Path) -> tuple[set[str], dict[str, list[str]]]:
    """Submodules and ``{submodule: names}`` of the ``if TYPE_CHECKING:`` block of `init_file`."""
    tree = ast.parse(Path(init_file).read_text(encoding="utf-8"))
    submodules: set[str] = set()
    attrs: dict[str, list[str]] = {}
    for node in tree.body:
        if not (
            isinstance(node, ast.If)
            and isinstance(node.test, ast.Name)
            and node.test.id == "TYPE_CHECKING"
        ):
            continue
        for stmt in node.body:
            if not (isinstance(stmt, ast.ImportFrom) and stmt.level == 1):
                raise ValueError(
                    f"{init_file}: the `if TYPE_CHECKING:` block of a lazy package holds "
                    "only imports of its own modules (`from . import x`, `from .x import y`)."
                )
            names = [alias.name for alias in stmt.names]
            if stmt.module is None:
                submodules.update(names)
            else:
                attrs.setdefault(stmt.module, []).extend(names)
    return submodules, attrs


def attach(package: str, init_file: str) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` of `package` loading the names of its block on first use."""
    submodules, attrs = lazy_imports(init_file)
    getattr_, dir_, _ = lazy_loader.attach(package, submodules, attrs)
    return getattr_, dir_
