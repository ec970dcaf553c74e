"""MeshLab filter scripts (.mlx) that mix our filter with stock MeshLab filters, run in order.

Scripts come from strangers: they are parsed with defusedxml (no entity expansion, no external
references), anything but a <FilterScript> is refused, and every step is checked before any
runs: our filter against its parameter table, stock filters against the signature pymeshlab
gives for them, and the mesh indices against the meshes the script will have (layers.py). Old
MeshLab names of filters and parameters (1.3.3 to 2023.12) are mapped to today's (legacy.py).
A script only changes meshes in memory: steps that are not mesh filters (`clear`, `load new
mesh`, `save current mesh`) and stock filters that read or write files or reach the network
are refused. Stock filters are executed by pymeshlab's apply_filter, one step at a time.
"""
from __future__ import annotations

import copy
import difflib
import functools
import html
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ElementTree
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import defusedxml
import defusedxml.ElementTree
import numpy as np
import pymeshlab

from . import filter as meshlab
from . import workload
from ..engine.levels import DEFAULT_VIEWPOINTS, QUALITY_VIEWPOINTS
from ..engine.occlusion import DEFAULT_CLIP, DEFAULT_TONE, TONES
from ..engine.raster import Progress
from ..engine.visibility import DEFAULT_MEASURE, MEASURES
from .layers import Layers
from .legacy import (Legacy, labelled, legacy_filter, python_parameter_name, today_choices,
                     today_filter_names, today_parameters, today_python_name)
from .filter_options import (DEFAULT_SMOOTHING, DEFAULT_UNSEEN_COLOUR, FACE_QUALITIES,
                             VERTEX_COLOURS, checked_options)
from ..applications.bake.uv import checked_padding, checked_size
from ..files import read_at_most
from .bakefilter import DEFAULT_TEXTURE, bake_meshset, checked_texture_name

FILTER_NAME = "Viewpoint-Based Ambient Occlusion"
BAKE_FILTER_NAME = "Viewpoint-Based Ambient Occlusion Texture"  # the bake (bakefilter.py)

# Parameter types MeshLab writes as several attributes, gathered as "a,b,c" in this order
_POINT = ("x", "y", "z")
_STRUCTURED = {"RichColor": tuple("rgba"), "RichPoint3f": _POINT, "RichDirection": _POINT,
               "RichPosition": _POINT, "RichMatrix44f": tuple(f"val{i}" for i in range(16))}

# Our filter's <Param>s: name -> (MeshLab type, default as MeshLab writes it, description).
# A RichEnum's value is an index into ENUMS[name]; a RichColor's value is "r,g,b,a" (0-255)
# gathered from the r, g, b, a attributes MeshLab writes (_STRUCTURED).
ENUMS = {"face_quality": FACE_QUALITIES, "vertex_colour": VERTEX_COLOURS, "tone": TONES,
         "measure": MEASURES}
PARAMETERS = {
    "viewpoints": ("RichInt", str(DEFAULT_VIEWPOINTS),
                   "Viewpoints: sphere level 0-5 or count 12, 42, 162, ...; with quality the "
                   f"most (absent: {QUALITY_VIEWPOINTS})"),
    "quality": ("RichFloat", "0", "Target mean |dAO| that chooses the views (0: fixed views)"),
    "width": ("RichInt", "1280", "Image width per view, pixels"),
    "height": ("RichInt", "960", "Image height per view, pixels"),
    "distance": ("RichFloat", "3", "Camera distance, bounding-sphere radii (> 1)"),
    "orthographic": ("RichBool", "true", "Orthographic views (false: perspective)"),
    "smoothing": ("RichInt", str(DEFAULT_SMOOTHING), "Vertex quality smoothing passes"),
    "clip_low": ("RichFloat", f"{DEFAULT_CLIP[0]:g}", "Low PMI percentile of the map, %"),
    "clip_high": ("RichFloat", f"{DEFAULT_CLIP[1]:g}", "High PMI percentile of the map, %"),
    "tone": ("RichEnum", str(TONES.index(DEFAULT_TONE)),
             "Tone: " + ", ".join(f"{i} {name}" for i, name in enumerate(TONES))),
    "measure": ("RichEnum", str(MEASURES.index(DEFAULT_MEASURE)),
                "Measure: 0 pmi (the PMI map), 1 visibility (formula 8, no clip or tone)"),
    "subpixel": ("RichBool", "true", "Faces under 4 pixels count their visible projected area"),
    "face_quality": ("RichEnum", "0", "Face quality: 0 PMI (high = occluded), 1 AO (high = open)"),
    "vertex_colour": ("RichEnum", "0", "Vertex colour: 0 grey AO, 1 keep, 2 multiply by AO"),
    "colorize": ("RichBool", "", "Old name: true = vertex_colour grey, false = keep"),
    "importance": ("RichString", "", "p(V): empty, all, best:N, saliency:N or a weight file"),
    "colour": ("RichString", "", "Equirectangular image of light colours; empty for grey"),
    "mark_unseen": ("RichBool", "false", "Face colour unseen_colour on faces no view sees"),
    "unseen_colour": ("RichColor", ",".join(map(str, DEFAULT_UNSEEN_COLOUR)),
                      "Face colour of unseen faces with mark_unseen"),
    "saliency": ("RichBool", "false", "Store polygonal saliency in the face attribute saliency"),
    "select_unseen": ("RichBool", "false", "Select the faces no viewpoint sees"),
    "device": ("RichString", "", "OpenCL device name part; empty for PoCL"),
}

