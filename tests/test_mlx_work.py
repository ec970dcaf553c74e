"""The work a script's stock step may ask for (docs/mlx.md, "Bounds on a step's work"): at most
1,000 passes over the mesh, 10,000 of anything per element, 1,024 threads and 100,000,000
elements (faces, vertices, samples, grid cells, texels) in all, estimated from the parameters
and, where the filter multiplies the current mesh, from it; refused before the step runs,
naming the parameter and the bound; `vbao script --no-limits` lifts the bounds. A step that
runs out of memory all the same says so, naming the step."""
import re
import subprocess
import sys

import numpy as np
import pymeshlab
import pytest

from vbao_mesh.meshlab import mlx, workload
from vbao_mesh.meshlab.legacy import python_parameter_name, today_filter_names, today_python_name
from vbao_mesh.meshlab.meshfile import default_mesh_path, load_meshset

LIFT = "; vbao script --no-limits lifts the bounds"


def script(*filters: str) -> str:
    return "<!DOCTYPE FilterScript>\n<FilterScript>" + "".join(filters) + "</FilterScript>"


def stock(name: str, **params: tuple[str, str]) -> str:
    return (f'<filter name="{name}">'
            + "".join(f'<Param name="{p}" type="{kind}" value="{value}"/>'
                      for p, (kind, value) in params.items()) + "</filter>")


MIDPOINT = "Subdivision Surfaces: Midpoint"


def midpoint(iterations: int) -> str:
    return stock(MIDPOINT, Iterations=("RichInt", str(iterations)),
                 Threshold=("RichAbsPerc", "0"))


def test_midpoint_subdivision_of_2_31_levels_is_refused_before_anything_runs():
    """It ran 6.6 s under a 2 GB limit and then said only "Failed to apply filter"."""
    with pytest.raises(ValueError) as error:
        mlx.parse_script(script(midpoint(2 ** 31 - 1)))
    assert str(error.value) == (
        f"step 1 ('{MIDPOINT}'): parameter 'Iterations' = 2147483647 asks for at least "
        "4^2147483647 = about 10^1292913985 faces (from one face; each level multiplies the "
        "faces by 4), beyond the bound of 100,000,000 elements" + LIFT)
    assert mlx.parse_script(script(midpoint(2 ** 31 - 1)), limits=False)[0].name == MIDPOINT


@pytest.mark.parametrize("name, params, message", [
    ("Laplacian Smooth", dict(stepSmoothNum=("RichInt", "1001")),
     "parameter 'stepSmoothNum' = 1001 asks for 1,001 passes over the mesh, beyond the bound "
     "of 1,000 passes"),
    ("Compute Ambient occlusion", dict(Rays=("RichInt", "10001")),
     "parameter 'Rays' = 10001 asks for 10,001 for each vertex, face, edge or sample, beyond "
     "the bound of 10,000"),
    ("Poisson-disk Sampling", dict(SampleNum=("RichInt", "100000001")),
     "parameter 'SampleNum' = 100000001 asks for 100,000,001 elements, beyond the bound of "
     "100,000,000 elements"),
    ("Noisy Isosurface", dict(Resolution=("RichInt", "465")),
     "parameter 'Resolution' = 465 asks for a grid of 465^3 = 100,544,625 elements, beyond the "
     "bound of 100,000,000 elements"),
    ("Sphere", dict(subdiv=("RichInt", "12")),
     "parameter 'subdiv' = 12 asks for 20 x 4^12 = 335,544,320 faces (each level multiplies "
     "the faces by 4), beyond the bound of 100,000,000 elements"),
    ("Surface Reconstruction: Screened Poisson", dict(threads=("RichInt", "2147483647")),
     "parameter 'threads' = 2147483647 asks for 2,147,483,647 threads, beyond the bound of "
     "1,024 threads"),
    ("Implicit Surface", dict(voxelSize=("RichFloat", "0.001")),
     "parameter 'voxelSize' = 0.001 asks for a grid of about 8,000,000,000 elements at that "
     "size, beyond the bound of 100,000,000 elements"),
])
def test_a_step_asking_for_work_beyond_a_bound_is_refused_naming_the_parameter(name, params,
                                                                               message):
    with pytest.raises(ValueError) as error:
        mlx.parse_script(script(stock(name, **params)))
    assert str(error.value) == f"step 1 ({name!r}): {message}{LIFT}"
    assert mlx.parse_script(script(stock(name, **params)), limits=False)[0].params


