"""The tones of the occlusion map (SPEC §5, docs/tone.md): each is monotone, blind to the mesh's
scale and face order, deterministic; the equalised tone keeps nearly open shapes open and
spreads the middle of real scans; linear with clip (0, 100) is the paper's literal map."""
import numpy as np
import pytest

import shapes
from conftest import PLATFORMS
import vbao_mesh
from vbao_mesh import cli
from vbao_mesh.engine.occlusion import (DEFAULT_TONE, TONES, occlusion_from_pmi,
                                        tied_within_tolerance)
from vbao_mesh.meshlab import mlx
from vbao_mesh.meshlab.meshfile import default_mesh_path, load_meshset, read_arrays

SMALL = dict(viewpoints=42, resolution=(320, 240))
# The open and real-mesh properties are the default's (162 views, where PMI's noise on a sphere
# stays far below the tone's width; at 42 views it does not), at a lower resolution to stay quick.
VIEWS = dict(viewpoints=162, resolution=(400, 300))
CLIPS = [(0, 100), (2, 98), (10, 60)]
H = 0.2  # bits: the equalised tone's width h (docs/conventions.md §5), stated, not read back


def distributions() -> dict[str, np.ndarray]:
    """PMI-like samples in bits: skewed with a long tail, two separated modes, a very narrow
    one (noise around 2 bits), ties, and some unseen faces (NaN)."""
    rng = np.random.default_rng(11)
    skewed = 1.0 + rng.gamma(2.0, 0.3, 4000)
    skewed[::9] = np.nan
    modes = np.concatenate([rng.normal(1.5, 0.05, 3000), rng.normal(3.0, 0.2, 500)])
    narrow = 2.0 + rng.normal(0, 0.004, 3000)
    ties = np.repeat([1.0, 1.25, 1.5, 4.0], 250)
    return {"skewed": skewed, "modes": modes, "narrow": narrow, "ties": ties}


@pytest.fixture(scope="module")
def dragon_pmi():
    """PMI of the bundled dragon (42 perspective views, 160 x 120, pixel centres alone): a real
    distribution with 66 unseen faces."""
    return vbao_mesh.compute(*read_arrays(default_mesh_path()), viewpoints=42,
                             resolution=(160, 120), subpixel=False, orthographic=False).pmi


@pytest.mark.parametrize("tone", TONES)
@pytest.mark.parametrize("clip", CLIPS)
@pytest.mark.parametrize("name", list(distributions()))
def test_more_pmi_is_never_lighter(tone, clip, name):
    pmi = distributions()[name]
    ao = occlusion_from_pmi(pmi, clip, tone)
    seen = np.isfinite(pmi)
    order = np.argsort(pmi[seen], kind="stable")
    assert (np.diff(ao[seen][order]) <= 0).all()
    assert ((0 <= ao) & (ao <= 1)).all() and (ao[~seen] == 0).all()


@pytest.mark.parametrize("tone", TONES)
def test_the_map_ignores_the_order_of_the_faces_and_is_the_same_on_every_run(tone, dragon_pmi):
    ao = occlusion_from_pmi(dragon_pmi, tone=tone)
    for seed in (1, 2):
        order = np.random.default_rng(seed).permutation(len(dragon_pmi))
        np.testing.assert_array_equal(occlusion_from_pmi(dragon_pmi[order], tone=tone), ao[order])
    np.testing.assert_array_equal(occlusion_from_pmi(dragon_pmi.copy(), tone=tone), ao)


@pytest.mark.parametrize("tone", TONES)
def test_the_map_ignores_the_scale_and_place_of_the_mesh(tone):
    """A power-of-two scale gives the same counts bit for bit (SPEC §3), hence the same map;
    any other scale and a move give the same map to within rounding of the PMI."""
    vertices, faces = read_arrays(default_mesh_path())
    base = vbao_mesh.compute(vertices, faces, **SMALL, tone=tone)
    exact = vbao_mesh.compute(vertices * 2.0 ** -20, faces, **SMALL, tone=tone)
    np.testing.assert_array_equal(exact.ao_face, base.ao_face)
    moved = vbao_mesh.compute(vertices * 3.7e3 + [1e4, -5.0, 2.0], faces, **SMALL, tone=tone)
    assert np.abs(moved.ao_vertex(2) - base.ao_vertex(2)).mean() < 2e-3


