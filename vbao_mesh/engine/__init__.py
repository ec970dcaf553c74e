"""The engine: viewpoint sphere, cameras, the OpenCL coverage rasteriser, the information
channel and the occlusion map, from arrays to a `Result`."""