@pytest.mark.parametrize("step", [
    stock("Laplacian Smooth", stepSmoothNum=("RichInt", "1000")),
    stock("Compute Ambient occlusion", Rays=("RichInt", "10000")),
    stock("Noisy Isosurface", Resolution=("RichInt", "464")),
    stock("Sphere", subdiv=("RichInt", "11")),
    stock("Implicit Surface", voxelSize=("RichFloat", "0.01")),
    midpoint(13),
])
def test_work_at_its_bound_is_accepted(step):
    assert len(mlx.parse_script(script(step))) == 1


def test_a_subdivision_of_the_current_mesh_is_estimated_from_its_faces_before_it_runs():
    """The dragon's 10,000 faces: 6 levels make at most 40,960,000 faces, 7 levels 163,840,000;
    checked as the step begins, on the mesh the earlier steps left, before pymeshlab runs it."""
    meshset = load_meshset(default_mesh_path())
    with pytest.raises(ValueError) as error:
        mlx.run_script(meshset, mlx.parse_script(script(midpoint(7))))
    assert str(error.value) == (
        f"step 1 ('{MIDPOINT}'): parameter 'Iterations' = 7 asks for 10,000 x 4^7 = "
        "163,840,000 faces (from the current mesh's faces; each level multiplies the faces by "
        "4), beyond "
        "the bound of 100,000,000 elements" + LIFT)
    assert meshset.current_mesh().face_number() == 10000
    step = mlx.parse_script(script(midpoint(6)))[0]
    assert mlx.work_beyond_bounds(meshset, step) is None


def test_a_parameter_left_at_its_default_counts_too():
    """Midpoint subdivision's default is 3 levels: on a mesh of 1,620,000 faces that asks for
    103,680,000."""
    grid = np.stack(np.meshgrid(np.arange(901.0), np.arange(901.0)), -1).reshape(-1, 2)
    vertices = np.column_stack([grid, np.zeros(len(grid))])
    corner = (np.arange(900)[:, None] * 901 + np.arange(900)).ravel()
    faces = np.concatenate([np.column_stack([corner, corner + 1, corner + 902]),
                            np.column_stack([corner, corner + 902, corner + 901])])
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces))
    with pytest.raises(ValueError, match=re.escape(
            "parameter 'iterations' (its default) = 3 asks for 1,620,000 x 4^3 = 103,680,000 "
            "faces")):
        mlx.run_script(meshset, mlx.parse_script(script(stock(MIDPOINT))))
    assert meshset.current_mesh().face_number() == 1620000


def test_a_voxel_size_is_estimated_from_the_current_mesh():
    """Uniform Mesh Resampling's CellSize makes a grid over the current mesh's box: a
    thousandth of the dragon's size is a grid of about 10^9 cells."""
    meshset = load_meshset(default_mesh_path())
    size = meshset.current_mesh().bounding_box().diagonal() / 1000
    steps = mlx.parse_script(script(stock("Uniform Mesh Resampling",
                                          CellSize=("RichAbsPerc", f"{size:.9g}"))))
    with pytest.raises(ValueError, match=r"step 1 \('Uniform Mesh Resampling'\): parameter "
                                         r"'CellSize' = .* asks for a grid of about .* elements "
                                         r"at that size on the current mesh, beyond the bound"):
        mlx.run_script(meshset, steps)


