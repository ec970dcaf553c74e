"""MeshLab and pymeshlab: the filter on a MeshSet, `.mlx` filter scripts, reading meshes and
writing them through a staging folder."""
from .filter import (DEFAULT_SMOOTHING, FILTER_METHOD, apply, check_options, print_parameter_list,
                     register, summary)

__all__ = ["DEFAULT_SMOOTHING", "FILTER_METHOD", "apply", "check_options", "print_parameter_list",
           "register", "summary"]
