"""Texture files of a mesh: which files an input names, and carrying them beside an output.

pymeshlab keeps each texture's name as the input wrote it, and writes it back into the output
(an OBJ's .mtl `map_Kd`, a PLY's `comment TextureFile`). Its writer would also write the images
it holds, re-encoded, wherever those names point; its wheel cannot read JPEG and holds a
generated `dummy.png` instead. So outputs are written without images, the input's own files
are copied byte for byte, and a name pymeshlab replaced by `dummy.png` is written back as the
input had it. Only plain file names (no folder) are carried: a name with a folder could point
anywhere, outside the output's folder included, and is refused.
"""
from __future__ import annotations

import io
import re
from pathlib import Path, PurePosixPath, PureWindowsPath

import pymeshlab

DUMMY = "dummy.png"  # the name MeshLab gives a texture it could not read


def material_libraries(source: Path, data: bytes | None = None) -> list[Path]:
    """The .mtl files an OBJ names (`mtllib`), as paths; [] for other formats. From `data`,
    the file's bytes, where given."""
    return [source.parent / name for name in _library_names(source, data)]


def _library_names(source: Path, data: bytes | None) -> list[str]:
    if source.suffix.lower() != ".obj":
        return []
    text = (source.read_bytes() if data is None else data).decode(errors="replace")
    return re.findall(r"^mtllib[ \t]+(.+?)[ \t]*$", text, re.MULTILINE)


def input_files(source: Path) -> list[Path]:
    """Every file reading `source` reads besides it: material libraries and textures (not a
    name with a NUL, which no file has and nothing can write over)."""
    return [path for path in material_libraries(source)
            + [source.parent / name for name in input_references(source)]
            if "\0" not in str(path)]


def referenced_names(source: Path, data: bytes) -> list[str]:
    """The names of every file reading the mesh file `source`, whose bytes are `data`, reads
    besides it (material libraries, then textures), as the files spell them."""
    return _library_names(source, data) + input_references(source, data)


def input_references(source: Path, data: bytes | None = None) -> list[str]:
    """Texture names an OBJ (through its .mtl files' `map_Kd`) or a PLY (`comment
    TextureFile`) gives, in order of first appearance; [] for other formats. From `data`, the
    mesh file's bytes, where given."""
    suffix = source.suffix.lower()
    found: list[str] = []
    if suffix == ".ply":
        with open(source, "rb") if data is None else io.BytesIO(data) as file:
            for line in file:
                if line.strip() == b"end_header":
                    break
                words = line.decode("latin-1").split(None, 2)
                if words[:2] == ["comment", "TextureFile"] and len(words) == 3:
                    found.append(words[2].strip())
    else:
        for material in material_libraries(source, data):
            if _names_a_file(material):
                found += re.findall(r"^[ \t]*map_Kd[ \t]+(?:.*[ \t])?(\S+)[ \t]*$",
                                    material.read_text(errors="replace"), re.MULTILINE)
    return list(dict.fromkeys(found))


def texture_names(mesh: pymeshlab.Mesh, source: Path) -> list[str]:
    """The input's name of each of the mesh's textures, in the mesh's texture order."""
    held = list(mesh.textures())
    if DUMMY not in held:
        return held
    named = input_references(source)
    if len(named) != mesh.texture_number():
        raise ValueError(f"{source}: pymeshlab could not read one of its textures and cannot "
                         "tell which; convert its textures to PNG")
    return named


def _names_a_file(path: Path) -> bool:
    """Whether `path` is a file; False, like a missing one, where it is a name no folder can
    hold (too long, or with a NUL), which a hostile mesh may give."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def is_plain(name: str) -> bool:
    """A file name without any folder, absolute or relative, in POSIX or Windows spelling."""
    return (name not in ("", ".", "..") and PurePosixPath(name).name == name
            and PureWindowsPath(name).name == name)


def carried_textures(mesh: pymeshlab.Mesh, source: Path) -> tuple[list[str], list[Path]]:
    """(the input's texture names, the files to copy beside the output), or ValueError for a
    name that is not a plain file name. A named file the input lacks is not copied."""
    names = texture_names(mesh, source)
    for name in names + input_references(source):  # pymeshlab shortens absolute names
        if not is_plain(name):
            raise ValueError(f"{source}: texture {name!r} is not a plain file name beside the "
                             "mesh; move the texture beside it and name it without a folder")
    return names, [source.parent / name for name in names if _names_a_file(source.parent / name)]


def restore_names(written: list[Path], names: list[str]) -> None:
    """Write the input's texture names (in the mesh's texture order) back where pymeshlab
    wrote `dummy.png`, in the files just written."""
    for path in written:
        if path.suffix.lower() == ".ply":
            _restore_ply(path, names)
        elif path.suffix.lower() == ".mtl":
            _restore_mtl(path, names)


def _restore_ply(path: Path, names: list[str]) -> None:
    data = path.read_bytes()
    header_end = data.index(b"end_header")
    header = data[:header_end].split(b"\n")
    position = 0
    for index, line in enumerate(header):
        if line.startswith(b"comment TextureFile ") and position < len(names):
            header[index] = b"comment TextureFile " + names[position].encode()
            position += 1
    path.write_bytes(b"\n".join(header) + data[header_end:])


def _restore_mtl(path: Path, names: list[str]) -> None:
    text = path.read_text()
    if f" {DUMMY}" not in text:
        return
    lost = [name for name in names if f" {name}\n" not in text]
    if len(lost) != 1:
        raise ValueError(f"pymeshlab could not read {len(lost)} textures ({', '.join(lost)}) "
                         "and writes them as one material in an OBJ; write a PLY, or convert "
                         "the textures to PNG")
    path.write_text(re.sub(rf"(?m)^(map_Kd[ \t]+){re.escape(DUMMY)}$",
                           lambda m: m.group(1) + lost[0], text))
