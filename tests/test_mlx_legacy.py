"""Scripts written by older MeshLabs (1.3.3 to 2023.12): old names mapped, dropped parameters
warned about, point clouds that a step makes a surface of, and every step and mesh index checked
before any step runs. The scripts here are written for these tests in each release's style."""
import subprocess
import sys

import numpy as np
import pymeshlab
import pytest

from vbao_mesh.meshlab import legacy, mlx
from vbao_mesh.meshlab.meshfile import default_mesh_path, load_meshset


def script(*filters: str) -> str:
    return "<!DOCTYPE FilterScript>\n<FilterScript>\n" + "\n".join(filters) + "\n</FilterScript>\n"


def v133(name: str, **params: tuple[str, str]) -> str:
    """A step as MeshLab 1.3.3 wrote it: type, value, name."""
    return (f' <filter name="{name}">\n'
            + "".join(f'  <Param type="{kind}" value="{value}" name="{pname}"/>\n'
                      for pname, (kind, value) in params.items()) + " </filter>")


def v2016(name: str, **params: tuple[str, str]) -> str:
    """A step as MeshLab 2016.12 wrote it: with a description and a tooltip."""
    return (f' <filter name="{name}">\n'
            + "".join(f'  <Param description="{pname}" type="{kind}" value="{value}" '
                      f'tooltip="" name="{pname}"/>\n'
                      for pname, (kind, value) in params.items()) + " </filter>")


def v2020_xml(name: str, **params: str) -> str:
    """A step of an XML-described filter as MeshLab 2020 wrote it: untyped <xmlparam>s."""
    return (f' <xmlfilter name="{name}">\n'
            + "".join(f'  <xmlparam value="{value}" name="{pname}"/>\n'
                      for pname, value in params.items()) + " </xmlfilter>")


def v2022(name: str, **params: tuple[str, str]) -> str:
    """A step as MeshLab 2022.02 wrote it: name first, isxmlparam, tooltip."""
    return (f' <filter name="{name}">\n'
            + "".join(f'  <Param name="{pname}" value="{value}" isxmlparam="0" type="{kind}" '
                      f'description="{pname}" tooltip=""/>\n'
                      for pname, (kind, value) in params.items()) + " </filter>")


OURS = v2022(mlx.FILTER_NAME, viewpoints=("RichInt", "12"), width=("RichInt", "64"),
             height=("RichInt", "48"))


def dragon() -> pymeshlab.MeshSet:
    return load_meshset(default_mesh_path())


def vertices(meshset: pymeshlab.MeshSet) -> np.ndarray:
    return meshset.current_mesh().vertex_matrix().copy()


def test_the_table_was_read_from_meshlab_releases_and_names_only_what_pymeshlab_has():
    """Every successor in the table is a filter of the installed pymeshlab (or a MeshSet
    method), and every renamed parameter is one of that filter's parameters."""
    table = legacy._table()
    assert len(table["filters"]) >= 60 and len(table["today"]) >= 250
    for release in ("v2016.12", "Meshlab-2020.12", "MeshLab-2022.02", "MeshLab-2023.12"):
        assert release in table["made_from"]
    stock = set(pymeshlab.filter_list())
    for old in table["filters"]:
        entry = legacy.legacy_filter(old)
        if entry.meshset:
            assert hasattr(pymeshlab.MeshSet, entry.meshset), old
        elif not entry.noop:
            assert entry.python in stock, old
            signature = mlx.stock_signature(entry.python)
            for new in [*entry.renamed.values(), *entry.fixed]:
                assert legacy.python_parameter_name(new) in signature, (old, new)
            assert all(legacy.today_python_name(name) in stock for name in entry.choices.values())