# The bake's <Param>s: its own, then those of our filter that concern the views and the tone.
UV_CHOICES = (None, "keep", "new")
_VIEW_PARAMETERS = ("viewpoints", "width", "height", "distance", "orthographic", "clip_low",
                    "clip_high", "tone", "measure", "subpixel", "device")
BAKE_PARAMETERS = {
    "textname": ("RichString", DEFAULT_TEXTURE, "Texture file name: plain, .png, beside the mesh"),
    "size": ("RichInt", "1024", "Texels a side"),
    "padding": ("RichInt", "8", "Gutter texels that take their chart's nearest value"),
    "uv": ("RichEnum", "0", "UVs: 0 the mesh's where it has them, else new; 1 keep; 2 new"),
    "strict": ("RichBool", "false", "Refuse overlapping UVs instead of a warning"),
    **{name: PARAMETERS[name] for name in _VIEW_PARAMETERS}}

# How MeshLab writes each parameter type, and the pymeshlab types each may feed.
_VALUE_SYNTAX = {
    "RichBool": r"(?i:true|false)", "RichInt": r"[+-]?\d+", "RichEnum": r"\d+",
    "RichMesh": r"\d+", "RichFloat": r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?",
    "RichColor": r"\d{1,3},\d{1,3},\d{1,3},\d{1,3}",
}
_VALUE_SYNTAX["RichDynamicFloat"] = _VALUE_SYNTAX["RichAbsPerc"] = _VALUE_SYNTAX["RichFloat"]
_VALUE_SYNTAX["RichPercentage"] = _VALUE_SYNTAX["RichFloat"]
for _kind, _parts in _STRUCTURED.items():
    if _kind != "RichColor":
        _VALUE_SYNTAX[_kind] = ",".join([_VALUE_SYNTAX["RichFloat"]] * len(_parts))
_FEEDS = {
    "RichBool": ("bool",), "RichInt": ("int",), "RichMesh": ("int",),
    "RichEnum": ("str", "int"), "RichFloat": ("float",), "RichDynamicFloat": ("float",),
    "RichAbsPerc": ("PercentageValue", "PureValue", "float"),
    "RichPercentage": ("PercentageValue", "PureValue", "float"),
    "RichString": ("str",), "RichFileOpen": ("str",), "RichSaveFile": ("str",),
    "RichOpenFile": ("str",), "RichColor": ("Color",), "RichPoint3f": ("numpy",),
    "RichDirection": ("numpy",), "RichMatrix44f": ("numpy",), "RichPosition": ("numpy",),
}
MAX_SCRIPT_CHARS = 1 << 20  # MeshLab's scripts are a few kB; larger ones are refused unread
MAX_VALUE_CHARS = 1 << 14  # one parameter value; MeshLab's expressions are short
# MeshLab's kinds of file parameters, in old and new spellings: refused in any filter.
FILE_KINDS = frozenset({"RichFileOpen", "RichFileSave", "RichOpenFile", "RichSaveFile"})
# pymeshlab lists file-name parameters as plain `str`; MeshLab's filters name every one of them
# so (input_file, output_file, textname, texturename, csvfilename, imagefilename, importfile,
# exportfile), and a filter that has one reads or writes that file.
_NAMES_A_FILE = re.compile(r"file|textname|texturename", re.IGNORECASE)
_REACHES_OUT = frozenset({"export_mesh_to_sketchfab"})  # uploads the mesh to a web site
_INT32 = (-(1 << 31), (1 << 31) - 1)  # MeshLab's RichInt is a C int


@dataclass(frozen=True)
class Step:
    """One filter of a script: its 1-based position, name (today's MeshLab name), parameters
    (today's names); `old_name` the name the script gave where MeshLab renamed
    it, `notes` warnings about it, `action` how it runs: "filter" (our filter or a stock one
    run by pymeshlab), a pymeshlab MeshSet method ("set_current_mesh") or "noop"."""

    position: int
    name: str
    params: dict[str, tuple[str, str]]  # name -> (MeshLab type, value)
    old_name: str | None = None
    notes: tuple[str, ...] = ()
    action: str = "filter"

    @property
    def ours(self) -> bool:
        return self.name == FILTER_NAME

    @property
    def bakes(self) -> bool:
        """Whether the step is our bake (BAKE_FILTER_NAME)."""
        return self.name == BAKE_FILTER_NAME

    def where(self) -> str:
        return step_label(self.position, self.old_name or self.name,
                          self.name if self.old_name else None)

    def mesh_indices(self) -> dict[str, int]:
        """Its mesh parameters (RichMesh) -> the mesh id each names."""
        return {name: int(value) for name, (kind, value) in self.params.items()
                if kind == "RichMesh" and re.fullmatch(r"\d+", value.strip())}


