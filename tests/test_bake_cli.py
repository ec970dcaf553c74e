"""`vbao bake`'s refusals: each bad input or option is one line on stderr and exit 2, with
nothing written (the folder the same, file for file and byte for byte) and no input touched."""
from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pymeshlab
import pytest
from PIL import Image

import vbao_mesh
from test_bake_files import charted_cube, glb_image, glb_json
from test_texel_visibility import slab_and_box
from vbao_mesh.cli import main
from vbao_mesh.meshlab.aotexture import png_levels
from vbao_mesh.meshlab.meshfile import load_meshset, mesh_arrays, wedge_uvs

TETRA_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under `folder` with its bytes (links as what they point to)."""
    return {str(path.relative_to(folder)): (path.read_bytes() if not path.is_symlink()
                                            else str(path.readlink()).encode())
            for path in sorted(folder.rglob("*")) if path.is_file() or path.is_symlink()}


def refused(capsys, folder: Path, *argv) -> str:
    """Run `vbao bake ARGV` in-process; assert exit 2, one line on stderr and `folder`
    untouched; return the line."""
    return refused_command(capsys, folder, "bake", *argv)


def refused_command(capsys, folder: Path, command: str, *argv) -> str:
    """Run `vbao COMMAND ARGV` in-process; assert exit 2, one line on stderr and `folder`
    untouched; return the line."""
    before = snapshot(folder)
    try:
        code = main([command, *map(str, argv)])
    except SystemExit as stop:   # argparse's own refusals
        code = stop.code
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert code == 2, captured.err
    assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in captured.err, \
        captured.err
    assert snapshot(folder) == before
    return lines[0]


def uv_obj(path: Path, vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray,
           material: str | None = None) -> Path:
    """The mesh as an OBJ at `path` with its wedge UVs `(F, 3, 2)` and, if given, a material
    library `material` (its file name) whose material m the faces use."""
    lines = [*([f"mtllib {material}"] if material else []),
             *(f"v {x} {y} {z}" for x, y, z in vertices),
             *(f"vt {u} {v}" for u, v in uvs.reshape(-1, 2)), *(["usemtl m"] if material else []),
             *(f"f {a + 1}/{3 * i + 1} {b + 1}/{3 * i + 2} {c + 1}/{3 * i + 3}"
               for i, (a, b, c) in enumerate(faces))]
    path.write_text("\n".join(lines) + "\n")
    return path


def textured_obj(folder: Path, texture_name: str, name: str = "cube") -> Path:
    """charted_cube as an OBJ whose material names `texture_name` (the name as written)."""
    (folder / f"{name}.mtl").write_text(f"newmtl m\nKd 1 1 1\nmap_Kd {texture_name}\n")
    return uv_obj(folder / f"{name}.obj", *charted_cube(), material=f"{name}.mtl")


def ground_obj(folder: Path) -> Path:
    """test_bake's box on a two-triangle ground, with its UVs, as an OBJ: a mesh whose texture
    differs between the projections (a convex cube's is white under both)."""
    from test_bake import ground_and_box
    return uv_obj(folder / "ground.obj", *ground_and_box())


@pytest.fixture
def plain_obj(tmp_path) -> Path:
    (tmp_path / "tetra.obj").write_text(TETRA_OBJ)
    return tmp_path / "tetra.obj"


@pytest.mark.parametrize("size", ["0", "100000", "12x0", "0x12", "abc", "-4", "16385"])
def test_a_texture_size_out_of_range_is_refused(capsys, tmp_path, plain_obj, size):
    line = refused(capsys, tmp_path, plain_obj, tmp_path / "out.glb", "--size", size)
    assert "--size" in line


@pytest.mark.parametrize("option, value", [("--bits", "12"), ("--padding", "-1"),
                                           ("--padding", "100000"), ("--uv", "old"),
                                           ("--into", "emissive"), ("--clip", "98,2"),
                                           ("--measure", "vis")])
def test_an_option_out_of_range_is_refused(capsys, tmp_path, plain_obj, option, value):
    assert option in refused(capsys, tmp_path, plain_obj, tmp_path / "out.glb", option, value)


@pytest.mark.parametrize("name", ["out.ply", "out", "out.jpg", "-"])
def test_a_bake_writes_only_glb_obj_or_png(capsys, tmp_path, plain_obj, name):
    line = refused(capsys, tmp_path, plain_obj, tmp_path / name if name != "-" else name)
    assert ("a bake writes .glb" if name != "-" else "standard output") in line


@pytest.mark.parametrize("name", ["out.obj", "out.png"])
def test_into_is_for_a_glb_only(capsys, tmp_path, plain_obj, name):
    assert "--into" in refused(capsys, tmp_path, plain_obj, tmp_path / name, "--into", "both")


def test_a_mesh_without_uvs_cannot_be_baked_to_a_png(capsys, tmp_path, plain_obj):
    line = refused(capsys, tmp_path, plain_obj, tmp_path / "out.png")
    assert "a .png holds the texture alone" in line and "none" in line


def test_new_uvs_cannot_be_baked_to_a_png(capsys, tmp_path):
    source = textured_obj(tmp_path, "colour.png")
    line = refused(capsys, tmp_path, source, tmp_path / "out.png", "--uv", "new")
    assert "--uv new" in line


def test_keeping_the_uvs_of_a_mesh_that_has_none_is_refused(capsys, tmp_path, plain_obj):
    assert "no UVs to keep" in refused(capsys, tmp_path, plain_obj, tmp_path / "out.glb",
                                       "--uv", "keep")


def test_a_point_cloud_is_refused(capsys, tmp_path):
    (tmp_path / "points.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\n"
                                         "property float x\nproperty float y\nproperty float z\n"
                                         "end_header\n0 0 0\n1 0 0\n0 1 0\n")
    assert "point cloud" in refused(capsys, tmp_path, tmp_path / "points.ply",
                                    tmp_path / "out.glb")


def test_a_missing_mesh_is_refused(capsys, tmp_path):
    assert "no such file" in refused(capsys, tmp_path, tmp_path / "none.obj",
                                     tmp_path / "out.glb")


@pytest.mark.parametrize("texture", ["../outside.png", "/etc/passwd", "sub/../../x.png",
                                     "..\\outside.png"])
def test_an_obj_texture_named_outside_its_folder_is_refused(capsys, tmp_path, texture):
    inside = tmp_path / "in"
    inside.mkdir()
    (tmp_path / "outside.png").write_bytes(b"\x89PNG\r\n\x1a\nsecret")
    source = textured_obj(inside, texture)
    line = refused(capsys, tmp_path, source, inside / "out.glb")
    assert "not a plain file name" in line


def test_a_ply_texture_named_outside_its_folder_is_refused(capsys, tmp_path):
    (tmp_path / "tetra.ply").write_text(
        "ply\nformat ascii 1.0\ncomment TextureFile /etc/passwd\nelement vertex 3\n"
        "property float x\nproperty float y\nproperty float z\nelement face 1\n"
        "property list uchar int vertex_indices\nproperty list uchar float texcoord\n"
        "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 6 0 0 1 0 0 1\n")
    assert "not a plain file name" in refused(capsys, tmp_path, tmp_path / "tetra.ply",
                                              tmp_path / "out.glb")


def test_a_gltf_texture_named_outside_its_folder_is_refused(capsys, tmp_path):
    inside = tmp_path / "in"
    inside.mkdir()
    (tmp_path / "outside.png").write_bytes(b"\x89PNG\r\n\x1a\nsecret")
    positions = base64.b64encode(bytes(36)).decode()
    document = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}], "images": [{"uri": "../outside.png"}],
        "buffers": [{"byteLength": 36,
                     "uri": f"data:application/octet-stream;base64,{positions}"}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0, 0, 0], "max": [0, 0, 0]}]}
    (inside / "tri.gltf").write_text(json.dumps(document))
    assert "not a plain file name" in refused(capsys, tmp_path, inside / "tri.gltf",
                                              inside / "out.glb")


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_an_output_whose_companion_png_would_replace_an_input_texture_is_refused(
        capsys, tmp_path, force):
    source = textured_obj(tmp_path, "out-ao.png")    # the companion name of out.obj
    (tmp_path / "out-ao.png").write_bytes(b"\x89PNG\r\n\x1a\nthe input's own texture")
    line = refused(capsys, tmp_path, source, tmp_path / "out.obj", *force)
    assert "would replace an input" in line


