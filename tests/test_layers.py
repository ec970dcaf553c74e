"""Imports go one way, down (docs/developing.md):

    files, shipped, settings, signals  <-  engine  <-  applications  <-  meshlab, pictures, cluster
        <-  vbao_mesh (the package: its public names, the filter registered)  <-  cli  <-  __main__

A module may import its own package and any layer below its own; never a layer above it nor a
sibling package of its own layer. Every import counts, at the top of a module or inside a
function, read from the source with ast (nothing is imported to check it)."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

import vbao_mesh

PACKAGE = Path(vbao_mesh.__file__).parent
LAYERS = {"files": 0, "shipped": 0, "settings": 0, "signals": 0, "engine": 1, "applications": 2,
          "meshlab": 3, "pictures": 3, "cluster": 3, "": 4, "cli": 5, "__main__": 6}


def module_name(path: Path) -> str:
    """vbao_mesh/engine/api.py -> vbao_mesh.engine.api; a package's __init__ is the package."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def part_of(module: str) -> str:
    """The layer's key of a vbao_mesh module: its first name below vbao_mesh ('' for the
    package itself)."""
    names = module.split(".")
    return names[1] if len(names) > 1 else ""


def imported_modules(source: str, module: str, is_package: bool) -> set[str]:
    """Every vbao_mesh module that `source` (the text of `module`) imports, relative imports
    resolved; `from X import name` counts X.name where that is a module of the package, and X
    where a name is not a module."""
    package = module if is_package else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for alias in node.names:
                found.add(f"{target}.{alias.name}" if f"{target}.{alias.name}" in MODULES
                          else target)
    return {name for name in found if name == "vbao_mesh" or name.startswith("vbao_mesh.")}


def wrong_way(module: str, imported: set[str]) -> list[str]:
    """The imports of `module` that go up a layer or sideways to a sibling package."""
    own = part_of(module)
    return sorted(name for name in imported
                  if part_of(name) != own and LAYERS[part_of(name)] >= LAYERS[own])


SOURCES = {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}
MODULES = set(SOURCES)


def test_every_module_of_the_package_has_a_layer():
    assert {part_of(module) for module in MODULES} <= set(LAYERS)
    assert {"vbao_mesh.engine.api", "vbao_mesh.cli.main", "vbao_mesh.files"} <= MODULES


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_go_down_the_layers(module):
    path = SOURCES[module]
    imported = imported_modules(path.read_text(), module, path.name == "__init__.py")
    assert wrong_way(module, imported) == [], f"{module} imports up or sideways"


@pytest.mark.parametrize("source, module, wrong", [
    ("from ..applications.views import best_views", "vbao_mesh.engine.api",
     ["vbao_mesh.applications.views"]),
    ("def f():\n    from ..cluster import views", "vbao_mesh.engine.api",
     ["vbao_mesh.cluster.views"]),
    ("import vbao_mesh.meshlab.filter", "vbao_mesh.applications.clean",
     ["vbao_mesh.meshlab.filter"]),
    ("from ..pictures import render", "vbao_mesh.meshlab.mlx",
     ["vbao_mesh.pictures.render"]),
    ("from .. import __version__", "vbao_mesh.engine.bench", ["vbao_mesh"]),
    ("from .. import __version__, meshlab", "vbao_mesh.cli.main", []),
    ("from .. import meshlab", "vbao_mesh.pictures.render", ["vbao_mesh.meshlab"]),
    ("from ..engine.api import compute\nfrom .filter import apply", "vbao_mesh.meshlab.clean", []),
])
def test_the_check_finds_an_import_that_goes_up_even_inside_a_function(source, module, wrong):
    assert wrong_way(module, imported_modules(source, module, False)) == wrong


def circles(imports: dict[str, set[str]]) -> list[list[str]]:
    """Every loop of modules that import each other, as the modules in it from the least by
    name round to it again; `imports` maps a module to those it imports."""
    found = set()

    def walk(path: list[str]) -> None:
        for name in sorted(imports.get(path[-1], ())):
            if name == path[0]:
                found.add(tuple(path))
            elif name not in path and name > path[0]:
                walk(path + [name])
    for module in sorted(imports):
        walk([module])
    return [list(loop) + [loop[0]] for loop in sorted(found)]


def engine_imports() -> dict[str, set[str]]:
    """The engine's modules and the engine modules each imports, inside functions too."""
    engine = {module: path for module, path in SOURCES.items() if part_of(module) == "engine"}
    return {module: {name for name in imported_modules(path.read_text(), module,
                                                         path.name == "__init__.py")
                     if name in engine and name != module}
            for module, path in engine.items()}


def test_the_engine_has_no_circle_of_imports():
    """No engine module imports, even inside a function, one that imports it back: the device
    probe sits above the kernels' runtime and runs the self-test in a child process."""
    assert circles(engine_imports()) == []


def test_the_circle_check_finds_a_loop_through_an_import_inside_a_function():
    planted = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    assert circles(planted) == [["a", "b", "c", "a"], ["e", "e"]]
    source = "def f():\n    from .selftest import self_test_failures\n"
    imports = engine_imports()
    imports["vbao_mesh.engine.opencl"] = imported_modules(source, "vbao_mesh.engine.opencl",
                                                          False)
    assert circles(imports) != []