def step_label(position: int, name: str, today: str | None = None) -> str:
    """How messages name a step: "step 3 ('Old Name', today 'New Name')"."""
    return f"step {position} ({name!r}" + (f", today {today!r})" if today else ")")


def parse_script(text: str, strict: bool = False, limits: bool = True) -> list[Step]:
    """The checked steps of a filter script, or ValueError naming what is wrong. Old MeshLab
    names are mapped to today's; a parameter MeshLab dropped without successor is left out
    with a note on its step, or refused where `strict` or where its value mattered. With
    `limits`, a stock step whose parameters ask for more work than workload.py allows is
    refused (`work_beyond_bounds`)."""
    if len(text) > MAX_SCRIPT_CHARS:
        raise ValueError(f"the script is {len(text):,} characters, too large for a MeshLab "
                         f"filter script (at most {MAX_SCRIPT_CHARS:,})")
    try:
        root = defusedxml.ElementTree.fromstring(text)
    except defusedxml.DefusedXmlException as refused:
        raise ValueError(f"refusing the script: {refused}") from None
    except ElementTree.ParseError as error:
        raise ValueError(f"not a well-formed filter script: {error}") from None
    if root.tag != "FilterScript":
        raise ValueError(f"not a MeshLab filter script: the root element is <{root.tag}>, "
                         "not <FilterScript>")
    steps = [_step(position, element, strict)
             for position, element in enumerate(root, start=1)]
    for step in steps:
        if step.ours:
            _check_ours(step)
        elif step.bakes:
            _check_bake(step)
        elif step.action == "filter":
            _check_stock(step)
            _check_work(None, step, limits)
        else:
            for name, (kind, value) in step.params.items():
                _check_value(step, name, kind, value)
            if step.action == "set_current_mesh" and len(step.mesh_indices()) != 1:
                raise ValueError(f"{step.where()}: expected one mesh parameter (RichMesh) "
                                 "naming the mesh to make current")
    return steps


def _step(position: int, element: ElementTree.Element, strict: bool) -> Step:
    legacy = legacy_filter(element.get("name") or "")
    notes: list[str] = []
    action = "filter"
    if legacy is not None and (legacy.meshset or legacy.noop):
        action = legacy.meshset or "noop"
        where = step_label(position, legacy.old)
        if legacy.noop:
            if strict:
                raise ValueError(f"{where}: refused (--strict): MeshLab no longer has this "
                                 f"filter and it does nothing today ({legacy.noop})")
            notes.append(f"{where}: skipped, it does nothing today ({legacy.noop})")
    elif element.get("name") and element.get("name") not in (FILTER_NAME, BAKE_FILTER_NAME):
        element, notes = _modernised(position, element, legacy, strict)
    if element.tag == "xmlfilter" and element.get("name"):
        element = _translated(position, element, legacy)
    if element.tag != "filter" or not element.get("name"):
        raise ValueError(f"step {position}: expected <filter name=...>, got <{element.tag}>")
    params = {}
    where = step_label(position, element.get("name"))
    ours = element.get("name") == FILTER_NAME
    given: dict[str, str] = {}
    for param in element:
        name = param.get("name")
        if param.tag != "Param" or not name:
            raise ValueError(f"{where}: expected <Param name=...>, got <{param.tag}>")
        key = name if ours else python_parameter_name(name)  # pymeshlab's keyword: case aside
        if key in given:
            raise ValueError(f"{where}: parameter {name!r} is given twice")
        given[key] = name
        kind = param.get("type", "")
        parts = _STRUCTURED.get(kind)
        value = (",".join(param.get(part, "") for part in parts) if parts
                 else param.get("value", ""))
        params[name] = (kind, value)
    return Step(position, element.get("name"), params,
                old_name=legacy.old if legacy and legacy.name not in (None, legacy.old) else None,
                notes=tuple(notes), action=action)


def _modernised(position: int, element: ElementTree.Element, legacy: Legacy | None,
                strict: bool) -> tuple[ElementTree.Element, list[str]]:
    """The step as today's MeshLab names it (filter and parameters), and its notes; a dropped
    parameter whose value would change the result is an error saying so."""
    element = copy.deepcopy(element)
    notes = []
    where = step_label(position, element.get("name"))
    if legacy is not None:
        today = _chosen(position, element, legacy) if legacy.choose_by else legacy.name
        where = step_label(position, legacy.old, today if today != legacy.old else None)
        element.set("name", today)
    known = today_parameters(element.get("name"))
    spelled: dict[str, str] = {}  # today's name (pymeshlab's keyword) -> as the script wrote it
    for param in list(element):
        name = param.get("name") or ""
        if legacy is not None and name in legacy.dropped:
            note = _dropped(where, name, param.get("value", ""), legacy.dropped[name], strict)
            notes.append(note)
            element.remove(param)
            continue
        if legacy is not None and name in legacy.renamed:
            param.set("name", legacy.renamed[name])
        elif known and name not in known and labelled(element.get("name"), name):
            param.set("name", labelled(element.get("name"), name))
        _count_once(where, spelled, name, param)
        if param.get("type") == "RichEnum" and param.get(f"enum_val{param.get('value', '')}"):
            _choose_by_name(where, element.get("name"), param)
        elif legacy is not None and name in legacy.enums:
            _move_choice(where, param, legacy.enums[name])
    for name, value in (legacy.fixed.items() if legacy is not None else ()):
        if all(param.get("name") != name for param in element):
            ElementTree.SubElement(element, "Param", type="RichEnum", name=name, value=value)
    return element, notes