def test_an_existing_output_is_refused_without_force(capsys, tmp_path, plain_obj):
    (tmp_path / "out.glb").write_bytes(b"theirs")
    assert "exists; use --force" in refused(capsys, tmp_path, plain_obj, tmp_path / "out.glb")


def test_an_existing_companion_is_refused_without_force(capsys, tmp_path, plain_obj):
    (tmp_path / "out.obj.mtl").write_text("newmtl theirs\n")
    assert "exists; use --force" in refused(capsys, tmp_path, plain_obj, tmp_path / "out.obj")


def test_the_input_is_never_the_output(capsys, tmp_path):
    source = textured_obj(tmp_path, "colour.png")
    assert "exists" in refused(capsys, tmp_path, source, source)
    assert "is an input" in refused(capsys, tmp_path, source, source, "--force")


@pytest.mark.parametrize("options, said", [
    (["--bake", "--format", "ply"], "a bake writes"),
    (["--bake", "--format", "obj", "--into", "occlusion"], "--into"),
    (["--bake", "--importance", "all"], "--importance"),
    (["--bake", "--vertex-colour", "keep"], "--vertex-colour"),
    (["--size", "64"], "add --bake"),
    (["--bake", "--size", "0"], "--size"),
])
def test_a_batch_bake_refuses_what_does_not_fit_before_any_work(capsys, tmp_path, plain_obj,
                                                                options, said):
    line = refused_command(capsys, tmp_path, "batch", plain_obj, "-o", tmp_path / "out",
                           *options)
    assert said in line
    assert not (tmp_path / "out").exists()


