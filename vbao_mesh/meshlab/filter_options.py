"""The pymeshlab filter's options: one table of names, types, defaults and meanings, the checks
that turn what a caller passed (plain Python values or pymeshlab's own value types) into plain
values or a ValueError, and a listing in the style of `pymeshlab.print_filter_parameter_list`.

Naming rule: our own names spell "colour" the British way (`vertex_colour`, `unseen_colour`,
`colour`); MeshLab's names (filters, `save_face_color`, `pymeshlab.Color`) stay as MeshLab
spells them. The old `colorize` flag is still accepted: True means vertex_colour="grey", False
means "keep".
"""
from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pymeshlab

from ..engine.levels import DEFAULT_VIEWPOINTS, QUALITY_VIEWPOINTS, checked_quality
from ..engine.occlusion import DEFAULT_CLIP, DEFAULT_TONE, TONES, checked_clip, checked_tone
from ..engine.raster import checked_flag
from ..engine.visibility import DEFAULT_MEASURE, MEASURES, checked_measure

DEFAULT_SMOOTHING = 2  # vertex quality smoothing passes after the face-to-vertex transfer
MAX_SMOOTHING = 100  # more passes flatten any map (and take 5 s on 50k vertices)
FACE_QUALITIES = ("pmi", "ao")
VERTEX_COLOURS = ("grey", "keep", "multiply")
DEFAULT_UNSEEN_COLOUR = (255, 0, 255, 255)  # magenta: no AO value is ever written in it


@dataclass(frozen=True)
class Option:
    """One filter option: its name, its type as pymeshlab lists types, its default, meaning."""

    name: str
    kind: str
    default: Any
    meaning: str


OPTIONS = (
    Option("viewpoints", "int | None", None, "viewpoint sphere: level 0-5 or count 12, 42, 162, "
                                             f"642, 2562, 10242; None: {DEFAULT_VIEWPOINTS}, "
                                             "or with quality the most views it may go up to, "
                                             f"{QUALITY_VIEWPOINTS}"),
    Option("resolution", "(int, int)", (1280, 960), "image size per view (width, height), pixels"),
    Option("distance", "float | PureValue | PercentageValue", 3.0,
           "camera distance from the bounding-sphere centre: a float is a factor of its radius "
           "(> 1), PureValue a distance in mesh units, PercentageValue a percentage of the "
           "bounding-box diagonal"),
    Option("orthographic", "bool", True, "orthographic views (False: the paper's perspective "
                                         "views from the distance)"),
    Option("smoothing", "int", DEFAULT_SMOOTHING, f"vertex quality smoothing passes, 0 to "
                                                  f"{MAX_SMOOTHING}"),
    Option("clip", "(float, float)", DEFAULT_CLIP,
           "percentiles (low, high) of PMI over the seen faces where the map saturates; "
           "(0, 100) is the paper's min-max"),
    Option("tone", "str", DEFAULT_TONE,
           f"how clipped PMI becomes AO: {' or '.join(map(repr, TONES))} (linear with clip "
           "(0, 100): the paper's map)"),
    Option("measure", "str", DEFAULT_MEASURE,
           f"what AO is: {' or '.join(map(repr, MEASURES))} (formula (8), each face's "
           "cosine-weighted visible fraction from the same counts; no clip, no tone)"),
    Option("subpixel", "bool", True, "a face under 4 pixels counts its visible projected area "
                                     "(False: pixel centres only, the paper's counts)"),
    Option("quality", "float | None", None,
           "target mean |dAO| in (0, 1): go up the sphere's levels from 12 views until the "
           "vertex map's error, estimated from how far it moved between levels, is at most this "
           "(viewpoints: the most views); None: the views are fixed"),
    Option("importance", "str | numpy.ndarray", None,
           "p(V): None (projected areas), 'all', 'best:N', 'saliency:N', a weight file, or "
           "weights (V,)"),
    Option("face_quality", "str", "pmi", "face quality: 'pmi' (bits, high = occluded) or 'ao' "
                                         "(0-1, high = open, as MeshLab's own AO filter)"),
    Option("vertex_colour", "str", "grey", "'grey' (AO), 'keep' (colours untouched) or "
                                           "'multiply' (colours times AO)"),
    Option("colour", "str | numpy.ndarray", None,
           "colour AO: an equirectangular image of light colours, or colours (V, 3) in [0, 1]"),
    Option("mark_unseen", "bool", False, "face colour unseen_colour on the faces no view sees "
                                         "(it survives a PLY round trip)"),
    Option("unseen_colour", "Color", DEFAULT_UNSEEN_COLOUR, "the face colour of unseen faces "
                                                            "with mark_unseen"),
    Option("saliency", "bool", False, "store polygonal saliency in the face attribute saliency"),
    Option("select_unseen", "bool", False, "set the face selection to the faces no view sees"),
    Option("device", "str", None, "OpenCL device whose name (vbao devices) holds this"),
)
DEFAULTS = {option.name: option.default for option in OPTIONS}