@pytest.mark.parametrize("old, today", [
    ("Remove Duplicated Vertex", "Remove Duplicate Vertices"),
    ("Remove Unreferenced Vertex", "Remove Unreferenced Vertices"),
    ("Quadric Edge Collapse Decimation", "Simplification: Quadric Edge Collapse Decimation"),
    ("Remove Faces from Non Manifold Edges", "Repair non Manifold Edges"),
    ("Repair non Manifold Edges by removing faces", "Repair non Manifold Edges"),
    ("Surface Reconstruction: Poisson", "Surface Reconstruction: Screened Poisson"),
    ("Screened Poisson Surface Reconstruction", "Surface Reconstruction: Screened Poisson"),
    ("Transform: Move, Translate, Center", "Transform: Translate, Center, set Origin"),
    ("Transform: Scale", "Transform: Scale, Normalize"),
    ("Select Faces by Vertex Quality", "Select by Vertex Quality"),
])
def test_renamed_filters_are_mapped_to_todays_name(old, today):
    steps = mlx.parse_script(script(v133(old)))
    assert steps[0].name == today and steps[0].old_name == old and not steps[0].notes
    assert f"step 1 ({old!r}, today {today!r})" == steps[0].where()


def test_a_meshlab_1_3_3_cleaning_script_gives_what_todays_filters_give():
    """Old names and parameters (TargetFaceNum, ToAll) run as today's filters with the same
    values; the removed Compact filters are skipped with a note each."""
    text = script(v133("Remove Duplicated Vertex"), v133("Remove Unreferenced Vertex"),
                  v133("Compact vertices"), v133("Compact faces"),
                  v133("Remove Faces from Non Manifold Edges"),
                  v133("Quadric Edge Collapse Decimation", TargetFaceNum=("RichInt", "4000"),
                       PreserveNormal=("RichBool", "true")),
                  v133("Transform: Rotate", rotAxis=("RichEnum", "1"),
                       angle=("RichDynamicFloat", "30"), ToAll=("RichBool", "false")))
    steps = mlx.parse_script(text)
    assert [len(step.notes) for step in steps] == [0, 0, 1, 1, 0, 0, 0]
    assert "skipped" in steps[2].notes[0] and "step 3 ('Compact vertices')" in steps[2].notes[0]
    assert "allLayers" in steps[6].params and "ToAll" not in steps[6].params
    assert steps[4].params["method"] == ("RichEnum", "0")
    scripted = dragon()
    mlx.run_script(scripted, steps)
    direct = dragon()
    direct.meshing_remove_duplicate_vertices()
    direct.meshing_remove_unreferenced_vertices()
    direct.meshing_repair_non_manifold_edges(method="Remove Faces")
    direct.meshing_decimation_quadric_edge_collapse(targetfacenum=4000, preservenormal=True)
    direct.compute_matrix_from_rotation(rotaxis="Y axis", angle=30, alllayers=False)
    assert scripted.current_mesh().face_number() == direct.current_mesh().face_number() == 4000
    np.testing.assert_array_equal(vertices(scripted), vertices(direct))


def test_a_2022_taubin_lambda_and_a_2016_scale_with_today_names_run():
    """`lambda` is a Python keyword (pymeshlab's lambda_); the parameter is no unknown one."""
    text = script(v2022("Taubin Smooth", **{"lambda": ("RichFloat", "0.6"),
                                          "mu": ("RichFloat", "-0.62"),
                                          "stepSmoothNum": ("RichInt", "3")}),
                  v2016("Transform: Scale, Normalize", axisX=("RichFloat", "2"),
                        uniformFlag=("RichBool", "true"), allLayers=("RichBool", "false")))
    scripted = dragon()
    mlx.run_script(scripted, mlx.parse_script(text))
    direct = dragon()
    direct.apply_coord_taubin_smoothing(lambda_=0.6, mu=-0.62, stepsmoothnum=3)
    direct.compute_matrix_from_scaling_or_normalization(axisx=2, uniformflag=True)
    np.testing.assert_allclose(vertices(scripted), vertices(direct), rtol=0, atol=0)