# --- real bakes, small: 12 views of 64 x 48 pixels, 32 x 32 texels ---------------------------------

QUICK = ("--viewpoints", "12", "--resolution", "64x48", "--size", "32", "--quiet")


def expected_texture(source: Path, **options) -> np.ndarray:
    """vbao_mesh.bake of the mesh file with QUICK's options: the texture the CLI must write."""
    meshset = load_meshset(source)
    vertices, faces = mesh_arrays(meshset.current_mesh())
    return vbao_mesh.bake(vertices, faces, uvs=wedge_uvs(meshset.current_mesh()), size=32,
                          viewpoints=12, resolution=(64, 48), **options).texture


@pytest.fixture
def colour_cube(tmp_path) -> Path:
    """charted_cube as an OBJ with a colour texture beside it (a JPEG)."""
    Image.new("RGB", (16, 16), (200, 40, 40)).save(tmp_path / "colour.jpg", format="JPEG")
    return textured_obj(tmp_path, "colour.jpg")


def test_a_glb_bake_holds_the_bake_its_vertex_ao_and_the_input_colour_texture(tmp_path,
                                                                              colour_cube):
    assert main(["bake", str(colour_cube), str(tmp_path / "out.glb"), *QUICK]) == 0
    assert {p.name for p in tmp_path.iterdir()} == {"cube.obj", "cube.mtl", "colour.jpg",
                                                    "out.glb"}
    data = (tmp_path / "out.glb").read_bytes()
    document = glb_json(data)
    material = document["materials"][0]
    occlusion = glb_image(data, document, material["occlusionTexture"]["index"])
    assert np.array_equal(png_levels(occlusion, "t"),
                          np.round(255 * expected_texture(colour_cube)) / 255)
    colour = material["pbrMetallicRoughness"]["baseColorTexture"]["index"]
    assert glb_image(data, document, colour) == (tmp_path / "colour.jpg").read_bytes()
    assert "COLOR_0" in document["meshes"][0]["primitives"][0]["attributes"]


