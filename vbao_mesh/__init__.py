"""vbao-mesh: viewpoint-based ambient occlusion (González, Sbert, Feixas, IEEE CG&A 2008).

`compute` rasterises a mesh from a sphere of viewpoints with OpenCL kernels (PoCL on the CPU by
default), builds the viewpoint information channel and returns PMI, VMI and the occlusion map.
"""
from . import meshlab
from .applications.bake import Baked, bake
from .cluster import split_views
from .engine.api import Result, compute, use_view_splitter
from .engine.cameras import Cameras, bounding_sphere
from .engine.channel import Channel, information_channel
from .engine.raster import coverage
from .engine.sphere import COUNTS as VIEWPOINT_COUNTS
from .engine.sphere import viewpoint_directions

__all__ = ["Baked", "Cameras", "Channel", "Result", "VIEWPOINT_COUNTS", "bake", "bounding_sphere",
           "compute", "coverage", "information_channel", "viewpoint_directions"]
__version__ = "0.1.0"

meshlab.register()  # MeshSet.compute_scalar_by_viewpoint_ambient_occlusion
meshlab.register_bake()  # MeshSet.compute_texmap_by_viewpoint_ambient_occlusion
use_view_splitter(split_views)  # compute(client=...): the engine imports nothing above it
