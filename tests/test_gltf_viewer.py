"""A real glTF client sees the AO of our .glb: three.js r111's GLTFLoader in headless Chromium
(tests/browser.py) renders it, and the screenshot shows the texture where our own renderer
(vbao_mesh.pictures) puts it. The texture is one the test makes (dark along a crease, with a
spot inside one face, which no vertex value can hold): a round trip of the writer and of a
viewer, not of the bake.

Also the caveat docs/bake.md states: glTF's occlusion darkens only indirect light, so under a
direct light alone the occlusion texture shows nothing, and COLOR_0 (--into base-colour) does."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

import vbao_mesh
import browser, shapes
from conftest import on_ci
from vbao_mesh.applications.views import picture_camera
from vbao_mesh.meshlab import baked
from vbao_mesh.pictures.render import rasterise
from vbao_mesh.pictures.textured import pixel_uvs, textured

SIZE = (480, 360)
VIEW = np.array([0.35, 0.55, 1.0]) / np.linalg.norm([0.35, 0.55, 1.0])
SPOT = np.array([0.3, 0.0, 0.2])   # a dark spot on the floor, inside one face
FLOOR = (0, 1)                      # the floor's faces in `crease`

if (why := browser.missing()) is not None:
    if on_ci():
        raise RuntimeError(f"CI needs the real glTF client: {why}")
    pytest.skip(why, allow_module_level=True)


def crease() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A floor y = 0 (x, z in [-1, 1]) and a wall z = -1 (y in [0, 2]) meeting at a right
    angle, two triangles each; UVs: the floor below v = 0.5 and the wall above, the crease at
    v = 0.5, u = (x + 1) / 2."""
    vertices = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1],
                         [-1, 2, -1], [1, 2, -1]], dtype=np.float64)
    faces = np.array([[0, 2, 1], [0, 3, 2], [0, 1, 5], [0, 5, 4]])
    floor_v = 0.5 - 0.25 * (vertices[:, 2] + 1.0)
    wall_v = 0.5 + 0.25 * vertices[:, 1]
    u = (vertices[:, 0] + 1.0) / 2.0
    on_floor = np.array([True, True, False, False])
    v = np.where(on_floor[:, None], floor_v[faces], wall_v[faces])
    uvs = np.stack([u[faces], v], axis=-1)
    return vertices, faces, uvs


def made_texture(size: int = 256) -> np.ndarray:
    """AO (size, size), row 0 the top: dark along the crease (v = 0.5), open far from it, and a
    dark spot on the floor around SPOT."""
    v, u = np.mgrid[0:size, 0:size]
    u, v = (u + 0.5) / size, 1.0 - (v + 0.5) / size
    ao = 1.0 - 0.8 * np.exp(-np.abs(v - 0.5) / 0.06)
    spot = np.hypot(u - (SPOT[0] + 1) / 2, v - (0.5 - 0.25 * (SPOT[2] + 1)))
    return ao * (1.0 - 0.7 * np.exp(-(spot / 0.04) ** 2))


def vertex_ao(vertices: np.ndarray) -> np.ndarray:
    """Per-vertex AO for COLOR_0: 0.25 on the crease, 1 at the far edges."""
    return np.where((vertices[:, 2] == -1) & (vertices[:, 1] == 0), 0.25, 1.0)


CREASE_SHOTS = {"ambient": ("occlusion", 1.0, 0.0),   # name: into, ambient, directional
                "direct": ("occlusion", 0.0, 1.0), "colour": ("base-colour", 0.0, 1.0)}


@pytest.fixture(scope="module")
def crease_shots(tmp_path_factory) -> dict[str, tuple[np.ndarray, dict]]:
    """Per name of CREASE_SHOTS, three.js's picture of the crease's .glb written with its
    `into`, under its lights (RGB in [0, 1], (H, W, 3)), and what its loader made of the
    material: all from one browser run (a browser start is most of a picture's time)."""
    folder = tmp_path_factory.mktemp("gltf")
    vertices, faces, uvs = crease()
    mesh = baked.BakedMesh(vertices, faces, uvs, made_texture(), vertex_ao=vertex_ao(vertices))
    camera = picture_camera(vertices, faces, VIEW, SIZE)
    up = camera.frames()[1][0]
    scenes = [browser.scene(baked.write_baked(folder / f"{name}.glb", mesh, into=into)[0]
                            .read_bytes(), eye=camera.eyes[0], target=camera.target, up=up,
                            fovy=camera.fovy, size=SIZE, ambient=ambient, directional=directional)
              for name, (into, ambient, directional) in CREASE_SHOTS.items()]
    shots = dict(zip(CREASE_SHOTS, browser.screenshots(scenes)))
    for name, (shot, _) in shots.items():
        Image.fromarray(shot).save(folder / f"{name}.png")   # kept for a person to look at
    return {name: (shot.astype(np.float64) / 255.0, found) for name, (shot, found) in shots.items()}


def shoot(crease_shots: dict, name: str):
    """The picture named `name` in `crease_shots` and what its loader made of the material,
    and from our renderer at the same camera: the texture seen at each pixel (NaN off the
    mesh), each pixel's v, the pixels well inside the mesh (3 pixels off its outline) and those
    well inside the floor."""
    vertices, faces, uvs = crease()
    camera = picture_camera(vertices, faces, VIEW, SIZE)
    fragments = rasterise(vertices, faces, camera)[0]
    ours = fragments.on_grid(textured(fragments, uvs, made_texture()), np.nan)
    v = fragments.on_grid(pixel_uvs(fragments, uvs)[:, 1], np.nan)
    inner = ndimage.binary_erosion(fragments.covered, iterations=3)
    floor = ndimage.binary_erosion(np.isin(fragments.face, FLOOR), iterations=3)
    return *crease_shots[name], ours, v, inner, floor


