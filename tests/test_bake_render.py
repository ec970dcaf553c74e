"""`vbao render` draws a baked asset through its texture: each side of a cube whose chart holds
one grey level shows that level, from the .glb's occlusion texture or the .obj's texture,
without computing AO; a mesh with vertex colours (a `vbao ao` output) keeps drawing them."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import vbao_mesh.cli.pictures
from test_bake_files import charted_cube
from vbao_mesh.applications.views import parse_view, picture_camera, view_direction
from vbao_mesh.cli import main
from vbao_mesh.meshlab import baked
from vbao_mesh.pictures.render import rasterise

SIZE = (160, 120)
VIEW = "30,20"   # sees the sides +z, +x and +y


def side_levels() -> np.ndarray:
    """The grey level of side s's chart: (s + 1) / 8."""
    return (np.arange(6) + 1) / 8


def chart_texture(height: int = 48, width: int = 72) -> np.ndarray:
    """A texture (H, W) in which each cell of charted_cube's 3 x 2 atlas holds its side's
    level, row 0 the top (v = 1)."""
    rows, columns = np.mgrid[0:height, 0:width]
    cell_x = ((columns + 0.5) / width * 3).astype(int)
    cell_y = ((1.0 - (rows + 0.5) / height) * 2).astype(int)
    return side_levels()[cell_y * 3 + cell_x]


@pytest.fixture(autouse=True)
def no_ao_computed(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a baked asset is drawn from its texture, not computed")
    monkeypatch.setattr(vbao_mesh.cli.pictures, "computed", refuse)


def rendered(tmp_path, mesh_path) -> np.ndarray:
    picture = tmp_path / "picture.png"
    assert main(["render", str(mesh_path), str(picture), "--view", VIEW, "--size",
                 f"{SIZE[0]}x{SIZE[1]}", "--quiet"]) == 0
    return np.asarray(Image.open(picture).convert("RGB")).astype(np.float64) / 255.0


def side_of_each_pixel() -> np.ndarray:
    """The cube side (face // 2) each pixel of the picture sees, -1 for the background: from
    our own rasteriser at the render's camera."""
    vertices, faces, _ = charted_cube()
    direction = view_direction(parse_view(VIEW), None, None)
    fragments = rasterise(vertices, faces, picture_camera(vertices, faces, direction, SIZE))[0]
    return np.where(fragments.face >= 0, fragments.face // 2, -1)


@pytest.mark.parametrize("name", ["cube.glb", "cube.obj"])
def test_each_side_shows_its_own_charts_level(tmp_path, name):
    vertices, faces, uvs = charted_cube()
    mesh = baked.BakedMesh(vertices, faces, uvs, chart_texture(),
                           vertex_ao=np.full(len(vertices), 0.1))   # COLOR_0 says otherwise
    path = baked.write_baked(tmp_path / name, mesh)[-1]
    picture = rendered(tmp_path, path)
    sides = side_of_each_pixel()
    seen = sorted(set(np.unique(sides)) - {-1})
    assert seen == [1, 3, 5]           # +x, +y, +z
    for side in seen:
        inside = np.zeros_like(sides, dtype=bool)
        inside[2:-2, 2:-2] = True
        for shift in ((0, 1), (0, -1), (1, 0), (-1, 0), (2, 0), (0, 2), (-2, 0), (0, -2)):
            inside &= np.roll(sides, shift, axis=(0, 1)) == side   # 2 pixels off its edges
        assert inside.sum() > 50
        level = np.round(255 * side_levels()[side]) / 255
        assert np.allclose(picture[inside], level, atol=0.5 / 255), side


def test_a_mesh_with_vertex_colours_keeps_drawing_them_over_its_colour_texture(tmp_path):
    """A `vbao ao` output of a textured mesh holds the AO in its vertex colours."""
    vertices, faces, uvs = charted_cube()
    texture_path = tmp_path / "colour.png"
    Image.fromarray(np.full((8, 8, 3), 255, np.uint8)).save(texture_path)
    lines = ["mtllib cube.mtl", *(f"v {x} {y} {z} 0.2 0.2 0.2" for x, y, z in vertices),
             *(f"vt {u} {v}" for u, v in uvs.reshape(-1, 2)), "usemtl m",
             *(f"f {a + 1}/{3 * i + 1} {b + 1}/{3 * i + 2} {c + 1}/{3 * i + 3}"
               for i, (a, b, c) in enumerate(faces))]
    (tmp_path / "cube.obj").write_text("\n".join(lines) + "\n")
    (tmp_path / "cube.mtl").write_text("newmtl m\nmap_Kd colour.png\n")
    picture = rendered(tmp_path, tmp_path / "cube.obj")
    covered = side_of_each_pixel() >= 0
    assert np.allclose(picture[covered], 51 / 255, atol=1.5 / 255)   # 0.2 grey, not white