def _count_once(where: str, spelled: dict[str, str], name: str,
                param: ElementTree.Element) -> None:
    """Note in `spelled` (today's name as pymeshlab's keyword -> the script's spelling) the
    parameter the script wrote as `name`, now `param` under today's name; ValueError where
    another spelling already stands for it (an old and a new name, or two cases, of one
    parameter). The same spelling twice is `_step`'s to refuse."""
    key = python_parameter_name(param.get("name") or "")
    if key in spelled and spelled[key] != name:
        raise ValueError(f"{where}: parameters {spelled[key]!r} and {name!r} are the same "
                         "parameter given twice")
    spelled.setdefault(key, name)


def _move_choice(where: str, param: ElementTree.Element, moves: dict) -> None:
    """Give a renamed enum today's index of the choice its old index meant."""
    old = (param.get("value") or "").strip()
    if old not in moves:
        return
    if moves[old] is None:
        raise ValueError(f"{where}: parameter {param.get('name')!r} = {old}: that choice is "
                         "gone from today's filter")
    param.set("value", moves[old])


def _choose_by_name(where: str, filter_name: str, param: ElementTree.Element) -> None:
    """Give an enum written with MeshLab's enum_val<i> attributes today's index of the choice
    it names (MeshLab reorders choices; the name says what the script meant)."""
    choices = today_choices(filter_name, param.get("name"))
    meant = param.get(f"enum_val{param.get('value')}").strip()
    if choices is None:
        return
    for index, choice in enumerate(choices):
        if choice.strip().lower() == meant.lower():
            param.set("value", str(index))
            return
    raise ValueError(f"{where}: parameter {param.get('name')!r} = {meant!r}: today's filter has "
                     f"no such choice (it has {', '.join(map(repr, choices))})")


def _chosen(position: int, element: ElementTree.Element, legacy: Legacy) -> str:
    """Today's filter for the value of the old parameter `legacy.choose_by` (which goes;
    MeshLab's default, 0, where the step leaves it out)."""
    chooser = next((p for p in element if p.get("name") == legacy.choose_by), None)
    value = chooser.get("value", "").strip() if chooser is not None else "0"
    if chooser is not None:
        element.remove(chooser)
    if value not in legacy.choices:
        raise ValueError(f"{step_label(position, legacy.old)}: parameter {legacy.choose_by!r} = "
                         f"{value!r}, expected one of {', '.join(legacy.choices)}")
    return legacy.choices[value]


def _dropped(where: str, name: str, value: str, dropped: dict, strict: bool) -> str:
    """The warning for a parameter MeshLab dropped; ValueError where `strict`, or where the
    script sets it away from the old default (today's filter cannot do what it asked)."""
    default, releases = dropped["default"], dropped["releases"]
    if not dropped["harmless"] and default is not None and not _same_value(value, default):
        raise ValueError(f"{where}: parameter {name!r} = {value!r} asks for something today's "
                         f"filter cannot do: MeshLab removed it (last in {releases}) and its "
                         f"old default {default!r} is the only value that keeps the result")
    if strict:
        raise ValueError(f"{where}: parameter {name!r} no longer exists (last in MeshLab "
                         f"{releases}) and has no successor (refused with --strict)")
    return (f"{where}: parameter {name!r} no longer exists (last in MeshLab {releases}) and "
            "has no successor; the step runs without it")


def _same_value(value: str, default: str) -> bool:
    try:
        return float(value) == float(default)
    except ValueError:
        return value.strip().lower() == default.strip().lower()


# pymeshlab's parameter types -> the MeshLab type a <Param> of today writes for them
_RICH_FOR = {"bool": "RichBool", "int": "RichInt", "float": "RichFloat", "str": "RichString"}