def test_parameters_other_tools_named_by_their_label_are_mapped_silently():
    steps = mlx.parse_script(script(v133("Transform: Align to Principal Axis",
                                         UseVertex=("RichBool", "true"),
                                         FreezeMatrix=("RichBool", "true"))))
    assert set(steps[0].params) == {"pointsFlag", "Freeze"} and not steps[0].notes


def test_a_dropped_parameter_at_its_old_default_is_a_warning_and_the_step_runs():
    text = script(v133("Convex Hull", reorient=("RichBool", "false")))
    steps = mlx.parse_script(text)
    assert steps[0].notes == ("step 1 ('Convex Hull'): parameter 'reorient' no longer exists "
                              "(last in MeshLab 1.3.3 (master 2014-04-08) .. v2016.12) and has "
                              "no successor; the step runs without it",)
    meshset = dragon()
    mlx.run_script(meshset, steps)
    assert meshset.mesh_number() == 2 and meshset.current_mesh().face_number() > 0
    with pytest.raises(ValueError, match="'reorient' no longer exists .*--strict"):
        mlx.parse_script(text, strict=True)
    with pytest.raises(ValueError, match=r"step 1 \('Compact faces'\): refused \(--strict\)"):
        mlx.parse_script(script(v133("Compact faces")), strict=True)


def test_a_dropped_parameter_whose_value_would_change_the_result_is_an_error_saying_so():
    with pytest.raises(ValueError, match=r"step 1 \('Transform: Move, Translate, Center', "
                                         r"today .*\): parameter 'centerFlag' = 'true' asks for "
                                         r"something today's filter cannot do"):
        mlx.parse_script(script(v133("Transform: Move, Translate, Center",
                                     centerFlag=("RichBool", "true"))))


def test_an_xmlfilter_screened_poisson_of_2020_is_mapped_and_typed():
    steps = mlx.parse_script(script(v2020_xml("Screened Poisson Surface Reconstruction",
                                              depth="6", preClean="true", scale="1.1")))
    assert steps[0].name == "Surface Reconstruction: Screened Poisson"
    assert steps[0].params == {"depth": ("RichInt", "6"), "preClean": ("RichBool", "true"),
                               "scale": ("RichFloat", "1.1")}


def sphere_points(path, count=3000):
    """An ASCII PLY point cloud on the unit sphere, with outward normals (Fibonacci spiral)."""
    k = np.arange(count) + 0.5
    z, phi = 1 - 2 * k / count, np.pi * (1 + 5 ** 0.5) * k
    r = np.sqrt(1 - z * z)
    points = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    header = (f"ply\nformat ascii 1.0\nelement vertex {count}\nproperty float x\n"
              "property float y\nproperty float z\nproperty float nx\nproperty float ny\n"
              "property float nz\nend_header\n")
    path.write_text(header + "".join(f"{p[0]:.6f} {p[1]:.6f} {p[2]:.6f} "
                                     f"{p[0]:.6f} {p[1]:.6f} {p[2]:.6f}\n" for p in points))
    return path