def test_linear_with_clip_0_100_is_the_papers_literal_map_bit_for_bit(dragon_pmi):
    """Of PMI with its rounding made equality: 9 of the dragon's faces are seen by one view
    each, so their PMI is -log p(v) whatever their count, and rounding alone (1.8e-15 bits)
    tells it from that of the other faces seen by that view alone."""
    ao = occlusion_from_pmi(dragon_pmi, (0, 100), "linear")
    seen = np.isfinite(dragon_pmi)
    x = tied_within_tolerance(dragon_pmi[seen])
    assert np.abs(x - dragon_pmi[seen]).max() < 1e-14 and (x != dragon_pmi[seen]).any()
    np.testing.assert_array_equal(ao[seen], 1 - (x - x.min()) / (x.max() - x.min()))
    assert (ao[~seen] == 0).all() and (~seen).any()


def test_equalised_follows_its_formula_and_moves_at_most_0_4_per_width(dragon_pmi):
    """T(x) = min(R(x), K(x - bottom)): R(x) = (S(x) - S(bottom)) / M, S(x) = sum_y
    Phi((x - y) / H), evaluated directly at a few faces (each value counts at the nearest point
    of a lattice h/16 fine, so within 0.4/32 and rounding), and K the bound of
    test_equalised_darkness_is_earned_in_bits; two faces d bits apart never differ by more than
    0.4 d / h; and it is continuous (no two faces of distinct PMI share a grey)."""
    from scipy.special import ndtr
    seen = np.isfinite(dragon_pmi)
    x = dragon_pmi[seen]
    bottom, top = np.percentile(x, [2, 98], method="inverted_cdf")
    ao = occlusion_from_pmi(dragon_pmi, (2, 98), "equalised")[seen]
    picks = np.linspace(0, len(x) - 1, 25).astype(int)
    for i in picks:
        at = np.clip(x[i], bottom, top)
        ranked = (ndtr((at - x) / H).sum() - ndtr((bottom - x) / H).sum()) / len(x)
        assert abs((1 - ao[i]) - min(ranked, earned(at - bottom))) <= 0.4 / 32 + 1e-9
    order = np.argsort(x)
    gaps = np.diff(np.clip(x[order], bottom, top))
    steps = np.abs(np.diff(ao[order]))
    assert (steps <= 0.4 * gaps / H + 1e-12).all()
    inside = (x > bottom) & (x < top)
    assert np.unique(ao[inside]).size == np.unique(x[inside]).size


def earned(d: np.ndarray) -> np.ndarray:
    """K(d): the most a face d bits above the low percentile may darken (conventions §5)."""
    return np.where(d <= H, d * d / (2 * H), d - H / 2) / (H * np.sqrt(2 * np.pi))


