"""vbao-mesh: viewpoint-based ambient occlusion (González, Sbert, Feixas, IEEE CG&A 2008).

`compute` rasterises a mesh from a sphere of viewpoints with OpenCL kernels (PoCL on the CPU by
default), builds the viewpoint information channel and returns PMI, VMI and the occlusion map.

The public names load when first used (PEP 562), so that `import vbao_mesh`, and every process
that imports a part of it (`vbao --help`, a Dask worker, a probe), starts in a fraction of the
time the whole package takes. The pymeshlab filter and bake are methods of every
`pymeshlab.MeshSet` from the moment both vbao_mesh and pymeshlab are imported, in either order;
`compute(client=...)` finds the cluster layer from the moment the engine's API is imported.
"""
from __future__ import annotations

import importlib

import wrapt

__all__ = ["Baked", "Cameras", "Channel", "PAPER", "Result", "VIEWPOINT_COUNTS", "bake",
           "bounding_sphere", "compute", "coverage", "information_channel", "viewpoint_directions"]
__version__ = "0.1.0"

# public name: (module, its name there); also split_views and use_view_splitter, as before
_PLACES = {"Baked": (".applications.bake", "Baked"), "bake": (".applications.bake", "bake"),
           "split_views": (".cluster", "split_views"), "PAPER": (".engine.api", "PAPER"),
           "Result": (".engine.api", "Result"),
           "compute": (".engine.api", "compute"),
           "use_view_splitter": (".engine.api", "use_view_splitter"),
           "Cameras": (".engine.cameras", "Cameras"),
           "bounding_sphere": (".engine.cameras", "bounding_sphere"),
           "Channel": (".engine.channel", "Channel"),
           "information_channel": (".engine.channel", "information_channel"),
           "coverage": (".engine.raster", "coverage"),
           "VIEWPOINT_COUNTS": (".engine.sphere", "COUNTS"),
           "viewpoint_directions": (".engine.sphere", "viewpoint_directions")}


def __getattr__(name: str):
    """A public name, or a subpackage (`vbao_mesh.meshlab`), imported when first asked for."""
    if name in _PLACES:
        module, attribute = _PLACES[name]
        value = getattr(importlib.import_module(module, __name__), attribute)
    else:
        try:
            value = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as error:
            if error.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PLACES))


def _register_filters(pymeshlab) -> None:
    """Once pymeshlab is imported: vbao_mesh.meshlab registers the filter and the bake as it
    loads (MeshSet.compute_*_by_viewpoint_ambient_occlusion)."""
    importlib.import_module(f"{__name__}.meshlab")


def _use_cluster_layer(api) -> None:
    """The engine imports nothing above it: the cluster layer gives it split_views."""
    from .cluster import split_views
    api.use_view_splitter(split_views)


# wrapt's post-import hooks run now if the module is imported, else right after its import
wrapt.register_post_import_hook(_register_filters, "pymeshlab")
wrapt.register_post_import_hook(_use_cluster_layer, f"{__name__}.engine.api")
