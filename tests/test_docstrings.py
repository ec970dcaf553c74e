"""The docstrings are the reference (docs/api.md points to them): every public function and
class of `vbao_mesh` and `vbao_mesh.meshlab` (their `__all__`), and every public method and
property of those classes, has one; a public constant, which cannot, is named in docs/api.md or
docs/pymeshlab.md."""
from __future__ import annotations

import inspect
from pathlib import Path

import pytest

import vbao_mesh
import vbao_mesh.meshlab

PACKAGES = (vbao_mesh, vbao_mesh.meshlab)
PAGES_OF_CONSTANTS = ("api.md", "pymeshlab.md")


def public_names() -> list[tuple[str, object]]:
    """(dotted name, object) of every public function, class, method and property."""
    names = []
    for package in PACKAGES:
        for name in package.__all__:
            thing = getattr(package, name)
            if not (inspect.isclass(thing) or inspect.isfunction(thing)):
                continue  # a constant, which has no docstring of its own: see below
            names.append((f"{package.__name__}.{name}", thing))
            if inspect.isclass(thing):
                names += [(f"{package.__name__}.{name}.{member}", value)
                          for member, value in vars(thing).items()
                          if not member.startswith("_")
                          and (inspect.isfunction(value)
                               or isinstance(value, (property, classmethod, staticmethod)))]
    return names


def docstring(thing: object) -> str:
    if isinstance(thing, (classmethod, staticmethod)):
        thing = thing.__func__
    return (thing.__doc__ if isinstance(thing, property) else inspect.getdoc(thing)) or ""


def test_the_list_holds_the_public_api():
    names = dict(public_names())
    assert {"vbao_mesh.compute", "vbao_mesh.Result.ao_vertex", "vbao_mesh.Result.pmi",
            "vbao_mesh.meshlab.apply", "vbao_mesh.Cameras.around"} <= set(names)


@pytest.mark.parametrize("name, thing", public_names(), ids=[n for n, _ in public_names()])
def test_every_public_name_has_a_docstring(name, thing):
    assert len(docstring(thing).strip()) >= 10, f"{name} has no docstring"


def test_every_public_constant_is_documented_in_the_reference():
    pages = (Path(__file__).resolve().parents[1] / "docs" / page for page in PAGES_OF_CONSTANTS)
    text = "".join(page.read_text(encoding="utf-8") for page in pages)
    constants = [f"{package.__name__}.{name}" for package in PACKAGES for name in package.__all__
                 if not callable(getattr(package, name))]
    assert constants and [name for name in constants if f"`{name}`" not in text] == []
