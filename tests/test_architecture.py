"""The architecture, checked: import-linter contracts, no import circles, module size.

The import-linter contracts in ``pyproject.toml`` are the layers of
``docs/architecture.md``; ``make test`` runs ``lint-imports`` and this module
runs the same contracts from pytest, so a test run alone also fails on a
layer violation. It also checks what the contracts do not: no import circle
between any two modules (not only between sibling packages), and no module
over 900 lines except the compiled kernels.
"""

from __future__ import annotations

from pathlib import Path

import grimp
import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "lumiform"
PYPROJECT = SRC.parents[1] / "pyproject.toml"

#: Compiled numba kernels may be longer: splitting a kernel splits one loop nest.
KERNELS = {"photometric/_kernels.py", "structured/_kernels.py"}
MAX_LINES = 900


@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    return grimp.build_graph("lumiform", include_external_packages=False, cache_dir=None)


def _cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[list[str]] = []
    counter = 0
    for root in sorted(graph.modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append(
                        (child, iter(sorted(graph.find_modules_directly_imported_by(child))))
                    )
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def test_no_import_circles(graph):
    cycles = _cycles(graph)
    assert not cycles, f"import circles: {cycles}"


def test_cycle_finder_finds_a_planted_circle():
    # the checker itself: a graph with a -> b -> c -> a and d -> a has one circle of three
    g = grimp.ImportGraph()
    for name in ("pkg", "pkg.a", "pkg.b", "pkg.c", "pkg.d"):
        g.add_module(name)
    for importer, imported in (("pkg.a", "pkg.b"), ("pkg.b", "pkg.c"), ("pkg.c", "pkg.a")):
        g.add_import(importer=importer, imported=imported)
    g.add_import(importer="pkg.d", imported="pkg.a")
    assert _cycles(g) == [["pkg.a", "pkg.b", "pkg.c"]]


def test_import_contracts_hold(monkeypatch):
    from importlinter.cli import lint_imports

    monkeypatch.setattr("sys.path", list(__import__("sys").path))  # lint_imports prepends cwd
    status = lint_imports(config_filename=str(PYPROJECT), no_cache=True, no_logo=True)
    assert status == 0, "an import-linter contract is broken: run `lint-imports` for the report"


def test_no_algorithm_touches_files_devices_or_the_command_line(graph):
    # STYLE.md rule 1: method packages, integrate and measure import no io, acquire or cli
    pure = ("photometric", "colorring", "structured", "integrate", "measure", "inspect")
    forbidden = ("io", "acquire", "cli", "store", "report", "pipeline")
    for low in pure:
        for high in forbidden:
            chains = graph.find_shortest_chains(
                importer=f"lumiform.{low}", imported=f"lumiform.{high}", as_packages=True
            )
            assert not chains, f"lumiform.{low} reaches lumiform.{high}: {sorted(chains)[0]}"


def test_modules_stay_small():
    long = {}
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC).as_posix()
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > MAX_LINES and rel not in KERNELS:
            long[rel] = n
    assert not long, f"modules over {MAX_LINES} lines (split them by concept): {long}"


def _lazy_packages() -> dict[str, set[str]]:
    """Each lazy package and the modules its ``if TYPE_CHECKING:`` block names."""
    from lumiform._lazy import lazy_imports

    found = {}
    for init in sorted(SRC.glob("**/__init__.py")):
        submodules, attrs = lazy_imports(init)
        if submodules or attrs:
            package = ".".join(("lumiform", *init.parent.relative_to(SRC).parts))
            found[package] = {f"{package}.{name}" for name in submodules | set(attrs)}
    return found


def test_no_stub_hides_imports_from_the_graph():
    # grimp (and so import-linter) reads .py files only: imports in a .pyi stub are
    # edges the contracts never see
    stubs = sorted(p.relative_to(SRC).as_posix() for p in SRC.rglob("*.pyi"))
    assert not stubs, f"stubs hide imports from the import graph: {stubs}"


def test_the_graph_sees_every_lazy_import(graph):
    # a package that loads its modules on first use still shows every edge to them:
    # without these edges the layer, independence and circle checks would pass
    # over every chain through a package's __init__
    lazy = _lazy_packages()
    assert len(lazy) >= 10, f"expected the lazy packages, found {sorted(lazy)}"
    missing = {
        package: sorted(modules - graph.find_modules_directly_imported_by(package))
        for package, modules in lazy.items()
    }
    missing = {k: v for k, v in missing.items() if v}
    assert not missing, f"imports the graph does not see: {missing}"


def test_lazy_names_are_the_packages_all():
    import importlib

    from lumiform._lazy import lazy_imports

    for package in _lazy_packages():
        module = importlib.import_module(package)
        init = Path(module.__file__)
        submodules, attrs = lazy_imports(init)
        names = submodules | {name for group in attrs.values() for name in group}
        assert names == set(module.__all__), f"{package}: {sorted(names ^ set(module.__all__))}"


def test_lazy_block_refuses_other_statements(tmp_path):
    from lumiform._lazy import lazy_imports

    init = tmp_path / "__init__.py"
    init.write_text("if TYPE_CHECKING:\n    import numpy\n", encoding="utf-8")
    with pytest.raises(ValueError, match="only imports of its own modules"):
        lazy_imports(init)