def _translated(position: int, element: ElementTree.Element,
                legacy: Legacy | None) -> ElementTree.Element:
    """A MeshLab <= 2020 <xmlfilter> step (untyped <xmlparam>s) as the <filter> MeshLab writes
    today, each parameter typed by pymeshlab's signature of the filter; ValueError where that
    cannot be done, saying why."""
    name = element.get("name")
    where = step_label(position, legacy.old if legacy else name,
                       name if legacy and legacy.old != name else None)
    where = where[:-1] + ", a MeshLab 2020 or older <xmlfilter> step)"
    method = python_filter_name(name)
    if not hasattr(pymeshlab.MeshSet, method):
        raise ValueError(f"{where}: pymeshlab has no filter of that name to run it with")
    signature = stock_signature(method)
    modern = ElementTree.Element("filter", name=name)
    for param in element:
        pname = param.get("name")
        if param.tag != "xmlparam" or not pname:
            raise ValueError(f"{where}: expected <xmlparam name=...>, got <{param.tag}>")
        expected = signature.get(python_parameter_name(pname))
        if expected is None:
            raise ValueError(f"{where}: {pname!r} is not a parameter of today's filter; "
                             f"pymeshlab's {method} takes {', '.join(signature) or 'none'}")
        kind = _RICH_FOR.get(expected.split()[0])
        if kind is None:
            raise ValueError(f"{where}: parameter {pname!r} takes {expected}, which an "
                             "untyped <xmlparam> cannot give; rewrite the step as <filter>")
        ElementTree.SubElement(modern, "Param", type=kind, name=pname,
                               value=param.get("value", ""))
    return modern


def read_script(path: Path, strict: bool = False, limits: bool = True) -> list[Step]:
    """The checked steps of the script file at `path` (`parse_script`); a file too large is
    refused unread."""
    data = read_at_most(path, MAX_SCRIPT_CHARS, "a MeshLab filter script")
    try:
        return parse_script(data.decode(), strict, limits)
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text file") from None


def _check_value(step: Step, name: str, kind: str, value: str) -> None:
    if len(value) > MAX_VALUE_CHARS:
        raise ValueError(f"{step.where()}: parameter {name!r} is {len(value):,} characters, "
                         f"too long (at most {MAX_VALUE_CHARS:,})")
    if kind in FILE_KINDS:
        raise ValueError(f"{step.where()}: refused, parameter {name!r} is a {kind}: a script "
                         "may not read or write files")
    if kind not in _FEEDS:
        raise ValueError(f"{step.where()}: parameter {name!r} has unknown type {kind!r}")
    syntax = _VALUE_SYNTAX.get(kind)  # structured values (colours, points) sit in other attributes
    if syntax and not re.fullmatch(syntax, value.strip()):
        shown = value if len(value) <= 40 else value[:40] + "..."
        raise ValueError(f"{step.where()}: parameter {name!r} is {kind} but its value is "
                         f"{shown!r}")
    if kind == "RichInt" and not _INT32[0] <= int(value) <= _INT32[1]:
        raise ValueError(f"{step.where()}: parameter {name!r} = {value} does not fit a RichInt")


def _check_parameters(step: Step, table: dict) -> None:
    for name, (kind, value) in step.params.items():
        if name not in table:
            raise ValueError(f"{step.where()}: unknown parameter {name!r}; known: "
                             f"{', '.join(table)}")
        if kind != table[name][0]:
            raise ValueError(f"{step.where()}: parameter {name!r} must be "
                             f"{table[name][0]}, not {kind or 'untyped'}")
        _check_value(step, name, kind, value)


def _check_bake(step: Step) -> None:
    _check_parameters(step, BAKE_PARAMETERS)
    try:
        options = _bake_options(step)
        checked_texture_name(options["textname"])
        checked_padding(options["padding"], checked_size(options["size"]))
    except ValueError as error:
        raise ValueError(f"{step.where()}: {error}") from None


def _bake_options(step: Step) -> dict:
    """The bake's keywords (bakefilter.bake_meshset) from a checked step."""
    value = {name: step.params.get(name, (kind, default))[1]
             for name, (kind, default, _) in BAKE_PARAMETERS.items()}
    if int(value["uv"]) >= len(UV_CHOICES):
        raise ValueError(f"{step.where()}: parameter 'uv' is an index 0-2, got {value['uv']}")
    views = checked_options(_our_options(step))
    return dict({name: views[name] for name in ("viewpoints", "resolution", "distance",
                                                "orthographic", "clip", "tone", "measure",
                                                "subpixel", "device")},
                textname=value["textname"], size=int(value["size"]),
                padding=int(value["padding"]), uv=UV_CHOICES[int(value["uv"])],
                strict=value["strict"].lower() == "true")


def bakes(steps: list[Step]) -> bool:
    """Whether any step bakes a texture (then the output must hold one)."""
    return any(step.bakes for step in steps)


def _check_ours(step: Step) -> None:
    _check_parameters(step, PARAMETERS)
    try:
        options = checked_options(_our_options(step))
        meshlab.check_options(options["viewpoints"], options["smoothing"],
                              options["importance"], options["colour"], options["measure"],
                              options["quality"])
    except ValueError as error:
        raise ValueError(f"{step.where()}: {error}") from None