@pytest.mark.parametrize("name", list(distributions()))
def test_equalised_darkness_is_earned_in_bits(name):
    """Whatever the ranks, a face d <= h bits above the low percentile is at most 0.2 (d / h)^2
    dark (0.05 at a tenth of a bit), and one d > h above it at most 0.4 (d - h / 2) / h: the
    PMI of a nearly uniform mesh spans too few bits to paint it grey. Squeezed into a hundredth
    of their bits, where the ranks alone would climb faster, the darkness is K itself."""
    pmi = distributions()[name]
    seen = np.isfinite(pmi)
    for spread in (1.0, 0.1, 0.01):  # the same ranks squeezed into fewer bits
        squeezed = np.where(seen, pmi * spread, np.nan)
        ao = occlusion_from_pmi(squeezed, (2, 98), "equalised")[seen]
        x = tied_within_tolerance(squeezed[seen])  # squeezed, some are closer than 2^-30 bits
        bottom, top = np.percentile(x, [2, 98], method="inverted_cdf")
        d = np.clip(x, bottom, top) - bottom
        bound = np.where(d <= H, 0.2 * (d / H) ** 2, 0.4 * (d - H / 2) / H)
        assert (1 - ao <= bound + 1e-12).all()
        if spread == 0.01:
            np.testing.assert_allclose(1 - ao, earned(d), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("tone", TONES)
@pytest.mark.parametrize("shift", [-3.0, 5.0])
def test_the_map_depends_only_on_differences_of_pmi(tone, shift, dragon_pmi):
    """Adding the same number of bits to every face leaves the map as it was (to rounding)."""
    np.testing.assert_allclose(occlusion_from_pmi(dragon_pmi + shift, tone=tone),
                               occlusion_from_pmi(dragon_pmi, tone=tone), atol=1e-9)


def test_the_default_tone_is_equalised():
    assert DEFAULT_TONE == "equalised" and TONES == ("linear", "equalised")


def open_and_calm(vertices, faces) -> tuple[float, float]:
    """Share of vertices with AO >= 0.8 and the vertex AO's IQR, default tone, 2 passes."""
    ao = vbao_mesh.compute(vertices, faces, **VIEWS).ao_vertex(2)
    p25, p75 = np.percentile(ao, [25, 75])
    return (ao >= 0.8).mean(), p75 - p25


@pytest.mark.parametrize("shape", ["dented_sphere", "tiled_cube", "bumped_sheet"])
def test_a_dented_sphere_a_cube_and_a_gently_bumped_sheet_stay_open_and_calm(shape):
    """Their PMI differs from face to face by hundredths of a bit (the sheet's by up to 0.2
    bits between its 2nd and 95th percentiles): the default tone keeps at least 95 % of
    vertices at 0.8 or above with an IQR of at most 0.1 (the linear tone would stretch those
    differences over the grey range)."""
    vertices, faces = {"dented_sphere": shapes.dented_sphere, "tiled_cube": lambda:
                       shapes.tiled_cube(16), "bumped_sheet": shapes.bumped_sheet}[shape]()
    share, iqr = open_and_calm(vertices, faces)
    assert share >= 0.95 and iqr <= 0.1


def test_the_floor_of_a_deep_slot_is_darker_than_the_top_of_its_box():
    vertices, faces = shapes.slotted_box()
    ao = vbao_mesh.compute(vertices, faces, **VIEWS).ao_vertex(2)
    floor = (vertices[:, 2] < -0.85) & (np.abs(vertices[:, 0]) < 0.1 + 1e-9)
    top = np.isclose(vertices[:, 2], 0.5) & (np.abs(vertices[:, 0]) > 0.3)
    assert ao[floor].mean() < ao[top].mean() - 0.25


def test_the_inner_ring_of_a_torus_is_darker_than_its_outer_ring_under_the_default_views():
    """Minor/major 0.45: the inner ring faces the hole. Under the default orthographic views
    its mean vertex AO is 0.40 against the outer ring's 0.76; perspective views read it the
    other way (0.78 against 0.37): their PMI also measures nearness to the eyes
    (conventions §2)."""
    vertices, faces = shapes.torus()
    ao = vbao_mesh.compute(vertices, faces, **VIEWS).ao_vertex(2)
    axis_distance = np.hypot(vertices[:, 0], vertices[:, 1])
    assert ao[axis_distance < 0.8].mean() < ao[axis_distance > 1.2].mean() - 0.25


# Ray-traced formula-(8) AO of each shared scan (benchmarks/raytraced.py: 512 cosine-weighted
# rays a side from each barycentre, both sides, the open one taken), through the clip (2, 98)
# linearly, then the vertex transfer and 2 passes: (IQR, median) over the vertices faces use, as
# `benchmarks/tone.py` prints them in the bench environment (Open3D is no test dependency).
RAY_TRACED = {"beast.ply": (0.306, 0.846), "lucy.ply": (0.445, 0.650),
              "nefertiti.ply": (0.139, 0.953), "dragon.ply": (0.414, 0.617),
              "bunny.obj": (0.319, 0.868)}


@pytest.mark.parametrize("name", list(RAY_TRACED))
def test_the_default_map_is_as_legible_as_ray_traced_ao_on_every_real_scan(model_path, name):
    """SPEC §5: the default map's vertex AO (2 passes) has an IQR of at least the ray-traced
    AO's minus 0.05 and a median of at least its median minus 0.25 on each shared scan.
    Measured at 162 views of 400 x 300 to stay quick; the margins there are at least 0.03
    (beast's median: 0.625 against 0.596; 1280 x 960 gives 0.651, docs/tone.md)."""
    vertices, faces = read_arrays(model_path(name))
    ao = vbao_mesh.compute(vertices, faces, **VIEWS).ao_vertex(2)
    used = np.zeros(len(vertices), bool)
    used[faces.ravel()] = True
    p25, median, p75 = np.percentile(ao[used], [25, 50, 75])
    iqr, reference_median = RAY_TRACED[name]
    assert p75 - p25 >= iqr - 0.05 and median >= reference_median - 0.25


def test_the_filter_and_its_script_take_the_tone():
    meshset = load_meshset(default_mesh_path())
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(**SMALL, tone="linear", smoothing=0)
    vertices, faces = read_arrays(default_mesh_path())
    linear = vbao_mesh.compute(vertices, faces, **SMALL, tone="linear")
    np.testing.assert_allclose(meshset.current_mesh().vertex_scalar_array(), linear.ao_vertex(),
                               atol=1e-6)
    with pytest.raises(ValueError, match="tone must be one of 'linear', 'equalised'"):
        meshset.compute_scalar_by_viewpoint_ambient_occlusion(**SMALL, tone="rank")
    step = ('<FilterScript><filter name="Viewpoint-Based Ambient Occlusion">'
            '<Param name="tone" type="RichEnum" value="{}"/></filter></FilterScript>')
    assert mlx._our_options(mlx.parse_script(step.format(0))[0])["tone"] == "linear"
    assert mlx._our_options(mlx.parse_script(step.format(1))[0])["tone"] == "equalised"
    with pytest.raises(ValueError, match="'tone' is an index 0-1"):
        mlx.parse_script(step.format(2))


def test_the_command_line_takes_tone_and_refuses_an_unknown_one(capsys):
    with pytest.raises(SystemExit) as leaving:
        cli.main(["ao", "in.ply", "out.ply", "--tone", "rank"])
    error = capsys.readouterr().err
    assert leaving.value.code == 2 and error.count("\n") == 1 and "--tone" in error
    with pytest.raises(SystemExit) as leaving:
        cli.main(["views", "in.ply", "--tone", "linear"])
    assert leaving.value.code == 2
    assert "--tone does not apply to views" in capsys.readouterr().err


def test_stock_meshlab_shows_the_default_tone_from_the_vertex_quality_vbao_ao_writes(tmp_path):
    """A PLY written with the input's colours kept carries the default tone's AO as vertex
    quality; ao-to-vertex-colour.mlx, stock filters only, turns it into the grey that
    vertex_colour="grey" writes, within one level of 255 (MeshLab rounds where we floor)."""
    import pymeshlab
    from vbao_mesh.shipped import shipped_file
    grey = load_meshset(default_mesh_path())
    grey.compute_scalar_by_viewpoint_ambient_occlusion(**SMALL)
    kept = load_meshset(default_mesh_path())
    kept.compute_scalar_by_viewpoint_ambient_occlusion(**SMALL, vertex_colour="keep")
    kept.save_current_mesh(str(tmp_path / "kept.ply"))
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(tmp_path / "kept.ply"))
    meshset.load_filter_script(str(shipped_file("filters", "ao-to-vertex-colour.mlx")))
    meshset.apply_filter_script()
    difference = np.abs(meshset.current_mesh().vertex_color_matrix()
                        - grey.current_mesh().vertex_color_matrix())
    assert difference.max() <= 1.01 / 255