def parameter_listing(method: str) -> str:
    """The options as `pymeshlab.print_filter_parameter_list` prints a stock filter's."""
    lines = [f"{method} filter - list of parameter names:"]
    lines += [f"\t{o.name} : {o.kind} = {o.default!r}\n\t\t{o.meaning}" for o in OPTIONS]
    return "\n".join(lines)


def _whole(name: str, value: Any) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be a whole number, got {value!r}")
    return int(value)


def _choice(name: str, value: Any, choices: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def _real(name: str, value: Any) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    return float(value)


def check_smoothing(passes: int) -> int:
    """`passes` if it is a whole number of smoothing passes in 0..MAX_SMOOTHING, else
    ValueError."""
    if isinstance(passes, bool) or not isinstance(passes, (int, np.integer)) or \
            not 0 <= passes <= MAX_SMOOTHING:
        raise ValueError(f"smoothing must be 0 to {MAX_SMOOTHING} passes, got {passes!r}")
    return int(passes)


def checked_resolution_pair(value: Any) -> tuple[int, int]:
    """(width, height) as two whole numbers, or ValueError (the range is checked by compute)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
        raise ValueError(f"resolution must be (width, height) in pixels, got {value!r}")
    return _whole("resolution width", value[0]), _whole("resolution height", value[1])


def checked_colour(name: str, value: Any) -> tuple[int, int, int, int]:
    """RGBA 0-255 from a pymeshlab.Color or 3 or 4 whole numbers in 0..255, or ValueError."""
    if isinstance(value, pymeshlab.Color):
        return tuple(int(c) for c in value.to_array4())
    if (isinstance(value, Sequence) and not isinstance(value, str) and len(value) in (3, 4)
            and all(isinstance(c, numbers.Integral) and not isinstance(c, bool)
                    and 0 <= c <= 255 for c in value)):
        return (*(int(c) for c in value), 255)[:4]
    raise ValueError(f"{name} must be a pymeshlab.Color or (r, g, b[, a]) in 0..255, "
                     f"got {value!r}")


def distance_factor(value: Any, radius: float, diagonal: float) -> float:
    """The camera distance in bounding-sphere radii from a float (already radii), a
    pymeshlab.PureValue (mesh units) or a pymeshlab.PercentageValue (% of the bbox diagonal)."""
    if isinstance(value, pymeshlab.PercentageValue):
        return float(value.value()) / 100.0 * diagonal / radius
    if isinstance(value, pymeshlab.PureValue):
        return float(value.value()) / radius
    return _real("distance", value)


def checked_options(options: dict[str, Any]) -> dict[str, Any]:
    """Every option with its default filled in and its type checked, or ValueError.

    `colorize` (the old flag) becomes vertex_colour; distance stays as given (it needs the mesh,
    see `distance_factor`).
    """
    options = dict(options)
    colorize = options.pop("colorize", None)
    unknown = sorted(set(options) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown option {unknown[0]!r}; the filter takes {', '.join(DEFAULTS)}")
    if colorize is not None:
        implied = "grey" if checked_flag("colorize", colorize) else "keep"
        if options.setdefault("vertex_colour", implied) != implied:
            raise ValueError(f"colorize={colorize} contradicts vertex_colour="
                             f"{options['vertex_colour']!r}")
    value = {**DEFAULTS, **options}
    distance = value["distance"]
    if not isinstance(distance, (pymeshlab.PureValue, pymeshlab.PercentageValue)):
        _real("distance", distance)
    importance = value["importance"]
    if not (importance is None or isinstance(importance, (str, np.ndarray))):
        raise ValueError(f"importance must be None, a preset or file name, or weights (V,), "
                         f"got {importance!r}")
    colour = value["colour"]
    if not (colour is None or isinstance(colour, (str, Path, np.ndarray))):
        raise ValueError(f"colour must be None, an image file name or colours (V, 3), "
                         f"got {colour!r}")
    device = value["device"]
    if not (device is None or isinstance(device, str)):
        raise ValueError(f"device must be None or a name, got {device!r}")
    smoothing = check_smoothing(value["smoothing"])
    return dict(
        value, viewpoints=(None if value["viewpoints"] is None
                           else _whole("viewpoints", value["viewpoints"])),
        quality=checked_quality(value["quality"]),
        resolution=checked_resolution_pair(value["resolution"]),
        orthographic=checked_flag("orthographic", value["orthographic"]), smoothing=smoothing,
        clip=checked_clip(value["clip"]), tone=checked_tone(value["tone"]),
        measure=checked_measure(value["measure"]),
        subpixel=checked_flag("subpixel", value["subpixel"]),
        face_quality=_choice("face_quality", value["face_quality"], FACE_QUALITIES),
        vertex_colour=_choice("vertex_colour", value["vertex_colour"], VERTEX_COLOURS),
        mark_unseen=checked_flag("mark_unseen", value["mark_unseen"]),
        unseen_colour=checked_colour("unseen_colour", value["unseen_colour"]),
        saliency=checked_flag("saliency", value["saliency"]),
        select_unseen=checked_flag("select_unseen", value["select_unseen"]))