def test_an_obj_bake_opens_in_pymeshlab_with_its_16_bit_texture(tmp_path, colour_cube):
    assert main(["bake", str(colour_cube), str(tmp_path / "out.obj"), "--bits", "16",
                 *QUICK]) == 0
    meshset = load_meshset(tmp_path / "out.obj")
    assert list(meshset.current_mesh().textures()) == ["out-ao.png"]
    stored = png_levels((tmp_path / "out-ao.png").read_bytes(), "t")
    assert np.array_equal(stored, np.round(65535 * expected_texture(colour_cube)) / 65535)


def test_a_png_bake_is_the_texture_on_the_input_uvs(tmp_path, colour_cube):
    assert main(["bake", str(colour_cube), str(tmp_path / "ao.png"), *QUICK]) == 0
    assert np.array_equal(png_levels((tmp_path / "ao.png").read_bytes(), "t"),
                          np.round(255 * expected_texture(colour_cube)) / 255)


@pytest.mark.parametrize("words, orthographic", [
    ((), True), (("--ortho",), True), (("--projection", "perspective"), False)])
def test_the_bake_views_are_orthographic_unless_perspective_is_asked_for(tmp_path, words,
                                                                       orthographic):
    """vbao bake's views are compute's default, orthographic; --ortho (the old flag) means the
    same, and --projection perspective the paper's views, which bake another texture."""
    source = ground_obj(tmp_path)
    assert main(["bake", str(source), str(tmp_path / "ao.png"), *words, *QUICK]) == 0
    levels = png_levels((tmp_path / "ao.png").read_bytes(), "t")
    expected = {flag: np.round(255 * expected_texture(source, orthographic=flag)) / 255
                for flag in (True, False)}
    assert not np.array_equal(expected[True], expected[False])
    assert np.array_equal(levels, expected[orthographic])


@pytest.fixture
def slab_obj(tmp_path) -> Path:
    """test_texel_visibility's box on a closed slab, with its UVs, as an OBJ: a mesh whose
    visibility and PMI maps differ (a convex cube's both read 1 everywhere)."""
    return uv_obj(tmp_path / "slab.obj", *slab_and_box())


def test_measure_visibility_bakes_formula_8_at_every_texel(tmp_path, slab_obj):
    """`--measure visibility` writes the texels' visibility (vbao_mesh.bake's texture under
    that measure), which is not the PMI map's."""
    assert main(["bake", str(slab_obj), str(tmp_path / "ao.png"), "--measure", "visibility",
                 *QUICK]) == 0
    stored = png_levels((tmp_path / "ao.png").read_bytes(), "t")
    visibility = expected_texture(slab_obj, measure="visibility")
    assert np.array_equal(stored, np.round(255 * visibility) / 255)
    assert not np.array_equal(stored, np.round(255 * expected_texture(slab_obj)) / 255)


def test_new_uvs_would_drop_the_base_colour_texture_and_are_refused_for_a_glb(capsys, tmp_path,
                                                                               colour_cube):
    line = refused(capsys, tmp_path, colour_cube, tmp_path / "out.glb", "--uv", "new", *QUICK)
    assert "--uv new" in line


@pytest.mark.parametrize("bad, said", [("nan", "NaN"), ("1.5", "[0, 1]")])
def test_uvs_that_are_nan_or_outside_the_unit_square_are_refused(capsys, tmp_path, bad, said):
    text = textured_obj(tmp_path, "colour.jpg").read_text()
    (tmp_path / "cube.obj").write_text(text.replace("vt 0.", f"vt {bad} 0.", 1))
    line = refused(capsys, tmp_path, tmp_path / "cube.obj", tmp_path / "out.glb", *QUICK)
    assert said in line