def python_filter_name(script_name: str) -> str:
    """pymeshlab's method name for a MeshLab filter name: the one today's MeshLab source gives
    it, else its name in pymeshlab 2021's spelling through pymeshlab's rename table."""
    if today_python_name(script_name):
        return today_python_name(script_name)
    legacy = re.sub(r"[^a-z0-9]+", "_", script_name.lower()).strip("_")
    return _renames().get(legacy, legacy)


@functools.lru_cache(maxsize=None)
def _renames() -> dict[str, str]:
    table = Path(pymeshlab.__file__).with_name("keys.txt")
    pairs = (line.split() for line in table.read_text().splitlines() if line.strip())
    return {old: new for old, new in pairs}


@functools.lru_cache(maxsize=None)
def _stock_filters() -> frozenset[str]:
    return frozenset(pymeshlab.filter_list())


@functools.lru_cache(maxsize=None)
def _parameter_listing(method: str) -> tuple[tuple[str, str, str], ...]:
    """(name, pymeshlab type, default as printed, or "") of each parameter of a stock filter."""
    listing = _native_output(lambda: pymeshlab.print_filter_parameter_list(method))
    return tuple((m.group(1), m.group(2).strip(), (m.group(3) or "").strip())
                 for m in re.finditer(r"^\t(\w+) : (.+?)(?: = (.*))?$", listing, re.MULTILINE))


def stock_signature(method: str) -> dict[str, str]:
    """Parameter names (lower case) -> pymeshlab type names of a stock filter method."""
    return {name: kind for name, kind, _ in _parameter_listing(method)}


def stock_defaults(method: str) -> dict[str, float]:
    """Parameter names (lower case) -> pymeshlab's default of each numeric parameter of a stock
    filter whose default is a plain number (a default in % of the mesh's size is left out)."""
    defaults = {}
    for name, kind, default in _parameter_listing(method):
        if kind.startswith(("int", "float")) and re.fullmatch(_VALUE_SYNTAX["RichFloat"],
                                                               default):
            defaults[name] = float(default)
    return defaults


LIFTED = "vbao script --no-limits lifts the bounds"
_NUMERIC = frozenset({"RichInt", "RichFloat", "RichAbsPerc", "RichDynamicFloat",
                      "RichPercentage"})


def work_beyond_bounds(meshset: pymeshlab.MeshSet | None, step: Step) -> str | None:
    """Why a stock step asks for more work than workload's bounds allow ("parameter
    'Iterations' = 7 asks for ..., beyond the bound of ..."), or None. `meshset` holds the
    current mesh the step will run on, None before any step runs (then what only the current
    mesh tells is not checked)."""
    method = python_filter_name(step.name)
    if method not in workload.BOUNDS:
        return None
    given = {python_parameter_name(name): (name, value.strip())
             for name, (kind, value) in step.params.items() if kind in _NUMERIC}
    values = {**stock_defaults(method), **{key: float(value) for key, (_, value) in given.items()}}
    mesh = (_mesh_size(meshset, workload.needs_area(method))
            if meshset is not None and workload.needs_mesh(method) else None)
    found = workload.excess(method, values, mesh)
    if found is None:
        return None
    key, asked = found
    if key in given:
        name, value = given[key]
        return f"parameter {name!r} = {value} {asked}"
    return f"parameter {key!r} (its default) = {values[key]:g} {asked}"


def _check_work(meshset: pymeshlab.MeshSet | None, step: Step, limits: bool) -> None:
    why = work_beyond_bounds(meshset, step) if limits else None
    if why:
        raise ValueError(f"{step.where()}: {why}; {LIFTED}")


def _mesh_size(meshset: pymeshlab.MeshSet, area: bool) -> workload.MeshSize:
    """The current mesh's faces, extent and, where `area`, surface area."""
    mesh = meshset.current_mesh()
    box = mesh.bounding_box()
    surface = 0.0
    if area:
        corners = mesh.vertex_matrix()[mesh.face_matrix()]
        surface = 0.5 * float(np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                                      corners[:, 2] - corners[:, 0]),
                                             axis=1).sum())
    return workload.MeshSize(mesh.face_number(), surface, (box.dim_x(), box.dim_y(), box.dim_z()))


def _check_stock(step: Step) -> None:
    """Check the filter's name, and its parameters' names, types and values against the
    signature pymeshlab gives for it: a filter pymeshlab does not have is refused here, before
    any step runs."""
    method = python_filter_name(step.name)
    known = method in _stock_filters()
    if not known and hasattr(pymeshlab.MeshSet, method):
        raise ValueError(f"{step.where()}: not a mesh filter but pymeshlab's MeshSet.{method}; "
                         "a script holds mesh filters only")
    signature = stock_signature(method) if known else None
    _check_no_files(step, method, signature)
    if signature is None:
        raise ValueError(f"{step.where()}: not a filter pymeshlab knows"
                         + _closest(step.name))
    for name, (kind, value) in step.params.items():
        _check_value(step, name, kind, value)
        expected = signature.get(python_parameter_name(name))
        if expected is None:
            raise ValueError(f"{step.where()}: unknown parameter {name!r}; pymeshlab's "
                             f"{method} takes {', '.join(signature) or 'none'}")
        if not any(expected.startswith(feed) for feed in _FEEDS[kind]):
            raise ValueError(f"{step.where()}: parameter {name!r} is written as {kind} but "
                             f"{method} takes {expected}")


