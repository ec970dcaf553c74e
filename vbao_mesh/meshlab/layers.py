"""The layers (meshes) a filter script will have at each step, foreseen before any step runs.

MeshLab numbers a document's meshes by id, from 0, in the order they were made, never reusing
one. A filter whose pymeshlab name starts with `generate_` or `create_` adds a mesh and makes it
the current one (MeshLab's addNewMesh + setCurrentMesh); a few others change the faces of the
current mesh in place. Whether a layer has faces is True, False or None (cannot be told before
running: a split into connected components, a mesh made of a selection).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import pymeshlab

# New layers without faces: samplings, point clouds, polylines (pymeshlab names)
_NEW_POINTS = ("generate_sampling_", "generate_polyline_", "create_sphere_points",
               "generate_simplified_point_cloud", "generate_dust_accumulation_point_cloud")
# New layers whose faces depend on the data (a selection, the visible layers)
_NEW_UNKNOWN = ("generate_from_selected_faces", "generate_from_selected_vertices",
                "generate_by_merging_visible_meshes", "generate_plane_fitting_to_selection")
# Filters that make faces on the current layer in place (MeshLab 2025.07's cleanfilter.cpp)
_FACES_IN_PLACE = ("generate_surface_reconstruction_ball_pivoting",)
_NO_FACES_IN_PLACE = ("meshing_remove_all_faces",)
# Filters that add meshes only when one of these flags is set (their sample or hull layers;
# read off MeshLab 2025.07's applyFilter): how many, and which is current, is not foreseen
_OPTIONAL_LAYERS = {"get_hausdorff_distance": ("savesample",),
                    "generate_sampling_poisson_disk": ("savemontecarlo",),
                    "compute_selection_of_visible_convex_hull_per_vertex": ("convex_hullfp",
                                                                            "triangvp")}


@dataclass
class Layers:
    """Mesh id -> whether it has faces (True, False, None unknown); the current mesh's id;
    `exact` is False once a step makes a number of meshes no one can foresee."""

    faces: dict[int, bool | None]
    current: int = 0
    exact: bool = True
    next_id: int = field(default=0)

    @classmethod
    def of_meshset(cls, meshset: pymeshlab.MeshSet) -> Layers:
        """The layers of a MeshSet as it is now."""
        faces, ident = {}, 0
        while len(faces) < meshset.mesh_number():
            if meshset.mesh_id_exists(ident):
                faces[ident] = meshset.mesh(ident).face_number() > 0
            ident += 1
        return cls(faces=faces, current=meshset.current_mesh_id() if faces else -1,
                   next_id=ident)

    def check_mesh_index(self, index: int) -> str | None:
        """Why mesh id `index` will not exist at this step, or None where it may."""
        if index in self.faces or not self.exact:
            return None
        alive = ", ".join(map(str, sorted(self.faces))) or "none"
        return f"there is no mesh {index} at this step (the meshes will be: {alive})"

    def current_has_faces(self) -> bool | None:
        return self.faces.get(self.current) if self.exact else None

    def after(self, python: str | None, mesh_params: dict[str, int],
              flags: dict[str, bool]) -> None:
        """Follow a stock filter's effect on the layers (`python` its pymeshlab name, `flags`
        its boolean parameters by pymeshlab name)."""
        if python is None:
            return
        if any(flags.get(flag) for flag in _OPTIONAL_LAYERS.get(python, ())):
            self.exact = False
        elif python == "set_current_mesh":
            self.current = next(iter(mesh_params.values()), self.current)
        elif python == "delete_current_mesh":
            self.faces.pop(self.current, None)
            self.current = max(self.faces, default=-1)
        elif python == "generate_splitting_by_connected_components":
            self.exact = False
        elif python in ("generate_copy_of_current_mesh", "apply_texmap_defragmentation"):
            self._add(self.current_has_faces())
        elif python in _FACES_IN_PLACE or python in _NO_FACES_IN_PLACE:
            if self.current in self.faces:
                self.faces[self.current] = python in _FACES_IN_PLACE
        elif python.startswith(_NEW_POINTS):
            self._add(False)
        elif python.startswith(_NEW_UNKNOWN):
            self._add(None)
        elif python.startswith(("generate_", "create_")):
            self._add(True)

    def _add(self, has_faces: bool | None) -> None:
        self.faces[self.next_id] = has_faces
        self.current = self.next_id
        self.next_id += 1
