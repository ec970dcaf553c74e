"""Dask clusters: many meshes at once (`batch.convert_all`, one task per file) and one large
job split by views (`views.split_counts`). The same calls run on a `LocalCluster` or on an
existing cluster: the caller passes the `distributed.Client` in."""


def split_views(client, vertices, faces, cameras, device=None, subpixel=True):
    """`views.SplitViews` of one mesh for `compute(client=...)` (the engine's
    `use_view_splitter`), with dask imported only now: vertices (N, 3) float64, faces (F, 3)
    uint32, cameras an `engine.cameras.Cameras`, device a substring of an OpenCL device name."""
    from .views import SplitViews  # dask loads only where a cluster is used
    return SplitViews(client, vertices, faces, cameras, device, subpixel)