def _closest(name: str) -> str:
    """", did you mean 'X'?" for the closest filter name of today's MeshLab, if any is close."""
    close = difflib.get_close_matches(name, list(today_filter_names()), n=1, cutoff=0.75)
    return f"; did you mean {close[0]!r}?" if close else ""


def _check_no_files(step: Step, method: str, signature: dict[str, str] | None) -> None:
    """Refuse a stock filter that reads or writes files or reaches the network: one with a
    file-name parameter, by pymeshlab's signature, set or not (NXS Build writes `.nxs` for an
    empty name), or, where pymeshlab gives none, any string parameter (it could name a file)."""
    if signature is not None:
        named = [name for name, kind in signature.items()
                 if kind == "str" and _NAMES_A_FILE.search(name)]
    else:
        named = [name for name, (kind, _) in step.params.items()
                 if kind == "RichString" or _NAMES_A_FILE.search(name)]
    if named or method in _REACHES_OUT:
        what = f"parameter {', '.join(named)}" if named else "it uploads the mesh"
        raise ValueError(f"{step.where()}: refused, it reads or writes files or the network "
                         f"({what}); a script may only change meshes in memory")


def _native_output(action) -> str:
    """Run `action`, returning what native code printed on standard output and error."""
    sys.stdout.flush()
    sys.stderr.flush()
    with tempfile.TemporaryFile(mode="w+") as sink:
        saved = [os.dup(1), os.dup(2)]
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            action()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            for fd, original in zip((1, 2), saved):
                os.dup2(original, fd)
                os.close(original)
        sink.seek(0)
        return sink.read()


def marks_unseen(steps: list[Step]) -> bool:
    """Whether any of our steps colours the unseen faces (then face colour must be written)."""
    return any(step.ours and step.params.get("mark_unseen", ("", ""))[1].lower() == "true"
               for step in steps)


def _our_options(step: Step) -> dict:
    value = {name: step.params.get(name, (kind, default))[1]
             for name, (kind, default, _) in PARAMETERS.items()}

    def flag(name: str) -> bool:
        return value[name].lower() == "true"

    def enum(name: str) -> str:
        choices = ENUMS[name]
        if int(value[name]) >= len(choices):
            raise ValueError(f"{step.where()}: parameter {name!r} is an index 0-"
                             f"{len(choices) - 1} ({', '.join(choices)}), got {value[name]}")
        return choices[int(value[name])]

    quality = float(value["quality"]) or None   # 0: the views are fixed
    options = dict(viewpoints=(int(value["viewpoints"]) if quality is None
                               or "viewpoints" in step.params else None), quality=quality,
                   resolution=(int(value["width"]), int(value["height"])),
                   distance=float(value["distance"]), orthographic=flag("orthographic"),
                   smoothing=int(value["smoothing"]),
                   clip=(float(value["clip_low"]), float(value["clip_high"])),
                   tone=enum("tone"), measure=enum("measure"),
                   subpixel=flag("subpixel"),
                   face_quality=enum("face_quality"), vertex_colour=enum("vertex_colour"),
                   importance=value["importance"] or None, colour=value["colour"] or None,
                   mark_unseen=flag("mark_unseen"),
                   unseen_colour=tuple(int(c) for c in value["unseen_colour"].split(",")),
                   saliency=flag("saliency"), select_unseen=flag("select_unseen"),
                   device=value["device"] or None)
    if "colorize" in step.params:  # the old name stands for vertex_colour unless both are given
        options["colorize"] = flag("colorize")
        if "vertex_colour" not in step.params:
            del options["vertex_colour"]
    return options


def _run_stock(meshset: pymeshlab.MeshSet, step: Step) -> None:
    """Run a stock step through pymeshlab's apply_filter, each value converted to the type
    pymeshlab's signature gives (its script loader reads an enum or a bounded float written
    without MeshLab's enum_val/min/max attributes as 0, silently)."""
    method = python_filter_name(step.name)
    signature = stock_signature(method)
    arguments = {python_parameter_name(name): _python_value(kind, value,
                                                           signature[python_parameter_name(name)])
                 for name, (kind, value) in step.params.items()}
    try:
        _native_output(lambda: meshset.apply_filter(method, **arguments))
    except pymeshlab.PyMeshLabException as error:
        if "std::bad_alloc" in str(error):
            raise ValueError(f"{step.where()} ran out of memory (MeshLab: std::bad_alloc)") \
                from None
        raise ValueError(f"{step.where()} failed: {meshlab_reason(str(error))}") from None


