"""What a mesh file declares, checked where pymeshlab would silently repair or drop part of it.

pymeshlab drops vertices with NaN or infinite coordinates (and their faces), drops OBJ faces
whose index is past the last vertex, wraps relative and zero OBJ indices onto other vertices,
keeps OFF face indices past the last vertex, reads a PLY face record of two indices as a
triangle, and reads a PLY face count modulo 2^32. So the file itself is checked: PLY header
counts and face records, OFF and STL coordinates and indices, OBJ indices (OBJ declares no
counts). Each check reads the file once with regular expressions and numpy.
"""
from __future__ import annotations

import re
import struct
import warnings
from pathlib import Path

import numpy as np

MAX_COUNT = 2 ** 31 - 1  # MeshLab counts elements in a C int
_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
              "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
              "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
              "float64": "f8"}
_NOT_FINITE = "NaN or infinite coordinates"
CHECKED_SUFFIXES = frozenset({".ply", ".obj", ".off", ".stl"})  # the formats checked here


def check_mesh_file(path: Path, data: bytes) -> int | None:
    """ValueError naming what is wrong if `data`, the bytes of the file at `path` (a format of
    CHECKED_SUFFIXES), are corrupt in a way pymeshlab does not report; else how many vertices
    it declares (PLY, OBJ), or None. Runs before pymeshlab reads the file: out-of-range
    indices make pymeshlab write out of bounds."""
    check = {".ply": _check_ply, ".obj": _check_obj, ".off": _check_off,
             ".stl": _check_stl}[path.suffix.lower()]
    try:
        problem, declared = check(data)
    except (ValueError, IndexError, KeyError, struct.error):
        return None  # not the format its name says: pymeshlab says why
    if problem:
        raise ValueError(f"{path}: {problem}")
    return declared


def check_vertices_read(path: Path, declared: int | None, read: int) -> None:
    """pymeshlab drops vertices with NaN or infinite coordinates (and their faces): ValueError
    if it read fewer than the file declares."""
    if declared is not None and read < declared:
        raise ValueError(f"{path}: {declared - read} of its {declared} vertices have "
                         f"{_NOT_FINITE}")


def _check_obj(data: bytes) -> tuple[str | None, int]:
    if re.search(rb"(?:^|\n)[ \t]+[fv][ \t]", data):  # indented lines: pymeshlab reads them
        data = re.sub(rb"(?m)^[ \t]+", b"", data)
    vertices = sum(data.count(b"\n" + tag) for tag in (b"v ", b"v\t")) + \
        data.startswith((b"v ", b"v\t"))
    return _obj_indices(data, vertices), vertices


def _obj_indices(data: bytes, vertices: int) -> str | None:
    faces = b"\n".join(re.findall(rb"(?m)^f[ \t]([^\r\n#]*)", data))
    indices = _integers(re.sub(rb"/[^ \t\n]*", b"", faces))  # each corner's vertex index
    if indices is None:
        return None  # not numbers: pymeshlab refuses it
    bad = indices[(indices == 0) | (indices > vertices) | (indices < -vertices)]
    if len(bad) == 0 and (indices < 0).any():
        bad = _relative_past_read(data)
    if len(bad):
        return (f"face vertex index {bad[0]} is out of range (it has {vertices} vertices; "
                "indices count from 1, negative ones back from the last vertex read)")
    return None


def _integers(text: bytes) -> np.ndarray | None:
    """The whitespace-separated integers of `text`, or None if some word is not one."""
    words = text.split()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # numpy's note on a short read
        numbers = np.fromstring(text.decode("latin-1"), dtype=np.int64, sep=" ")
    return numbers if len(numbers) == len(words) else None


def _relative_past_read(data: bytes) -> np.ndarray:
    """Negative OBJ indices that reach back past the vertices read before their face."""
    lines = re.finditer(rb"(?m)^(v|f)[ \t]([^\r\n#]*)", data)
    read, bad = 0, []
    for line in lines:  # only files with relative indices come here
        if line.group(1) == b"v":
            read += 1
            continue
        starts = re.findall(rb"(?:^|(?<=[ \t]))([+-]?\d+)", line.group(2))
        bad += [int(s) for s in starts if int(s) < -read]
    return np.array(bad, dtype=np.int64)


