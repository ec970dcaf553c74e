"""`import vbao_mesh` is cheap and gives what it promises (docs/api.md, docs/pymeshlab.md): every
public name resolves to the object of the module that defines it, the pymeshlab filter and bake
are methods of every MeshSet once vbao_mesh and pymeshlab are both imported, in either order, and
`compute(client=...)` finds the cluster layer however the engine was reached. Each check of what
an import does runs in a fresh interpreter (this one has imported everything already)."""
from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pytest

import vbao_mesh

HEAVY = ("numpy", "scipy", "pyopencl", "pymeshlab", "dask", "distributed", "PIL", "pygltflib",
         "xatlas")
PLACES = {"Baked": "vbao_mesh.applications.bake", "bake": "vbao_mesh.applications.bake",
          "split_views": "vbao_mesh.cluster", "PAPER": "vbao_mesh.engine.api",
          "Result": "vbao_mesh.engine.api",
          "compute": "vbao_mesh.engine.api", "use_view_splitter": "vbao_mesh.engine.api",
          "Cameras": "vbao_mesh.engine.cameras", "bounding_sphere": "vbao_mesh.engine.cameras",
          "Channel": "vbao_mesh.engine.channel",
          "information_channel": "vbao_mesh.engine.channel",
          "coverage": "vbao_mesh.engine.raster", "viewpoint_directions": "vbao_mesh.engine.sphere"}
METHODS = ("compute_scalar_by_viewpoint_ambient_occlusion",
           "compute_texmap_by_viewpoint_ambient_occlusion")


def fresh(code: str):
    """What `code`, run in a new interpreter, prints as JSON on its last line."""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.splitlines()[-1])


def test_import_vbao_mesh_loads_no_heavy_library():
    loaded = fresh("import json, sys, vbao_mesh\n"
                   f"print(json.dumps([name for name in {HEAVY!r} if name in sys.modules]))")
    assert loaded == []


def test_the_engine_alone_loads_neither_meshlab_nor_dask():
    """A Dask worker or a probe that needs the engine does not pay for MeshLab or Dask."""
    loaded = fresh("import json, sys, vbao_mesh.engine.raster\n"
                   "print(json.dumps([name for name in ('pymeshlab', 'dask', 'distributed', "
                   "'vbao_mesh.meshlab', 'vbao_mesh.cli') if name in sys.modules]))")
    assert loaded == []


def test_every_public_name_is_the_object_of_the_module_that_defines_it():
    assert set(vbao_mesh.__all__) <= set(PLACES) | {"VIEWPOINT_COUNTS"}
    for name, module in PLACES.items():
        assert getattr(vbao_mesh, name) is getattr(importlib.import_module(module), name), name
    assert vbao_mesh.VIEWPOINT_COUNTS is importlib.import_module("vbao_mesh.engine.sphere").COUNTS
    assert set(vbao_mesh.__all__) <= set(dir(vbao_mesh))
    assert vbao_mesh.meshlab is importlib.import_module("vbao_mesh.meshlab")
    assert vbao_mesh.__version__ == "0.1.0"


def test_star_import_and_from_import_give_every_public_name():
    names = fresh("import json\nfrom vbao_mesh import *\nfrom vbao_mesh import compute, Result\n"
                  "print(json.dumps(sorted(name for name in dir() if not name.startswith('_'))))")
    assert set(vbao_mesh.__all__) <= set(names)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        vbao_mesh.no_such_name
    assert not hasattr(vbao_mesh, "no_such_name")
    with pytest.raises(ImportError):
        exec("from vbao_mesh import no_such_name", {})


@pytest.mark.parametrize("imports", [
    "import vbao_mesh\nfrom pymeshlab import MeshSet",   # pymeshlab after: at its import
    "import pymeshlab\nimport vbao_mesh",                # before: at once
    # pymeshlab first imported by vbao_mesh.meshlab's own import: at that import's end
    "from vbao_mesh.meshlab.output import check_target",
    "from vbao_mesh.pictures import classic_ao",          # by a module outside the meshlab layer
])
def test_the_filter_and_the_bake_are_methods_of_every_meshset_after_either_import(imports):
    found = fresh(f"{imports}\nimport json, pymeshlab\nfrom vbao_mesh.meshlab import filter\n"
                  "method = getattr(pymeshlab.MeshSet, 'compute_scalar_by_viewpoint_ambient_"
                  "occlusion', None)\n"
                  f"print(json.dumps([hasattr(pymeshlab.MeshSet, name) for name in {METHODS!r}]"
                  " + [method is not None and method.__wrapped__ is filter.apply,"
                  " method is not None and 'clip : (float, float)' in method.__doc__]))")
    assert found == [True, True, True, True]


@pytest.mark.parametrize("imports", ["import vbao_mesh",   # the engine imported after
                                     "from vbao_mesh.cluster.views import SplitViews"])
def test_compute_on_a_client_finds_the_cluster_layer_however_the_engine_was_reached(imports):
    assert fresh(f"{imports}\nimport json\nimport vbao_mesh.engine.api as api\n"
                 "from vbao_mesh.cluster import split_views\n"
                 "print(json.dumps(api._view_splitter is split_views))")
