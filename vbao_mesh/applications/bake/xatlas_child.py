"""Run by path in a child process of its own (`unwrap.new_uvs`): xatlas on the mesh read from
stdin, wedge UVs written to stdout. It imports numpy and xatlas only, so it starts in a
fraction of a second. On Linux it asks the kernel to kill it at once when its parent dies,
however the parent ended (PR_SET_PDEATHSIG): xatlas holds Python's lock while it runs, so no
thread of this process could notice, and it has no way to be stopped but this process's end.

stdin: (N, F, W, H, gap, parent's pid) as int64, then positions (N, 3) float32, faces
(F, 3) uint32 and a cut mask (F,) uint8 (1: the face goes into a chart of its own), and where
some face is cut the last run's wedge UVs (F, 3, 2) float64, raw and little-endian. stdout:
uvs (F, 3, 2) float64 in [0, 1] (OBJ's convention) and (atlas width, atlas height, xatlas
padding, charts) int64, raw.
"""
import ctypes
import os
import sys

import numpy as np
import xatlas

OVERSHOOT = 1.4  # how far past the asked resolution xatlas's estimated atlas may come at first
TRIANGLE = np.array([[0, 1, 2]], np.uint32)  # the faces of a mesh of one triangle

PR_SET_PDEATHSIG = 1


def die_with(parent: int) -> None:
    """Have the kernel send SIGKILL to this process when its parent dies (Linux), and end now
    if the parent died before that was asked."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, 9, 0, 0, 0)
    if os.getppid() != parent:
        os._exit(1)


def unwrapped(positions, faces, cut, previous, width, height, gap):
    """Wedge UVs packed so that charts are at least `gap` texels apart at width x height:
    xatlas's padding p leaves about 2 p texels between charts of its own atlas, which is then
    scaled to the texture; where the atlas came out larger than asked, it runs again with a
    padding scaled up to match. Where faces are `cut` (F,) bool, nothing is charted again:
    the `previous` wedge UVs (F, 3, 2) are xatlas's input UVs (use_input_mesh_uvs: their
    charts and shapes kept, only packed again), each cut face a mesh of one triangle (a chart
    of its own: xatlas keeps meshes apart), the other faces one mesh of unshared corners."""
    padding = int(np.ceil(gap / 2 * OVERSHOOT))
    alone = np.flatnonzero(cut)
    kept = np.flatnonzero(~cut)
    if not alone.size:
        meshes = [(positions, faces, None)]
    else:
        corners = np.ascontiguousarray(positions[faces[kept]].reshape(-1, 3))
        meshes = [] if not kept.size else [(
            corners, np.arange(len(corners), dtype=np.uint32).reshape(-1, 3),
            np.ascontiguousarray(previous[kept].reshape(-1, 2), np.float32))]
        meshes += [(np.ascontiguousarray(positions[faces[face]]), TRIANGLE,
                    previous[face].astype(np.float32)) for face in alone]
    chart = xatlas.ChartOptions()
    chart.use_input_mesh_uvs = bool(alone.size)
    while True:
        atlas = xatlas.Atlas()
        for points, indices, uvs in meshes:   # one xatlas call a mesh: the cut faces are few
            atlas.add_mesh(points, indices, uvs=uvs)
        pack = xatlas.PackOptions()
        pack.resolution = max(width, height)
        pack.padding = padding
        pack.bilinear = True
        atlas.generate(chart_options=chart, pack_options=pack)
        shrink = min(width / atlas.width, height / atlas.height)
        if 2 * padding * shrink >= gap:
            wedge = np.empty((len(faces), 3, 2))
            wedge[np.concatenate([kept, alone])] = np.concatenate(
                [uvs[indices] for _, indices, uvs in (atlas[k] for k in range(len(meshes)))])
            return (np.clip(wedge, 0.0, 1.0),
                    np.array([atlas.width, atlas.height, padding, atlas.chart_count]))
        padding = int(np.ceil(gap / (2 * shrink))) + 1


def read_exactly(stream, dtype: str, shape: tuple[int, ...]) -> np.ndarray:
    size = int(np.prod(shape)) * np.dtype(dtype).itemsize
    data = bytearray()
    while len(data) < size:
        chunk = stream.read(size - len(data))
        if not chunk:
            raise EOFError("the parent sent less than the mesh")
        data += chunk
    return np.frombuffer(data, dtype).reshape(shape).copy()


def main() -> None:
    source = sys.stdin.buffer
    n_vertices, n_faces, width, height, gap, parent = (
        int(x) for x in read_exactly(source, "<i8", (6,)))
    die_with(parent)
    positions = read_exactly(source, "<f4", (n_vertices, 3))
    faces = read_exactly(source, "<u4", (n_faces, 3))
    cut = read_exactly(source, "u1", (n_faces,)).astype(bool)
    previous = read_exactly(source, "<f8", (n_faces, 3, 2)) if cut.any() else None
    wedge, facts = unwrapped(positions, faces, cut, previous, width, height, gap)
    out = sys.stdout.buffer
    out.write(wedge.astype("<f8").tobytes() + facts.astype("<i8").tobytes())
    out.flush()


if __name__ == "__main__":
    main()