def vbao_script(*args, cwd):
    return subprocess.run([sys.executable, "-m", "vbao_mesh", "script", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


def test_points_then_poisson_then_our_filter_run_in_one_script(tmp_path):
    points = sphere_points(tmp_path / "points.ply")
    (tmp_path / "scan.mlx").write_text(script(
        v2022("Surface Reconstruction: Screened Poisson", depth=("RichInt", "5"),
              threads=("RichInt", "1")), OURS))
    run = vbao_script("scan.mlx", points, "out.ply", "--quiet", cwd=tmp_path)
    assert run.returncode == 0 and run.stderr == "", run.stderr
    result = pymeshlab.MeshSet()
    result.load_new_mesh(str(tmp_path / "out.ply"))
    assert result.current_mesh().face_number() > 1000
    assert result.current_mesh().has_face_scalar()


def test_the_old_poisson_maps_its_parameters_and_warns_once_for_each_dropped_one():
    steps = mlx.parse_script(script(v133(
        "Surface Reconstruction: Poisson", OctDepth=("RichInt", "5"),
        SolverDivide=("RichInt", "8"), SamplesPerNode=("RichFloat", "1.5"),
        Offset=("RichFloat", "1"))))
    assert steps[0].params == {"depth": ("RichInt", "5"), "samplesPerNode": ("RichFloat", "1.5")}
    assert [note.split(": parameter ")[1].split()[0] for note in steps[0].notes] == \
        ["'SolverDivide'", "'Offset'"]
    assert all(note.startswith("step 1 ('Surface Reconstruction: Poisson', today 'Surface "
                               "Reconstruction: Screened Poisson')") for note in steps[0].notes)
    with pytest.raises(ValueError, match="'Offset' = '0.8' asks for something"):
        mlx.parse_script(script(v133("Surface Reconstruction: Poisson",
                                     Offset=("RichFloat", "0.8"))))


def test_ball_pivoting_makes_faces_on_the_point_cloud_it_runs_on(tmp_path):
    points = load_meshset(sphere_points(tmp_path / "points.ply", count=200), points=True)
    mlx.check_layers(points, mlx.parse_script(script(
        v2016("Surface Reconstruction: Ball Pivoting"), OURS)))
    with pytest.raises(ValueError, match="step 2 .*mesh 0 has no faces"):
        mlx.check_layers(points, mlx.parse_script(script(v2016("Select All"), OURS)))


def test_points_that_no_step_makes_a_surface_of_are_refused_before_any_step_runs(tmp_path):
    points = sphere_points(tmp_path / "points.ply", count=200)
    scaled = v133("Transform: Scale", axisX=("RichFloat", "2"), uniformFlag=("RichBool", "true"))
    meshset = load_meshset(points, points=True)
    before = vertices(meshset)
    steps = mlx.parse_script(script(scaled, OURS))
    with pytest.raises(ValueError, match=r"step 2 \('Viewpoint-Based Ambient Occlusion'\): "
                                         r"mesh 0 has no faces at this step"):
        mlx.run_script(meshset, steps)
    np.testing.assert_array_equal(vertices(meshset), before)
    sampled = v2022("Poisson-disk Sampling", samplenum=("RichInt", "100"))
    with pytest.raises(ValueError, match="step 2 .*mesh 1 has no faces"):
        mlx.run_script(dragon(), mlx.parse_script(script(sampled, OURS)))


def test_a_stock_only_script_takes_a_point_cloud(tmp_path):
    points = sphere_points(tmp_path / "points.ply", count=200)
    (tmp_path / "scale.mlx").write_text(script(v133("Transform: Scale",
                                                    axisX=("RichFloat", "2"),
                                                    uniformFlag=("RichBool", "true"))))
    run = vbao_script("scale.mlx", points, "out.ply", "--quiet", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    result = load_meshset(tmp_path / "out.ply", points=True)  # alive while its mesh is used
    assert result.current_mesh().vertex_number() == 200
    assert np.abs(result.current_mesh().vertex_matrix()).max() > 1.9


def test_a_mesh_parameter_naming_a_missing_layer_is_an_error_with_the_step_never_a_crash(
        tmp_path):
    """pymeshlab dies of SIGSEGV on TargetMesh = 1 with one mesh loaded; the check comes first,
    and names the script, the step and the meshes there will be."""
    (tmp_path / "morph.mlx").write_text(script(
        v2022("Remove Duplicate Vertices"),
        v2016("Vertex Linear Morphing", TargetMesh=("RichMesh", "1"),
              PercentMorph=("RichAbsPerc", "50"))))
    run = vbao_script("morph.mlx", default_mesh_path(), "out.ply", cwd=tmp_path)
    assert run.returncode == 2 and run.stderr.count("\n") == 1, (run.returncode, run.stderr)
    assert run.stderr == ("vbao: error: morph.mlx: step 2 ('Vertex Linear Morphing'): parameter "
                          "'TargetMesh' = 1: there is no mesh 1 at this step (the meshes will "
                          "be: 0)\n")
    assert not (tmp_path / "out.ply").exists()


def test_mesh_indices_follow_the_layers_the_script_makes():
    duplicate = v133("Duplicate Current layer")
    morph = v2016("Vertex Linear Morphing", TargetMesh=("RichMesh", "1"),
                  PercentMorph=("RichAbsPerc", "0"))
    back = v133("Change the current layer", mesh=("RichMesh", "0"))
    meshset = dragon()
    mlx.run_script(meshset, mlx.parse_script(script(duplicate, back, morph)))
    assert meshset.mesh_number() == 2 and meshset.current_mesh_id() == 0
    layer_2020 = v2016("Change the current layer", layer=("RichMesh", "3"))
    with pytest.raises(ValueError, match=r"step 1 \('Change the current layer'\): parameter "
                                         r"'layer' = 3: there is no mesh 3"):
        mlx.run_script(dragon(), mlx.parse_script(script(layer_2020)))


def test_an_unknown_step_after_a_slow_one_fails_before_the_slow_one_runs(tmp_path):
    (tmp_path / "slow.mlx").write_text(script(
        v2022("Surface Reconstruction: Screened Poisson", depth=("RichInt", "8")),
        v2016("Make It Beautiful")))
    run = vbao_script("slow.mlx", default_mesh_path(), "out.ply", cwd=tmp_path)
    assert run.returncode == 2
    assert run.stderr == ("vbao: error: slow.mlx: step 2 ('Make It Beautiful'): not a filter "
                          "pymeshlab knows\n")


def csg(operator: str) -> str:
    return v2016("CSG Operation", FirstMesh=("RichMesh", "0"), SecondMesh=("RichMesh", "1"),
                 Delta=("RichAbsPerc", "0.5"), SubDelta=("RichInt", "32"),
                 Operator=("RichEnum", operator))


def test_the_old_csg_runs_as_the_exact_boolean_its_operator_names():
    """CSG Operation (to 2021.05) approximated on a voxel grid of size Delta; today's mesh
    booleans are exact, so its grid parameters go with a warning each."""
    text = script(v2016("Box/Cube", size=("RichFloat", "1")),
                  v2016("Transform: Translate, Center, set Origin", axisX=("RichFloat", "0.5")),
                  csg("1"))
    steps = mlx.parse_script(text)
    union = steps[2]
    assert union.name == "Mesh Boolean: Union" and union.old_name == "CSG Operation"
    assert set(union.params) == {"first_mesh", "second_mesh"} and len(union.notes) == 2
    meshset = pymeshlab.MeshSet()
    meshset.create_cube(size=1)
    mlx.run_script(meshset, steps)
    assert meshset.mesh_number() == 3
    box = meshset.current_mesh().bounding_box()
    assert box.dim_x() == pytest.approx(1.5) and box.dim_y() == pytest.approx(1)
    assert mlx.parse_script(script(csg("2")))[0].name == "Mesh Boolean: Difference"
    with pytest.raises(ValueError, match=r"step 1 \('CSG Operation'\): parameter 'Operator' = "
                                         r"'3', expected one of 0, 1, 2"):
        mlx.parse_script(script(csg("3")))


def test_vbao_script_warns_once_per_dropped_parameter_naming_the_script_and_strict_refuses(
        tmp_path, monkeypatch, capsys):
    from vbao_mesh.cli.main import main
    monkeypatch.chdir(tmp_path)
    (tmp_path / "hull.mlx").write_text(script(v133("Convex Hull",
                                                   reorient=("RichBool", "false"))))
    assert main(["script", "hull.mlx", str(default_mesh_path()), "hull.ply", "--quiet"]) == 0
    assert capsys.readouterr().err == (
        "vbao: warning: hull.mlx: step 1 ('Convex Hull'): parameter 'reorient' no longer "
        "exists (last in MeshLab 1.3.3 (master 2014-04-08) .. v2016.12) and has no successor; "
        "the step runs without it\n")
    assert main(["script", "--strict", "hull.mlx", str(default_mesh_path()), "strict.ply"]) == 2
    error = capsys.readouterr().err
    assert error.startswith("vbao: error: hull.mlx: step 1 ('Convex Hull'): parameter "
                            "'reorient' no longer exists") and error.count("\n") == 1
    assert not (tmp_path / "strict.ply").exists()


def test_change_the_current_layer_without_a_mesh_is_refused_not_crashed():
    with pytest.raises(ValueError, match=r"step 1 \('Change the current layer'\): expected one "
                                         r"mesh parameter"):
        mlx.parse_script(script(v133("Change the current layer")))


def test_a_renamed_enum_whose_choices_moved_keeps_the_choice_the_old_index_meant():
    """2016.12's CurvatureType choices were Mean, Gaussian, None; today's CurvColorMethod adds
    four before None (index 6)."""
    steps = mlx.parse_script(script(v2016("Compute curvature principal directions",
                                          CurvatureType=("RichEnum", "2"))))
    assert steps[0].params["CurvColorMethod"] == ("RichEnum", "6")


def rotate_y(axis_param: str) -> str:
    return script(' <filter name="Transform: Rotate">\n  ' + axis_param
                  + '\n  <Param type="RichDynamicFloat" value="30" min="-360" max="360" '
                    'name="angle"/>\n </filter>')


def test_an_enum_written_with_its_choice_names_runs_the_choice_it_names():
    """MeshLab writes enum_val0.. with every RichEnum; a release whose choices came in another
    order means the named one, not the index."""
    other_order = ('<Param type="RichEnum" value="0" name="rotAxis" enum_val0="Y axis" '
                   'enum_val1="X axis" enum_cardinality="2"/>')
    steps = mlx.parse_script(rotate_y(other_order))
    assert steps[0].params["rotAxis"] == ("RichEnum", "1")
    scripted, direct = dragon(), dragon()
    mlx.run_script(scripted, steps)
    direct.compute_matrix_from_rotation(rotaxis="Y axis", angle=30)
    np.testing.assert_array_equal(vertices(scripted), vertices(direct))
    with pytest.raises(ValueError, match=r"'rotAxis' = 'W axis': today's filter has no such "
                                         r"choice \(it has 'X axis', 'Y axis'"):
        mlx.parse_script(rotate_y(other_order.replace("Y axis", "W axis")))


def test_a_missing_mesh_after_a_split_no_one_can_foresee_is_an_error_when_its_step_begins(
        tmp_path):
    (tmp_path / "split.mlx").write_text(script(
        v2016("Split in Connected Components"),
        v2016("Vertex Linear Morphing", TargetMesh=("RichMesh", "999"),
              PercentMorph=("RichAbsPerc", "50"))))
    run = vbao_script("split.mlx", default_mesh_path(), "out.ply", cwd=tmp_path)
    assert run.returncode == 2 and run.stderr.startswith(
        "vbao: error: split.mlx: step 2 ('Vertex Linear Morphing'): parameter 'TargetMesh' = "
        "999: there is no mesh 999 (there are "), (run.returncode, run.stderr)


def test_meshes_a_flag_adds_are_not_refused_as_missing():
    """Hausdorff Distance with SaveSample adds two sample meshes; a later step may name them."""
    steps = mlx.parse_script(script(
        v133("Duplicate Current layer"),
        v2016("Hausdorff Distance", SampledMesh=("RichMesh", "0"), TargetMesh=("RichMesh", "1"),
              SaveSample=("RichBool", "true")),
        v133("Change the current layer", mesh=("RichMesh", "3"))))
    meshset = dragon()
    mlx.run_script(meshset, steps)
    assert meshset.mesh_number() == 4 and meshset.current_mesh_id() == 3