# Rounding is equality (conventions §5): PMI values within TOLERANCE bits of each other are one
# value for every tone. The tests state the tolerance, 2^-30 bits, rather than read it back.
TOLERANCE = 2.0 ** -30
SIGN_CHANGES = [np.diag(signs) for signs in np.array(np.meshgrid(*[[1.0, -1.0]] * 3)).T
                .reshape(-1, 3)]


def image_of(points: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """Index (K,) of each of `moved` (K, 3) among `points` (N, 3), bit for bit; -1 where none."""
    where = {point.tobytes(): i for i, point in enumerate(points)}
    return np.array([where.get(point.tobytes(), -1) for point in moved])


def face_image(vertices: np.ndarray, faces: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The face (F,) each face becomes under the linear map g (3, 3); -1 where it is none."""
    vertex = image_of(vertices, vertices @ g.T)
    where = {frozenset(face): i for i, face in enumerate(faces)}
    return np.array([-1 if (vertex[face] < 0).any() else where.get(frozenset(vertex[face]), -1)
                     for face in faces])


def square() -> tuple[np.ndarray, np.ndarray]:
    """A flat square of two triangles, centred at the origin in z = 0."""
    return (np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]),
            np.array([[0, 1, 2], [0, 2, 3]]))


@pytest.mark.parametrize("tone", TONES)
@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("shape, views", [("cube", 12), ("square", 42)])
def test_a_cube_and_a_flat_square_read_open_under_every_tone(shape, views, device, tone):
    """Their faces see the sphere alike: the inversion x -> -x maps the viewpoint sphere to
    itself bit for bit, and the square's two triangles, or the cube's opposite ones, to each
    other; at 12 views the cube's other symmetries hold too (its 12 faces' counts are the same
    up to the views' order). So their PMI differs by rounding alone (about 1e-15 bits, from the
    views' order in each face's sums), and every face is open. Today's linear tone stretched
    that rounding to AO 0 and 1. (At 42 views and more the cube's two triangles of a side get
    counts a few pixels apart, through the up-vector rule and the diagonal: a real difference
    of 1e-4 bits, which the linear tone shows.)"""
    vertices, faces = shapes.cube() if shape == "cube" else square()
    result = vbao_mesh.compute(vertices, faces, viewpoints=views, resolution=(64, 48),
                               tone=tone, device=device, keep_counts=True)
    counts = result.counts().toarray()
    np.testing.assert_array_equal(np.sort(counts, axis=0), np.sort(counts[:, [0]], axis=0)
                                  .repeat(len(faces), axis=1))
    np.testing.assert_array_equal(result.ao_face, 1.0)


@pytest.mark.parametrize("tone", TONES)
@pytest.mark.parametrize("device", PLATFORMS)
def test_an_icosphere_s_symmetric_faces_get_the_same_ao(device, tone):
    """Of the icosahedral group's 120 symmetries, the 8 changes of the coordinates' signs map
    the viewpoint sphere and the level-2 icosphere (aligned with it) to themselves bit for bit:
    negation is exact, where a rotation that permutes the coordinates moves points by an ulp.
    Under each of them the counts are the same, view for view (asserted here: the cameras' up
    vector, +Y or +Z near the poles, turns or mirrors some images, and no pixel moves), so each
    face and its image have the same channel and, their PMI equal but for rounding, the same
    AO, bit for bit. (The 3-fold rotations do not hold: their images turn against the pixel
    grid, and the counts differ by pixels, PMI by up to 0.04 bits at 42 views of 160 x 120.)"""
    vertices, faces = shapes.icosphere(2)
    views = vbao_mesh.engine.sphere.viewpoint_directions(42)
    result = vbao_mesh.compute(vertices, faces, viewpoints=42, resolution=(160, 120),
                               tone=tone, device=device, keep_counts=True)
    counts = result.counts().toarray()
    rounding = 0.0
    for g in SIGN_CHANGES:
        view, face = image_of(views, views @ g.T), face_image(vertices, faces, g)
        assert (view >= 0).all() and (face >= 0).all()
        np.testing.assert_array_equal(counts[view][:, face], counts)
        rounding = max(rounding, np.abs(result.pmi[face] - result.pmi).max())
        np.testing.assert_array_equal(result.ao_face[face], result.ao_face)
    assert rounding < TOLERANCE


@pytest.mark.parametrize("tone", TONES)
def test_a_cube_s_faces_permuted_give_the_permuted_ao(tone):
    """At 42 views the cube's PMI holds real differences (1e-4 bits) and values equal but for
    rounding (the opposite faces): whichever order the faces come in, each face gets the same
    AO, bit for bit, so the values taken as equal do not depend on the order."""
    vertices, faces = shapes.cube()
    base = vbao_mesh.compute(vertices, faces, viewpoints=42, resolution=(64, 48), tone=tone)
    for seed in (1, 2, 3):
        order = np.random.default_rng(seed).permutation(len(faces))
        permuted = vbao_mesh.compute(vertices, faces[order], viewpoints=42, resolution=(64, 48),
                                     tone=tone)
        np.testing.assert_array_equal(permuted.ao_face, base.ao_face[order])


def jittered(values: np.ndarray, width: float, seed: int = 5) -> np.ndarray:
    """Each of `values` moved by a random amount in (-width, width) bits."""
    return values + np.random.default_rng(seed).uniform(-width, width, len(values))


@pytest.mark.parametrize("tone", TONES)
@pytest.mark.parametrize("clip", CLIPS)
@pytest.mark.parametrize("name", list(distributions()))
def test_values_closer_than_the_tolerance_get_the_same_ao(name, clip, tone):
    """Each value twice, the copy moved by less than half the tolerance: both get the same AO,
    bit for bit, and the map is that of the values alone to within rounding."""
    pmi = distributions()[name]
    twice = np.concatenate([pmi, jittered(pmi, TOLERANCE / 2)])
    ao = occlusion_from_pmi(twice, clip, tone)
    np.testing.assert_array_equal(ao[len(pmi):], ao[:len(pmi)])
    np.testing.assert_allclose(ao[:len(pmi)], occlusion_from_pmi(pmi, clip, tone), atol=1e-6)


@pytest.mark.parametrize("tone", TONES)
def test_equality_within_the_tolerance_is_transitive_and_goes_no_further(tone):
    """Values each within the tolerance of the next are one value (a, b within it and b, c
    within it make a = c), however far the chain reaches; values 2 tolerances apart, with no
    value between, stay two."""
    chain = np.array([1.0, 1.0 + 0.9 * TOLERANCE, 1.0 + 1.8 * TOLERANCE, 2.0, np.nan])
    np.testing.assert_array_equal(occlusion_from_pmi(chain, (0, 100), tone)[:3], 1.0)
    apart = occlusion_from_pmi(np.array([1.0, 1.0 + 2 * TOLERANCE]), (0, 100), "linear")
    np.testing.assert_array_equal(apart, [1.0, 0.0])


@pytest.mark.parametrize("tone", TONES)
def test_a_clip_whose_percentiles_are_within_the_tolerance_leaves_every_seen_face_open(tone):
    """Nine faces in ten at 1 bit but for rounding, the rest well above: the 2nd and 90th
    percentiles are equal to rounding, and every seen face gets 1, unseen ones 0."""
    pmi = np.concatenate([jittered(np.ones(900), 1e-13), np.linspace(2.0, 3.0, 100),
                          [np.nan]])
    ao = occlusion_from_pmi(pmi, (2, 90), tone)
    np.testing.assert_array_equal(ao, np.r_[np.ones(1000), 0.0])