def test_a_batch_bakes_every_input(tmp_path, colour_cube):
    second = textured_obj(tmp_path, "colour.jpg", name="other")
    out = tmp_path / "out"
    assert main(["batch", str(colour_cube), str(second), "-o", str(out), "--bake",
                 "--workers", "1", *QUICK]) == 0
    assert {p.name for p in out.iterdir()} >= {"cube.glb", "other.glb"}
    for name in ("cube.glb", "other.glb"):
        occlusion = glb_json((out / name).read_bytes())["materials"][0]["occlusionTexture"]
        assert occlusion["texCoord"] == 0


def test_a_batch_bake_takes_the_measure(tmp_path, slab_obj):
    out = tmp_path / "out"
    assert main(["batch", str(slab_obj), "-o", str(out), "--bake", "--format", "png",
                 "--measure", "visibility", "--workers", "1", *QUICK]) == 0
    assert np.array_equal(png_levels((out / "slab.png").read_bytes(), "t"),
                          np.round(255 * expected_texture(slab_obj, measure="visibility"))
                          / 255)


def test_a_resumed_batch_of_png_textures_records_the_landed_ones(tmp_path, colour_cube):
    out = tmp_path / "out"
    argv = ["batch", str(colour_cube), "-o", str(out), "--bake", "--format", "png",
            "--workers", "1", *QUICK]
    assert main(argv) == 0
    (out / "vbao-batch.jsonl").unlink()     # the run killed between the texture and its record
    assert main([*argv, "--resume", "--json"]) == 0


@pytest.mark.parametrize("uv, lie_on", [
    ("keep", "overlapping or mirrored UVs"),
    ("new", "overlapping charts of xatlas's unwrap")])   # the UVs are ours, not the user's
def test_a_tiny_overlap_warns_with_its_share_never_as_zero(capsys, tmp_path, plain_obj,
                                                           monkeypatch, uv, lie_on):
    """A share of overlapping texels rounds to 3 significant digits, never to 0.00 %, in the
    warning and in the summary, which say whose UVs they are."""
    import vbao_mesh.cli.bake as bake_command
    monkeypatch.setattr(bake_command, "bake_one", lambda *args, **kwargs: dict(
        status="ok", overlap_share=6.69e-6, uv=uv, files=["out.glb"], faces=12,
        unseen_texels=0, seconds=1.0))
    assert main(["bake", str(plain_obj), str(tmp_path / "out.glb")]) == 0
    out, err = capsys.readouterr()
    assert err == (f"vbao: warning: 0.000669 % of the covered texels lie on {lie_on}, "
                   "each baked at its lowest face (--strict refuses them)\n")
    assert "overlapping UVs 0.000669 %," in out


def test_strict_takes_the_new_uvs_of_the_decimated_dragon(tmp_path, capsys):
    """`--strict --uv new` on the bundled dragon decimated to 1,000 faces at 256 x 256, where
    xatlas's first unwrap folds a chart over two texels: the repack leaves no texel in two
    UV triangles, so the bake succeeds with no warning and records an overlap share of 0."""
    from test_bake import decimated_dragon
    vertices, faces = decimated_dragon()
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces))
    meshset.save_current_mesh(str(tmp_path / "dragon.ply"))
    assert main(["bake", str(tmp_path / "dragon.ply"), str(tmp_path / "dragon.glb"),
                 "--uv", "new", "--strict", "--json", "--padding", "2", *QUICK,
                 "--size", "256"]) == 0
    out, err = capsys.readouterr()
    record = json.loads(out)
    assert err == "" and record["status"] == "ok" and record["overlap_share"] == 0
    assert (tmp_path / "dragon.glb").is_file()
