"""Corrupt mesh files are refused, where pymeshlab would silently repair or drop part of them.

Each file is a tetrahedron (or two triangles) written here, broken in one way."""
import struct

import pytest

from vbao_mesh.meshlab.meshfile import load_meshset

TET = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
PLY_HEADER = ("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
              "property float z\nelement face {}\nproperty list uchar int vertex_indices\n"
              "end_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n")
STL_FACET = ("facet normal 0 0 1\nouter loop\nvertex {}\nvertex 1 0 0\nvertex 0 1 0\nendloop\n"
             "endfacet\n")


def binary_stl(corners: list[tuple[float, ...]]) -> bytes:
    return b"\0" * 80 + struct.pack("<I", len(corners)) + b"".join(
        struct.pack("<12fH", 0, 0, 1, *corner, 0) for corner in corners)


def binary_ply(records: bytes, faces: int) -> bytes:
    header = PLY_HEADER.format(faces).split("0 0 0\n")[0].replace("ascii", "binary_little_endian")
    return header.encode() + struct.pack("<12f", 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1) + records


CORRUPT = {
    "OBJ index past the last vertex": ("obj", TET + "f 1 2 3\nf 1 2 9\n", "index 9"),
    "OBJ index 0": ("obj", TET + "f 1 2 3\nf 0 2 3\n", "index 0"),
    "OBJ index out of range on an indented line": ("obj", TET + "  f 1 2 3\n\t f 1 2 9\n",
                                                   "index 9"),
    "OBJ relative index before the first vertex": ("obj", TET + "f -1 -2 -3\nf -1 -2 -9\n",
                                                   "index -9"),
    "OBJ relative index past the vertices read so far": (
        "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\nv 0 0 1\n", "index -4"),
    "OFF NaN coordinate": ("off", "OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\nnan 0 1\n3 0 1 2\n3 0 1 3\n",
                           "NaN or infinite"),
    "OFF infinite coordinate": ("off", "OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n0 -inf 1\n3 0 1 2\n"
                                "3 0 1 3\n", "NaN or infinite"),
    "OFF face index out of range": ("off", "OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n"
                                    "3 0 1 7\n", "index 7"),
    "ASCII STL NaN coordinate": ("stl", "solid x\n" + STL_FACET.format("0 0 0")
                                 + STL_FACET.format("nan 0 0") + "endsolid x\n",
                                 "NaN or infinite"),
    "binary STL NaN coordinate": ("stl", binary_stl([(0, 0, 0, 1, 0, 0, 0, 1, 0),
                                                     (0, 0, 0, float("nan"), 0, 0, 0, 1, 0)]),
                                  "NaN or infinite"),
    "binary STL infinite coordinate": ("stl", binary_stl([(0, 0, 0, 1, 0, 0, float("inf"), 1,
                                                           0)]), "NaN or infinite"),
    "PLY face of two indices": ("ply", PLY_HEADER.format(3) + "3 0 1 2\n2 0 1\n3 0 1 3\n",
                                "fewer than 3"),
    "binary PLY face of two indices": (
        "ply", binary_ply(struct.pack("<B3i", 3, 0, 1, 2) + struct.pack("<B2i", 2, 0, 1)
                          + struct.pack("<B3i", 3, 0, 1, 3), 3), "fewer than 3"),
    "PLY face count past 2^32": ("ply", PLY_HEADER.format(2 ** 32 + 2) + "3 0 1 2\n3 0 1 3\n",
                                 "4,294,967,298 faces"),
}


@pytest.mark.parametrize("case", CORRUPT)
def test_a_corrupt_file_is_refused_naming_what_is_wrong(tmp_path, case):
    suffix, content, message = CORRUPT[case]
    path = tmp_path / f"mesh.{suffix}"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ValueError, match=message) as refused:
        load_meshset(path)
    assert str(refused.value).startswith(str(path)) and "\n" not in str(refused.value)


SOUND = {
    "OBJ with relative indices and texture and normal indices": (
        "obj", TET + "vt 0 0\nvn 0 0 1\nf -4/1/1 -3/1/1 -2/1/1\nf 1//1 2//1 4//1\nf 1/1 3/1 4/1\n"),
    "OBJ quad": ("obj", TET + "f 1 2 3 4\n"),
    "OFF with colours": ("off", "COFF\n4 2 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n"
                                "0 1 0 0 0 255 255\n0 0 1 9 9 9 255\n3 0 1 2\n3 0 1 3\n"),
    "ASCII STL": ("stl", "solid x\n" + STL_FACET.format("0 0 1") + "endsolid x\n"),
    "binary STL": ("stl", binary_stl([(0, 0, 0, 1, 0, 0, 0, 1, 0)])),
    "PLY with a quad": ("ply", PLY_HEADER.format(2) + "4 0 1 2 3\n3 0 1 3\n"),
    "binary PLY with a quad": ("ply", binary_ply(struct.pack("<B4i", 4, 0, 1, 2, 3)
                                                 + struct.pack("<B3i", 3, 0, 1, 3), 2)),
}


@pytest.mark.parametrize("case", SOUND)
def test_sound_files_of_every_checked_format_are_read(tmp_path, case):
    suffix, content = SOUND[case]
    path = tmp_path / f"mesh.{suffix}"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    meshset = load_meshset(path)  # a mesh lives only as long as its MeshSet
    assert meshset.current_mesh().face_number() >= 1


@pytest.mark.parametrize("suffix, content", [
    ("ply", b"ply\nformat ascii 1.0\nelement vertex abc\nend_header\n"),
    ("off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\nthree 0 1 2\n"),
    ("obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf a b c\n"),
    ("stl", b"solid x\nfacet normal 0 0 1\nouter loop\nvertex a b c\n"),
])
def test_garbage_is_refused_by_pymeshlab_without_quoting_the_file(tmp_path, suffix, content):
    path = tmp_path / f"mesh.{suffix}"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=f"^{path}") as refused:
        load_meshset(path)
    assert "abc" not in str(refused.value) and "three" not in str(refused.value)
