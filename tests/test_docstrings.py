"""The docstrings are the reference (docs/api.md points to them): every public function and
class of `vbao_mesh` and `vbao_mesh.meshlab` (their `__all__`), and every public method and
property of those classes, has one."""
from __future__ import annotations

import inspect

import pytest

import vbao_mesh
import vbao_mesh.meshlab

PACKAGES = (vbao_mesh, vbao_mesh.meshlab)


def public_names() -> list[tuple[str, object]]:
    """(dotted name, object) of every public function, class, method and property."""
    names = []
    for package in PACKAGES:
        for name in package.__all__:
            thing = getattr(package, name)
            if not (inspect.isclass(thing) or inspect.isfunction(thing)):
                continue  # a constant: documented in docs/api.md, where it has no docstring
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
