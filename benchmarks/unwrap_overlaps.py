"""Texels that two of xatlas's UV triangles hold, before and after `new_uvs` cuts them out: each
mesh decimated (pymeshlab's quadric edge collapse) to each face count, unwrapped at each
texture size as `vbao bake --uv new` does (charts 2 texels apart), once with xatlas's first run
alone and once as the bake runs it (UNWRAP_ROUNDS runs at most).

    .venv/bin/python benchmarks/unwrap_overlaps.py [MESH ...] [--faces 1000 2000]
                                                   [--sizes 256 512 1024]

MESH defaults to the bundled dragon. Prints per mesh, face count, size and run: the texels held
twice or more and the covered ones, the faces sharing them, whether each such texel's lowest
and highest face lie in one chart (a fold) or in two (packing), the charts, the least and the
greatest face's UV area share over its surface share (1: xatlas's one texel density), and the
wall seconds of the unwrap.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import pymeshlab

from vbao_mesh.applications.bake import CHART_GAP, unwrap, uv
from vbao_mesh.meshlab.meshfile import default_mesh_path


def decimated(path: str, target: int) -> tuple[np.ndarray, np.ndarray]:
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(path)
    meshset.meshing_decimation_quadric_edge_collapse(targetfacenum=target)
    mesh = meshset.current_mesh()
    return mesh.vertex_matrix(), mesh.face_matrix()


def report(vertices: np.ndarray, faces: np.ndarray, size: int, rounds: int) -> str:
    unwrap.UNWRAP_ROUNDS = rounds
    start = time.perf_counter()
    uvs, texels = unwrap.new_uvs(vertices, faces, (size, size), CHART_GAP)
    seconds = time.perf_counter() - start
    twice = texels.claims > 1
    chart = uv.charts(faces, uvs)
    highest = len(faces) - 1 - uv.TexelMap.of(uvs[::-1], (size, size)).owner[twice]
    folds = int((chart[texels.owner[twice]] == chart[highest]).sum())
    shared = np.flatnonzero(unwrap.sharing_faces(texels, uvs, (size, size)))
    corners = vertices[faces]
    surface = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                      corners[:, 2] - corners[:, 0]), axis=1)
    area = np.abs(uv._cross(uvs[:, 1] - uvs[:, 0], uvs[:, 2] - uvs[:, 0]))
    solid = surface > 0
    share = (area / area[solid].sum()) / (surface / surface[solid].sum())
    return (f"{int(twice.sum())} of {int(texels.covered.sum())} texels twice (faces "
            f"{shared.tolist()}; {folds} in one chart, {int(twice.sum()) - folds} between "
            f"two), {chart.max() + 1} charts, area share {share[solid].min():.2f} to "
            f"{share[solid].max():.2f}, {seconds:.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("meshes", nargs="*", default=[str(default_mesh_path())])
    parser.add_argument("--faces", type=int, nargs="+", default=[1000])
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512, 1024])
    args = parser.parse_args()
    rounds = unwrap.UNWRAP_ROUNDS
    for path in args.meshes:
        for target in args.faces:
            vertices, faces = decimated(path, target)
            for size in args.sizes:
                print(f"{path} at {len(faces)} faces, {size}^2:", flush=True)
                print(f"  xatlas's first run: {report(vertices, faces, size, 1)}", flush=True)
                print(f"  new_uvs ({rounds} runs at most): {report(vertices, faces, size, rounds)}",
                      flush=True)


if __name__ == "__main__":
    main()
