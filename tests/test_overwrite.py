"""No output is replaced without --force, in any format a command writes: the refusal comes
before any work, in one line, and the file is left as it was."""
from __future__ import annotations

import pytest

from vbao_mesh import cli
from vbao_mesh.meshlab.meshfile import default_mesh_path
from vbao_mesh.meshlab.output import MESH_FORMATS, WRITABLE_FORMATS
from vbao_mesh.shipped import shipped_file

FAST = ["--viewpoints", "12", "--resolution", "64x48", "--quiet"]
MESH = str(default_mesh_path())


def commands(output: str) -> dict[str, list[str]]:
    """Each way a command writes `output`, by a name for the test's id."""
    suffix = output.rsplit(".", 1)[-1]
    folder = output.rsplit("/", 1)[0]
    ways = {}
    if f".{suffix}" in MESH_FORMATS:
        ways["ao"] = ["ao", MESH, output, *FAST]
        ways["ao -o DIR"] = ["ao", MESH, "-o", folder, "--format", suffix, *FAST]
        ways["script"] = ["script", str(shipped_file("filters", "vbao.mlx")), MESH, output,
                          "--quiet"]
    if f".{suffix}" in WRITABLE_FORMATS:
        ways["clean"] = ["clean", MESH, output, "--viewpoints", "12", "--resolution", "64x48",
                         "--quiet"]
    if suffix == "png":
        for picture in ("render", "compare", "sphere"):
            ways[picture] = [picture, MESH, output, "--quiet"]
        ways["grid"] = ["grid", MESH, output, "--resolutions", "64x48", "--viewpoints", "12",
                        "--quiet"]
    return ways


CASES = [pytest.param(suffix, way, id=f"{way}-{suffix}")
         for suffix in sorted({*MESH_FORMATS, *WRITABLE_FORMATS, ".png"})
         for way in commands(f"/x/dragon{suffix}")]


@pytest.mark.parametrize("suffix, way", CASES)
def test_an_existing_output_in_any_format_is_kept_without_force(tmp_path, capsys, suffix, way):
    target = tmp_path / f"dragon{suffix}"
    target.write_bytes(b"keep me")
    argv = commands(str(target))[way]
    assert cli.main(argv) == 2
    error = capsys.readouterr().err
    assert error == f"vbao: error: {target}: exists; use --force to replace it\n" or (
        len(error.splitlines()) == 1 and f"{target}: exists; use --force" in error), error
    assert target.read_bytes() == b"keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]


def test_every_format_a_command_writes_is_covered():
    covered = {suffix for suffix, _ in (case.values for case in CASES)}
    assert covered == {*MESH_FORMATS, *WRITABLE_FORMATS, ".png"}