def _check_off(data: bytes) -> tuple[str | None, None]:
    return _off_problem(data), None


def _off_problem(data: bytes) -> str | None:
    lines = [line.split() for line in re.sub(rb"#[^\n]*", b"", data).splitlines()]
    lines = [words for words in lines if words]
    if not lines or not lines[0][0].endswith(b"OFF") or b"BINARY" in lines[0]:
        return None
    counts = lines[0][1:] if len(lines[0]) > 1 else (lines[1] if len(lines) > 1 else [])
    first = 1 if len(lines[0]) > 1 else 2
    try:
        vertices, faces = int(counts[0]), int(counts[1])
    except (IndexError, ValueError):
        return None  # pymeshlab refuses it
    if max(vertices, faces) > MAX_COUNT:
        return f"its header declares {max(vertices, faces):,} elements, more than {MAX_COUNT:,}"
    corners = lines[first:first + vertices]
    coordinates = np.array([words[:3] for words in corners if len(words) >= 3]).astype(float)
    if len(coordinates) and not np.isfinite(coordinates).all():
        return f"{int((~np.isfinite(coordinates)).any(axis=1).sum())} of its vertices have " \
               f"{_NOT_FINITE}"
    records = lines[first + vertices:first + vertices + faces]
    sizes = np.array([int(words[0]) for words in records])
    if len(sizes) and sizes.min() < 3:
        return f"a face record has {sizes.min()} indices, fewer than 3"
    indices = np.array([i for words in records for i in words[1:int(words[0]) + 1]],
                       dtype=np.int64)
    out = indices[(indices < 0) | (indices >= vertices)]
    if len(out):
        return f"face vertex index {out[0]} is out of range (it has {vertices} vertices)"
    return None


def _check_stl(data: bytes) -> tuple[str | None, None]:
    return _stl_problem(data), None


def _stl_problem(data: bytes) -> str | None:
    if len(data) >= 84:
        (triangles,) = struct.unpack("<I", data[80:84])
        if len(data) == 84 + 50 * triangles:
            record = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("bits", "<u2")])
            corners = np.frombuffer(data, record, count=triangles, offset=84)["corners"]
            return _finite_corners(corners.reshape(-1, 3))
    corners = re.findall(rb"(?m)^[ \t]*vertex[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)", data)
    try:
        return _finite_corners(np.array(corners).astype(float)) if corners else None
    except ValueError:
        return None  # not numbers: pymeshlab refuses it


def _finite_corners(corners: np.ndarray) -> str | None:
    bad = int((~np.isfinite(corners)).any(axis=1).sum())
    return f"{bad} of its {len(corners)} triangle corners have {_NOT_FINITE}" if bad else None


def _check_ply(data: bytes) -> tuple[str | None, int | None]:
    end = data.find(b"end_header")
    if end < 0:
        return None, None  # pymeshlab refuses it
    body = data[data.index(b"\n", end) + 1:]
    header = [line.split() for line in data[:end].decode("latin-1").splitlines()]
    form = next((words[1] for words in header if words[:1] == ["format"]), "ascii")
    elements: list[tuple[str, int, list[list[str]]]] = []
    for words in header:
        if words[:1] == ["element"] and len(words) == 3:
            elements.append((words[1], int(words[2]), []))
        elif words[:1] == ["property"] and elements:
            elements[-1][2].append(words[1:])
    declared = dict((name, count) for name, count, _ in elements).get("vertex")
    for name, count, _ in elements:
        if count > MAX_COUNT:
            return f"its header declares {count:,} {name}s, more than {MAX_COUNT:,}", declared
    sizes = (_ascii_face_sizes(body, elements) if form == "ascii"
             else _binary_face_sizes(body, elements, "<" if "little" in form else ">"))
    if sizes is not None and len(sizes) and sizes.min() < 3:
        return f"{int((sizes < 3).sum())} face records have fewer than 3 indices", declared
    return None, declared


