"""MeshLab filter scripts (.mlx) that mix our filter with stock MeshLab filters, run in order.

Scripts come from strangers: they are parsed with defusedxml (no entity expansion, no external
references), anything but a <FilterScript> is refused, and every step is checked before any
runs: our filter against its parameter table, stock filters against the signature pymeshlab
gives for them. A script only changes meshes in memory: steps that are not mesh filters
(`clear`, `load new mesh`, `save current mesh`) and stock filters that read or write files or
reach the network are refused. Stock filters are executed by pymeshlab itself, one step at a
time.
"""
from __future__ import annotations

import functools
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
import pymeshlab

from . import filter as meshlab
from ..engine.occlusion import DEFAULT_CLIP, DEFAULT_TONE, TONES
from ..engine.raster import Progress
from .filter_options import (DEFAULT_SMOOTHING, DEFAULT_UNSEEN_COLOUR, FACE_QUALITIES,
                             VERTEX_COLOURS, checked_options)
from .meshfile import read_at_most

FILTER_NAME = "Viewpoint-Based Ambient Occlusion"

# Our filter's <Param>s: name -> (MeshLab type, default as MeshLab writes it, description).
# A RichEnum's value is an index into ENUMS[name]; a RichColor's value is "r,g,b,a" (0-255)
# gathered from the r, g, b, a attributes MeshLab writes.
ENUMS = {"face_quality": FACE_QUALITIES, "vertex_colour": VERTEX_COLOURS, "tone": TONES}
PARAMETERS = {
    "viewpoints": ("RichInt", "162", "Viewpoints: sphere level 0-5 or count 12, 42, 162, ..."),
    "width": ("RichInt", "1280", "Image width per view, pixels"),
    "height": ("RichInt", "960", "Image height per view, pixels"),
    "distance": ("RichFloat", "3", "Camera distance, bounding-sphere radii (> 1)"),
    "orthographic": ("RichBool", "false", "Orthographic views"),
    "smoothing": ("RichInt", str(DEFAULT_SMOOTHING), "Vertex quality smoothing passes"),
    "clip_low": ("RichFloat", f"{DEFAULT_CLIP[0]:g}", "Low PMI percentile of the map, %"),
    "clip_high": ("RichFloat", f"{DEFAULT_CLIP[1]:g}", "High PMI percentile of the map, %"),
    "tone": ("RichEnum", str(TONES.index(DEFAULT_TONE)),
             "Tone: " + ", ".join(f"{i} {name}" for i, name in enumerate(TONES))),
    "subpixel": ("RichBool", "true", "Faces smaller than a pixel add their projected area"),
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

# How MeshLab writes each parameter type, and the pymeshlab types each may feed.
_VALUE_SYNTAX = {
    "RichBool": r"(?i:true|false)", "RichInt": r"[+-]?\d+", "RichEnum": r"\d+",
    "RichMesh": r"\d+", "RichFloat": r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?",
    "RichColor": r"\d{1,3},\d{1,3},\d{1,3},\d{1,3}",
}
_VALUE_SYNTAX["RichDynamicFloat"] = _VALUE_SYNTAX["RichAbsPerc"] = _VALUE_SYNTAX["RichFloat"]
_FEEDS = {
    "RichBool": ("bool",), "RichInt": ("int",), "RichMesh": ("int",),
    "RichEnum": ("str", "int"), "RichFloat": ("float",), "RichDynamicFloat": ("float",),
    "RichAbsPerc": ("PercentageValue", "PureValue", "float"),
    "RichString": ("str",), "RichFileOpen": ("str",), "RichSaveFile": ("str",),
    "RichOpenFile": ("str",), "RichColor": ("Color",), "RichPoint3f": ("numpy",),
    "RichDirection": ("numpy",), "RichMatrix44f": ("numpy",), "RichPosition": ("numpy",),
}
_REPORTED_FAILURE = "Something really bad happened"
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
    """One filter of a script: its 1-based position, name, parameters and XML text."""

    position: int
    name: str
    params: dict[str, tuple[str, str]]  # name -> (MeshLab type, value)
    xml: str

    @property
    def ours(self) -> bool:
        return self.name == FILTER_NAME

    def where(self) -> str:
        return f"step {self.position} ({self.name!r})"


def parse_script(text: str) -> list[Step]:
    """The checked steps of a filter script, or ValueError naming what is wrong."""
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
    steps = [_step(position, element) for position, element in enumerate(root, start=1)]
    for step in steps:
        _check_ours(step) if step.ours else _check_stock(step)
    return steps


def _step(position: int, element: ElementTree.Element) -> Step:
    if element.tag == "xmlfilter" and element.get("name"):
        element = _translated(position, element)
    if element.tag != "filter" or not element.get("name"):
        raise ValueError(f"step {position}: expected <filter name=...>, got <{element.tag}>")
    params = {}
    for param in element:
        name = param.get("name")
        if param.tag != "Param" or not name:
            raise ValueError(f"step {position} ({element.get('name')!r}): expected "
                             f"<Param name=...>, got <{param.tag}>")
        kind = param.get("type", "")
        value = (",".join(param.get(c, "") for c in "rgba") if kind == "RichColor"
                 else param.get("value", ""))
        params[name] = (kind, value)
    return Step(position, element.get("name"), params, ElementTree.tostring(element, "unicode"))


# pymeshlab's parameter types -> the MeshLab type a <Param> of today writes for them
_RICH_FOR = {"bool": "RichBool", "int": "RichInt", "float": "RichFloat", "str": "RichString"}


def _translated(position: int, element: ElementTree.Element) -> ElementTree.Element:
    """A MeshLab <= 2020 <xmlfilter> step (untyped <xmlparam>s) as the <filter> MeshLab writes
    today, each parameter typed by pymeshlab's signature of the filter; ValueError where that
    cannot be done, saying why."""
    name = element.get("name")
    where = f"step {position} ({name!r}, a MeshLab 2020 or older <xmlfilter> step)"
    method = python_filter_name(name)
    if not hasattr(pymeshlab.MeshSet, method):
        raise ValueError(f"{where}: pymeshlab has no filter of that name to run it with")
    signature = stock_signature(method)
    modern = ElementTree.Element("filter", name=name)
    for param in element:
        pname = param.get("name")
        if param.tag != "xmlparam" or not pname:
            raise ValueError(f"{where}: expected <xmlparam name=...>, got <{param.tag}>")
        expected = signature.get(pname.lower())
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


def read_script(path: Path) -> list[Step]:
    """The checked steps of the script file at `path`; a file too large is refused unread."""
    data = read_at_most(path, MAX_SCRIPT_CHARS, "a MeshLab filter script")
    try:
        return parse_script(data.decode())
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


def _check_ours(step: Step) -> None:
    for name, (kind, value) in step.params.items():
        if name not in PARAMETERS:
            raise ValueError(f"{step.where()}: unknown parameter {name!r}; known: "
                             f"{', '.join(PARAMETERS)}")
        if kind != PARAMETERS[name][0]:
            raise ValueError(f"{step.where()}: parameter {name!r} must be "
                             f"{PARAMETERS[name][0]}, not {kind or 'untyped'}")
        _check_value(step, name, kind, value)
    try:
        options = checked_options(_our_options(step))
        meshlab.check_options(options["viewpoints"], options["smoothing"],
                              options["importance"], options["colour"])
    except ValueError as error:
        raise ValueError(f"{step.where()}: {error}") from None


def python_filter_name(script_name: str) -> str:
    """pymeshlab's method name for a MeshLab filter name, through pymeshlab's rename table."""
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
def stock_signature(method: str) -> dict[str, str]:
    """Parameter names (lower case) -> pymeshlab type names of a stock filter method."""
    listing = _native_output(lambda: pymeshlab.print_filter_parameter_list(method))
    return {m.group(1): m.group(2).strip()
            for m in re.finditer(r"^\t(\w+) : (.+?)(?: = .*)?$", listing, re.MULTILINE)}


def _check_stock(step: Step) -> None:
    """Check names, types and values where pymeshlab tells the filter's signature.

    A few MeshLab names are missing from pymeshlab's rename table; those are checked for value
    syntax here and resolved by pymeshlab when they run.
    """
    method = python_filter_name(step.name)
    known = method in _stock_filters()
    if not known and hasattr(pymeshlab.MeshSet, method):
        raise ValueError(f"{step.where()}: not a mesh filter but pymeshlab's MeshSet.{method}; "
                         "a script holds mesh filters only")
    signature = stock_signature(method) if known else None
    _check_no_files(step, method, signature)
    for name, (kind, value) in step.params.items():
        _check_value(step, name, kind, value)
        if signature is None:
            continue
        expected = signature.get(name.lower())
        if expected is None:
            raise ValueError(f"{step.where()}: unknown parameter {name!r}; pymeshlab's "
                             f"{method} takes {', '.join(signature) or 'none'}")
        if not any(expected.startswith(feed) for feed in _FEEDS[kind]):
            raise ValueError(f"{step.where()}: parameter {name!r} is written as {kind} but "
                             f"{method} takes {expected}")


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

    options = dict(viewpoints=int(value["viewpoints"]),
                   resolution=(int(value["width"]), int(value["height"])),
                   distance=float(value["distance"]), orthographic=flag("orthographic"),
                   smoothing=int(value["smoothing"]),
                   clip=(float(value["clip_low"]), float(value["clip_high"])),
                   tone=enum("tone"),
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
    with tempfile.TemporaryDirectory() as folder:
        script = Path(folder) / "step.mlx"
        script.write_text(f"<FilterScript>{step.xml}</FilterScript>")
        try:
            printed = _native_output(lambda: (meshset.load_filter_script(str(script)),
                                              meshset.apply_filter_script()))
        except pymeshlab.PyMeshLabException as error:
            reason = str(error).strip().splitlines()[0]
            if _REPORTED_FAILURE in reason:
                raise ValueError(f"{step.where()}: not a filter pymeshlab knows") from None
            raise ValueError(f"{step.where()} failed: {reason}") from None
        finally:
            _native_output(meshset.clear_filter_script)
    unknown = re.search(r"parameter (\S+) not required by filter", printed)
    if unknown:
        raise ValueError(f"{step.where()}: unknown parameter {unknown.group(1)!r}")


def run_script(meshset: pymeshlab.MeshSet, steps: list[Step],
               progress: Progress | None = None,
               announce: Callable[[str], None] | None = None) -> list[dict]:
    """Apply the steps to `meshset` in order; returns our filter's report for each of its runs.
    announce(text) is told each step as it begins; progress follows our filter's views."""
    reports = []
    for step in steps:
        if announce is not None:
            announce(f"step {step.position}/{len(steps)}: {step.name}")
        if step.ours:
            try:
                reports.append(meshlab.apply(meshset, **_our_options(step), progress=progress))
            except ValueError as error:
                raise ValueError(f"{step.where()}: {error}") from None
        else:
            _run_stock(meshset, step)
    return reports
