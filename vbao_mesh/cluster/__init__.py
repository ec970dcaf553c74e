"""Dask clusters: many meshes at once (`batch.convert_all`, one task per file) and one large
job split by views (`views.split_counts`). The same calls run on a `LocalCluster` or on an
existing cluster: the caller passes the `distributed.Client` in."""