def _face_list(elements: list) -> tuple[int, int] | None:
    """(position of the face element, position of its vertex index list among its properties)."""
    for position, (name, _, properties) in enumerate(elements):
        if name == "face":
            for index, words in enumerate(properties):
                if words[0] == "list" and words[-1] in ("vertex_indices", "vertex_index"):
                    return position, index
    return None


def _ascii_face_sizes(body: bytes, elements: list) -> np.ndarray | None:
    found = _face_list(elements)
    if found is None:
        return None
    position, index = found
    if any(words[0] == "list" for words in elements[position][2][:index]):
        return None  # a list before the indices: the count's place varies
    skip = sum(count for _, count, _ in elements[:position])
    lines = body.split(b"\n", skip + elements[position][1])[skip:skip + elements[position][1]]
    return np.array([line.split()[index] for line in lines if line.split()]).astype(np.int64)


def _binary_face_sizes(body: bytes, elements: list, order: str) -> np.ndarray | None:
    """The index count of every face record, or None where the layout is not one this reads
    (an element with lists before the faces)."""
    found = _face_list(elements)
    if found is None:
        return None
    position, _ = found
    offset = 0
    for _, count, properties in elements[:position]:
        if any(words[0] == "list" for words in properties):
            return None
        offset += count * sum(np.dtype(_PLY_TYPES[words[0]]).itemsize for words in properties)
    return _record_sizes(body[offset:], elements[position], order)


def _record_sizes(block: bytes, element: tuple, order: str) -> np.ndarray | None:
    """Index counts of the face records in `block`: one numpy read where every record has the
    first record's list lengths (all triangles, say), else one record at a time."""
    _, count, properties = element
    kinds = [(words[0] == "list", [np.dtype(order + _PLY_TYPES[w])
                                   for w in (words[1:-1] if words[0] == "list" else words[:1])],
              words[-1]) for words in properties]
    first, cursor = [], 0
    for is_list, types, _ in kinds:
        if is_list:
            if cursor + types[0].itemsize > len(block):
                return None
            first.append(int(np.frombuffer(block, types[0], 1, cursor)[0]))
            cursor += types[0].itemsize + first[-1] * types[1].itemsize
        else:
            cursor += types[0].itemsize
    fields, lengths = [], iter(first)
    for number, (is_list, types, name) in enumerate(kinds):
        if is_list:
            fields += [(f"n{number}", types[0]), (f"v{number}", types[1], (next(lengths),))]
        else:
            fields.append((f"s{number}", types[0]))
    record = np.dtype(fields)
    if record.itemsize * count <= len(block):
        records = np.frombuffer(block, record, count)
        lists = [f"n{n}" for n, (is_list, _, _) in enumerate(kinds) if is_list]
        if all((records[field] == length).all() for field, length in zip(lists, first)):
            index_list = next(f"n{n}" for n, (is_list, _, name) in enumerate(kinds)
                              if is_list and name in ("vertex_indices", "vertex_index"))
            return records[index_list].astype(np.int64)
    return _walk_records(block, kinds, count)


def _walk_records(block: bytes, kinds: list, count: int) -> np.ndarray | None:
    """Index counts read one record at a time: for files that mix polygon sizes."""
    sizes, cursor = [], 0
    for _ in range(count):
        for is_list, types, name in kinds:
            if cursor + types[0].itemsize > len(block):
                return None  # truncated: pymeshlab refuses it
            if is_list:
                length = int(np.frombuffer(block, types[0], 1, cursor)[0])
                if name in ("vertex_indices", "vertex_index"):
                    sizes.append(length)
                cursor += types[0].itemsize + length * types[1].itemsize
            else:
                cursor += types[0].itemsize
    return np.array(sizes, dtype=np.int64)