def classified_parameters() -> dict[tuple[str, str], str]:
    """Every integer parameter of pymeshlab's filters that sets no amount of work, and why:
    mesh indices, seeds, bit depths, choices written as integers, caps on what is kept or
    removed, pixel margins; and those of filters a script may not run at all (they write
    files)."""
    why = {}
    meshes = ("target_mesh", "samples_mesh", "point_cloud", "coloredmesh", "vertexmesh",
              "targetmesh", "referencemesh", "sourcemesh", "basemesh", "controlmesh",
              "proxymesh", "measuremesh", "refmesh", "first_mesh", "second_mesh",
              "sampledmesh", "refinemesh")
    for method in pymeshlab.filter_list():
        for name, kind in mlx.stock_signature(method).items():
            if kind == "int" and name in meshes:
                why[method, name] = "a mesh index"
            elif kind == "int" and "seed" in name:
                why[method, name] = "a random seed"
    why.update({
        ("apply_color_noising_per_vertex", "noisebits"): "bits of noise in a byte",
        ("compute_texcoord_parametrization_harmonic", "harm_function"): "a choice",
        ("compute_texcoord_parametrization_triangle_trivial_per_wedge", "border"): "pixels",
        ("compute_texcoord_parametrization_and_texture_from_registered_rasters",
         "texturegutter"): "pixels",
        ("compute_texcoord_parametrization_from_registered_rasters", "texturegutter"): "pixels",
        ("meshing_close_holes", "maxholesize"): "a cap on the holes it closes",
        ("meshing_remove_connected_component_by_face_number", "mincomponentsize"):
            "a cap on the pieces it removes",
        ("raster_alignment_mutual_information", "backgroundweight"): "a weight",
        ("set_texture_per_mesh", "dummy_check_size"): "a checker's square, in pixels",
    })
    for name in ("node_faces", "top_node_faces", "tex_quality", "ram", "skiplevels"):
        why["nxs_build", name] = "writes a file (refused)"
    for name in ("vertex_bits", "luma_bits", "chroma_bits", "alpha_bits", "normal_bits"):
        why["nxs_compress", name] = "writes a file (refused)"
    return why


def test_every_integer_parameter_of_every_stock_filter_is_bounded_or_sets_no_work():
    """Read from pymeshlab's own signatures: a new filter or parameter fails here until it is
    bounded in workload.BOUNDS or listed above as no amount of work."""
    free = classified_parameters()
    unclassified = [(method, name) for method in pymeshlab.filter_list()
                    for name, kind in mlx.stock_signature(method).items()
                    if kind == "int" and (method, name) not in free
                    and name not in workload.BOUNDS.get(method, {})]
    assert unclassified == []
    assert not set(free) & {(m, p) for m, params in workload.BOUNDS.items() for p in params}


def test_every_bound_names_a_numeric_parameter_of_a_stock_filter_and_its_default_fits():
    """The table names only what pymeshlab has, and a step left at its defaults is never
    refused on a mesh of one face and unit size."""
    stock_filters = set(pymeshlab.filter_list())
    one_face = workload.MeshSize(faces=1, area=0.5, extent=(1.0, 1.0, 0.0))
    for method, params in workload.BOUNDS.items():
        assert method in stock_filters, method
        signature = mlx.stock_signature(method)
        for name in params:
            assert signature.get(name, "").startswith(("int", "float", "PercentageValue")), \
                (method, name)
        assert workload.excess(method, mlx.stock_defaults(method), one_face) is None, method


def test_the_table_covers_the_filters_named_in_todays_meshlab():
    """Each bounded filter is one a script can name (by its display name today)."""
    names = {today_python_name(name) for name in today_filter_names()}
    assert set(workload.BOUNDS) <= names


CHILD = """
import resource, sys
from vbao_mesh.cli.main import main
size = int(next(line for line in open("/proc/self/status") if line.startswith("VmSize"))
           .split()[1]) << 10
limit = size + (1 << 30)
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
sys.exit(main(sys.argv[1:]))
"""


def test_a_step_that_runs_out_of_memory_says_so_naming_the_step(tmp_path, monkeypatch, capsys):
    """Run in a child whose address space is capped at 1 GiB above what it holds once vbao is
    imported (RLIMIT_AS): 12 levels of midpoint subdivision of the dragon (at most 1.7e11
    faces), the bound lifted, run out of it within seconds. Without --no-limits the step is
    refused before anything runs."""
    (tmp_path / "big.mlx").write_text(script(midpoint(12)))
    command = [sys.executable, "-c", CHILD, "script", "big.mlx", str(default_mesh_path()),
               "out.ply", "--quiet"]
    run = subprocess.run([*command, "--no-limits"], capture_output=True, text=True,
                         cwd=tmp_path, timeout=300)
    assert (run.returncode, run.stderr) == (2, (
        f"vbao: error: big.mlx: step 1 ('{MIDPOINT}') ran out of memory (MeshLab: "
        "std::bad_alloc)\n"))
    from vbao_mesh.cli.main import main
    monkeypatch.chdir(tmp_path)
    assert main(command[3:]) == 2
    refused = capsys.readouterr().err
    assert refused.count("\n") == 1 and "'Iterations' = 12 asks for 10,000 x 4^12" in refused
    assert sorted(path.name for path in tmp_path.iterdir()) == ["big.mlx"]