def meshlab_reason(message: str) -> str:
    """The line to show for a pymeshlab exception's text: "Failed to apply filter: NAME" is
    followed, after "Details: ", by MeshLab's own reason in HTML; its first sentence, the tags
    and entities stripped. Without details, the text's first line."""
    details = message.partition("Details:")[2]
    if not details.strip():
        return message.strip().splitlines()[0]
    text = " ".join(html.unescape(re.sub(r"<[^>]*>", " ", details)).split())
    return re.match(r".*?[.!?](?=\s|$)|.*", text).group()


def _python_value(kind: str, value: str, expected: str):
    """A checked <Param> value as pymeshlab takes it for a parameter of type `expected`."""
    value = value.strip()
    if expected.startswith("bool"):
        return value.lower() == "true"
    if expected.startswith("int") or kind == "RichEnum":
        return int(value)
    if expected.startswith("float"):
        return float(value)
    if expected.startswith(("PercentageValue", "PureValue")):
        return pymeshlab.PureValue(float(value))  # MeshLab writes the absolute value
    if expected.startswith("Color"):
        return pymeshlab.Color(*(int(part) for part in value.split(",")))
    if expected.startswith("numpy"):
        numbers = np.array([float(part) for part in value.split(",")])
        return numbers.reshape(4, 4) if numbers.size == 16 else numbers
    return value


def check_layers(meshset: pymeshlab.MeshSet, steps: list[Step]) -> None:
    """Follow the meshes the script will have, step by step, before any runs: every mesh
    parameter must name a mesh that exists at its step (pymeshlab dies of SIGSEGV otherwise),
    and our filter must find faces on the current mesh where that can be told beforehand."""
    layers = Layers.of_meshset(meshset)
    for step in steps:
        for name, index in step.mesh_indices().items():
            missing = layers.check_mesh_index(index)
            if missing:
                raise ValueError(f"{step.where()}: parameter {name!r} = {index}: {missing}")
        if (step.ours or step.bakes) and layers.current_has_faces() is False:
            raise ValueError(f"{step.where()}: mesh {layers.current} has no faces at this step "
                             "(a point cloud has nothing to occlude); reconstruct a surface "
                             "first, e.g. with 'Surface Reconstruction: Screened Poisson'")
        if step.bakes:   # a copy of the current mesh, with its texture, becomes current
            layers.after("generate_copy_of_current_mesh", {}, {})
        elif not step.ours and step.action != "noop":
            flags = {python_parameter_name(name): value.strip().lower() == "true"
                     for name, (kind, value) in step.params.items() if kind == "RichBool"}
            current = layers.current
            layers.after(step.action if step.action != "filter"
                         else python_filter_name(step.name), step.mesh_indices(), flags)
            if layers.exact and not layers.faces:
                raise ValueError(f"{step.where()}: leaves no mesh (it deletes mesh {current}, "
                                 "the last one); a script must keep a mesh to write")


def _views_only(progress: Progress) -> Callable[[str, float, float], None]:
    """A bake's progress(step, done, total) fed to a views' progress(done, total)."""
    def views(step: str, done: float, total: float) -> None:
        if step == "views":
            progress(int(done), int(total))
    return views


def _check_meshes_exist(meshset: pymeshlab.MeshSet, step: Step) -> None:
    """Where check_layers could not foresee the meshes (after a split into components), each
    mesh parameter is checked as its step begins: pymeshlab dies of SIGSEGV on a missing one."""
    for name, index in step.mesh_indices().items():
        if not meshset.mesh_id_exists(index):
            raise ValueError(f"{step.where()}: parameter {name!r} = {index}: there is no mesh "
                             f"{index} (there are {meshset.mesh_number()})")


def run_script(meshset: pymeshlab.MeshSet, steps: list[Step],
               progress: Progress | None = None,
               announce: Callable[[str], None] | None = None,
               limits: bool = True) -> list[dict]:
    """Apply the steps to `meshset` in order, once check_layers finds them fit; returns our
    filter's report for each of its runs. announce(text) is told each step as it begins;
    progress follows our filter's views. With `limits`, a stock step is checked against the
    bounds on work once more as it begins, on the mesh it will run on."""
    check_layers(meshset, steps)
    reports = []
    for step in steps:
        if announce is not None:
            announce(f"step {step.position}/{len(steps)}: {step.name}")
        try:
            if step.ours:
                reports.append(meshlab.apply(meshset, **_our_options(step), progress=progress))
            elif step.bakes:
                reports.append(bake_meshset(meshset, **_bake_options(step),
                                            progress=progress and _views_only(progress)))
            else:
                _check_meshes_exist(meshset, step)
                if step.action == "set_current_mesh":
                    meshset.set_current_mesh(next(iter(step.mesh_indices().values())))
                elif step.action == "filter":
                    _check_work(meshset, step, limits)
                    _run_stock(meshset, step)
        except MemoryError:
            raise ValueError(f"{step.where()} ran out of memory") from None
        except ValueError as error:
            raise ValueError(error if str(error).startswith(step.where())
                             else f"{step.where()}: {error}") from None
        if meshset.mesh_number() == 0:
            raise ValueError(f"{step.where()}: left no mesh; a script must keep a mesh to write")
    return reports