def test_three_js_shows_the_occlusion_texture_where_our_render_puts_it(crease_shots):
    shot, found, ours, _, inner, _ = shoot(crease_shots, "ambient")
    assert shot.shape == (SIZE[1], SIZE[0], 3)
    # r111 reads the aoMap through uv2, which its loader copied from TEXCOORD_0
    assert found["aoMap"] and found["uv2"] and found["material"] == "MeshStandardMaterial"
    assert not found["vertexColors"]                       # no COLOR_0 with --into occlusion
    grey = shot[..., 0]
    assert np.allclose(shot[..., 0], shot[..., 1], atol=2 / 255)   # grey: AO, white albedo
    theirs, ours = grey[inner], ours[inner]
    assert inner.sum() > 0.2 * inner.size
    # under an ambient light of 1 and a white diffuse surface, r111 outputs albedo x AO
    assert np.corrcoef(theirs, ours)[0, 1] > 0.97
    assert np.abs(theirs - ours).mean() < 0.04
    dark, light = ours < np.quantile(ours, 0.1), ours > np.quantile(ours, 0.9)
    assert theirs[dark].mean() < theirs[light].mean() - 0.4  # the crease darker than open faces


def test_the_spot_inside_a_face_shows_in_three_js_where_our_render_puts_it(crease_shots):
    shot, _, ours, v, _, floor = shoot(crease_shots, "ambient")
    spot = floor & (v < 0.35) & (ours < 0.5)     # far from the crease, dark: the spot
    assert 20 < spot.sum() < 0.05 * floor.sum()
    open_floor = floor & (v < 0.35) & (ours > 0.9)
    theirs = shot[..., 0]
    assert theirs[spot].mean() < theirs[open_floor].mean() - 0.3


def test_under_a_direct_light_alone_the_occlusion_texture_shows_nothing(crease_shots):
    shot, found, ours, _, _, floor = shoot(crease_shots, "direct")
    assert found["aoMap"]
    lit = shot[..., 0][floor]
    # one flat face under one directional light: one shade, whatever the texture says
    assert lit.max() - lit.min() < 3 / 255
    assert ours[floor].max() - ours[floor].min() > 0.6     # which says a lot


def test_with_into_base_colour_the_vertex_ao_darkens_the_crease_under_a_direct_light(
        crease_shots):
    shot, found, _, v, _, floor = shoot(crease_shots, "colour")
    assert found["vertexColors"] and not found["aoMap"]
    lit = shot[..., 0]
    near, far = floor & (v > 0.45), floor & (v < 0.05)   # v = 0.5 on the crease
    assert lit[near].mean() < lit[far].mean() - 0.1


def test_a_real_bake_shows_its_contact_shadow_in_three_js_where_our_render_puts_it(tmp_path):
    """vbao_mesh.bake of a box on a ground of two triangles (new UVs from xatlas), written as
    a .glb: three.js's picture follows our render of the same texture; the box's sides, in
    the crease with the ground, are darker than the open ground, and the ground beside the box
    darker than the ground far from it, in both (the equalised tone keeps that shadow light:
    a few hundredths)."""
    vertices, faces = shapes.box_on_ground()
    result = vbao_mesh.bake(vertices, faces, size=128, viewpoints=42, resolution=(160, 120))
    mesh = baked.BakedMesh(vertices, faces, result.uvs, result.texture)
    glb = baked.write_baked(tmp_path / "box.glb", mesh, into="occlusion")[0].read_bytes()
    direction = np.array([0.5, 0.6, 1.0]) / np.linalg.norm([0.5, 0.6, 1.0])
    camera = picture_camera(vertices, faces, direction, SIZE)
    up = camera.frames()[1][0]
    [(shot, found)] = browser.screenshots([browser.scene(
        glb, eye=camera.eyes[0], target=camera.target, up=up, fovy=camera.fovy, size=SIZE,
        ambient=1.0)])
    Image.fromarray(shot).save(tmp_path / "box.png")
    fragments = rasterise(vertices, faces, camera)[0]
    ours = fragments.on_grid(textured(fragments, result.uvs, result.texture), np.nan)
    inner = ndimage.binary_erosion(fragments.covered, iterations=3)
    theirs = shot[..., 0].astype(np.float64) / 255
    assert np.corrcoef(theirs[inner], ours[inner])[0, 1] > 0.95
    # the ground's pixels by their distance to the box
    ground = ndimage.binary_erosion(np.isin(fragments.face, (0, 1)), iterations=3)
    points = fragments.on_grid(np.einsum("pk,pkc->pc", fragments.weights,
                                         vertices[fragments.corners]), np.nan)
    gap = np.max(np.abs(np.nan_to_num(points[..., [0, 2]])) - 0.5, axis=-1)
    near, far = ground & (gap < 0.15), ground & (gap > 1.5)
    sides = ndimage.binary_erosion(np.isin(fragments.face, range(2, 10)), iterations=3)
    assert near.sum() > 50 and far.sum() > 50 and sides.sum() > 50
    for picture in (ours, theirs):   # our render says where; three.js shows it there
        assert picture[sides].mean() < picture[far].mean() - 0.2
        assert picture[near].mean() < picture[far].mean() - 0.02
