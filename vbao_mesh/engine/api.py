"""`compute`: from a triangle mesh to the viewpoint channel and its occlusion map."""
from __future__ import annotations

import contextlib
import dataclasses
import inspect
import numbers
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ContextManager, Final

import numpy as np
import scipy.sparse

from .cameras import Cameras, UnitFrame, bounding_sphere
from .channel import (ZERO_AREA, Channel, FaceMeasures, OrderedSums, checked_importance,
                      information_channel, stacked_view_sums)
from .levels import checked_quality, estimated_error, levels, map_change, settled
from .mesh import checked_mesh, used_vertices
from .occlusion import (DEFAULT_CLIP, DEFAULT_TONE, checked_clip, checked_tone, face_to_vertex,
                        occlusion_from_pmi, smooth_vertex_values)
from .raster import (HostCounts, Progress, Rasteriser, checked_flag, checked_resolution,
                     stacked_counts)
from .sphere import COUNTS, viewpoint_directions
from .texels import TexelChannel, TexelPass
from .visibility import DEFAULT_MEASURE, VisibilitySums, checked_measure, face_visibility

if TYPE_CHECKING:
    import distributed


@dataclass(frozen=True)
class Result:
    """Everything `compute` found, for V viewpoints and F faces.

    viewpoints (V, 3) float64 unit directions u_v; eyes (V, 3) float64 and target (3,) in mesh
    units; radius R of the bounding sphere in mesh units; distance the factor k (eyes at k R from
    the target); fovy the vertical field of view in radians; resolution (W, H) in pixels;
    orthographic as asked. channel: the `Channel`, whose arrays (p_v, p_o, vmi, mi, pmi, pmi_v,
    seen, a_v) are also properties here (a streamed run makes vmi, mi and pmi_v, and so
    best_view, when one is first read: a second pass over the views, `compute`'s keep_counts).
    visibility (F,) float64 in [0, 1]: formula (8)'s cosine-weighted visible fraction of each
    face over the views (`engine.visibility`), 0 where unseen; None under measure "pmi", where
    it is not computed (it costs a tenth to a third of the run; `reweighted(...,
    measure="visibility")` computes it from kept counts). ao_face (F,) float64 in [0, 1] (1
    open, 0 occluded or unseen) follows the measure:
    "pmi", PMI mapped with the percentiles clip = (low, high) and the tone ("linear" or
    "equalised", `occlusion_from_pmi`); "visibility", the visibility itself (no clip, no tone).
    quality: the target mean |dAO| asked for, or None; level: the sphere level of the views
    (reached, with quality); estimated_error: with quality, the error of the vertex map
    (unsmoothed) against the converged map, (mean, p99) of |dAO|, estimated from how far the map
    moved between levels (`levels.estimated_error`; None at the first level or without).
    seconds: wall time of `compute`; device: the OpenCL device's name (a worker's on a cluster);
    vertices (N, 3) float64 and faces (F, 3) uint32 as checked; pixel_counts: the kept counts
    behind `counts()` (None when they were streamed).
    """

    viewpoints: np.ndarray
    eyes: np.ndarray
    target: np.ndarray
    radius: float
    distance: float
    fovy: float
    resolution: tuple[int, int]
    orthographic: bool
    channel: Channel
    visibility: np.ndarray | None
    ao_face: np.ndarray
    measure: str
    clip: tuple[float, float]
    tone: str
    quality: float | None
    level: int
    estimated_error: tuple[float, float] | None
    seconds: float
    device: str
    vertices: np.ndarray = dataclasses.field(repr=False)
    faces: np.ndarray = dataclasses.field(repr=False)
    pixel_counts: "KeptCounts | None" = dataclasses.field(repr=False)

    p_v = property(lambda self: self.channel.p_v, doc="p(v), (V,) float64, sums to 1")
    p_o = property(lambda self: self.channel.p_o, doc="p(o), (F,) float64, sums to 1")
    a_v = property(lambda self: self.channel.a_v, doc="a_v, pixels each view sees, (V,) float64")
    vmi = property(lambda self: self.channel.vmi,
                   doc="VMI I(v, O) in bits, (V,) float64, NaN for blind views")
    mi = property(lambda self: self.channel.mi, doc="I(V, O) in bits, a float")
    pmi = property(lambda self: self.channel.pmi,
                   doc="PMI I(o, V) in bits, (F,) float64, NaN where unseen")
    pmi_v = property(lambda self: self.channel.pmi_v,
                     doc="PMI(v) (formula 11) in bits, (V,) float64")
    seen = property(lambda self: self.channel.seen, doc="faces with p(o) > 0, (F,) bool")

    @property
    def blind_views(self) -> np.ndarray:
        """Indices (int64) of the views that see no face (p(v) = 0), ascending."""
        return self.channel.blind_views

    @property
    def unseen_faces(self) -> int:
        """How many faces no viewpoint sees (p(o) = 0), an int."""
        return int((~self.seen).sum())

    @property
    def best_view(self) -> int:
        """Index (int) of the view that sees the most PMI (highest PMI(v), the paper's Figure 6);
        `vbao_mesh.applications.views.best_views` ranks more, by PMI, VMI or saliency."""
        return int(np.argmax(self.pmi_v))

    def cameras(self) -> Cameras:
        """The cameras of every view: eyes (V, 3) and target (3,) in mesh units, fovy in radians."""
        return Cameras(self.eyes, self.target, self.fovy, self.resolution, self.orthographic)

    def counts(self) -> scipy.sparse.csr_array:
        """Counts a(v, o) as a sparse (V, F) array, uint32 pixel counts or, with sub-pixel
        faces, floats (see `compute`'s subpixel); ValueError when they were not kept."""
        if self.pixel_counts is None:
            raise ValueError("the pixel counts were streamed into the channel, not kept "
                             "(keep_counts=False, or None and more than "
                             f"{KEEP_COUNTS_BYTES >> 20} MiB of them): pass keep_counts=True to "
                             "compute to keep them")
        return self.pixel_counts.matrix()

    def ao_vertex(self, smooth: int = 0) -> np.ndarray:
        """AO per vertex, (N,) float64 in [0, 1]: the area-weighted face-to-vertex transfer of
        ao_face over the seen faces, then `smooth` (an int >= 0) passes of vertex smoothing on
        the seen faces' mesh; a vertex no seen face uses gets 0 (SPEC §5)."""
        values = face_to_vertex(self.vertices, self.faces, self.ao_face, self.seen)
        return smooth_vertex_values(self.faces, values, smooth, self.seen)

    def reweighted(self, importance: np.ndarray | None,
                   clip: tuple[float, float] | None = None, tone: str | None = None,
                   measure: str | None = None) -> "Result":
        """A new Result from the same views and counts with another input distribution p(V):
        importance (V,) non-negative weights, or None for the projected areas; another clip
        (low, high) in percent, another tone and another measure (None: this result's). The
        visibility does not depend on p(V); it is computed from the counts where this result
        has none. Needs the counts (ValueError if streamed)."""
        clip = self.clip if clip is None else checked_clip(clip)
        tone = self.tone if tone is None else checked_tone(tone)
        measure = self.measure if measure is None else checked_measure(measure)
        counts = self.counts()
        channel = information_channel(counts, importance)
        visibility = self.visibility
        if visibility is None and measure == "visibility":
            visibility = face_visibility(self.vertices, self.faces, self.cameras(), counts)
        return dataclasses.replace(self, channel=channel, clip=clip, tone=tone, measure=measure,
                                   visibility=visibility,
                                   ao_face=_occlusion(channel, visibility, measure, clip, tone))


ViewSplitter = Callable[[Any, np.ndarray, np.ndarray, Cameras, "str | None", bool],
                        ContextManager[Any]]
_view_splitter: ViewSplitter | None = None


def use_view_splitter(splitter: ViewSplitter) -> None:
    """Set how `compute(client=...)` rasterises on a cluster: splitter(client, vertices (N, 3)
    float64, faces (F, 3) uint32, cameras, device, subpixel) returns a context whose value has
    the local `Rasteriser`'s `count_batches`, `view_sums` and `device_name`. The cluster layer
    provides it (`vbao_mesh.cluster.split_views`) and `import vbao_mesh` sets it, so the engine
    imports nothing above it."""
    global _view_splitter
    _view_splitter = splitter


def checked_distance(distance: float) -> float:
    """The distance factor k as a float > 1, or ValueError (strings and bools too)."""
    if isinstance(distance, (bool, np.bool_)) or not isinstance(distance, numbers.Real):
        raise ValueError(f"distance must be a real number > 1 (in bounding-sphere radii), "
                         f"got {distance!r}")
    if not (np.isfinite(distance) and distance > 1.0):
        raise ValueError(f"distance must be a finite factor > 1 (in bounding-sphere radii), "
                         f"got {distance}")
    return float(distance)


# The paper's method, as `compute`'s keywords: 162 views at 1280x960 (its Table 1's balance),
# perspective eyes at k = 3, pixel-centre counts, and its literal map (the linear tone over PMI's
# min-max, SPEC §5). `compute(vertices, faces, **PAPER)`; the filter takes the same names.
PAPER: Final[Mapping[str, Any]] = MappingProxyType(dict(
    viewpoints=162, resolution=(1280, 960), distance=3.0, orthographic=False, subpixel=False,
    tone="linear", clip=(0.0, 100.0), measure="pmi"))


def compute(vertices: np.ndarray, faces: np.ndarray, *, viewpoints: int | None = None,
            resolution: tuple[int, int] = (1280, 960), distance: float = 3.0,
            orthographic: bool = True, importance: np.ndarray | None = None,
            clip: tuple[float, float] = DEFAULT_CLIP, tone: str = DEFAULT_TONE,
            measure: str = DEFAULT_MEASURE, subpixel: bool = True,
            quality: float | None = None, device: str | None = None,
            progress: Progress | None = None, keep_counts: bool | None = None,
            client: distributed.Client | None = None) -> Result:
    """Viewpoint-based ambient occlusion of a triangle mesh.

    vertices (N, 3) and faces (F, 3) indices; viewpoints a sphere level (0-5) or count (12, 42,
    162, 642, 2562, 10242), default `levels.DEFAULT_VIEWPOINTS` (642; the paper's 162 with its
    other settings: `compute(vertices, faces, **PAPER)`); resolution (W, H) in pixels; distance
    factor k > 1 in bounding-sphere radii; orthographic: parallel rays, the image half-height the
    bounding radius (the default: the directions to infinity AO integrates over, so a face counts
    the same near the eye or far; docs/conventions.md §2), False the paper's perspective pinhole
    eyes at k R; importance (V,) optional weights for p(V); clip (low, high) percentiles of PMI
    over the seen faces where the occlusion map saturates ((0, 100): the paper's min-max); tone,
    how clipped PMI becomes AO: "linear" (with clip (0, 100) the paper's map) or "equalised" (the
    middle of the distribution spread, docs/tone.md); measure, what ao_face holds: "pmi" (the
    paper's PMI map, through clip and tone) or "visibility" (formula (8) from the same counts,
    `engine.visibility`, also kept as Result.visibility; clip and tone do not apply); subpixel: a
    face under 4 pixels in a view counts its visible projected area in pixels there, whether or not
    it wins a pixel centre (False: pixel-centre counts alone, as uint32); quality: a target mean
    |dAO| in (0, 1): the run goes up the sphere's levels from 12 views, rendering only each level's
    new views (a level's views are the first of the next), and stops at the first level whose
    vertex map's estimated error (Result.estimated_error) is at most that on average (and at most
    4x that at the 99th percentile), or at `viewpoints` (default 2562); the result is then, bit for
    bit, that of compute(viewpoints=<the level reached>) (no importance with quality); device a
    part of an OpenCL device's name as `vbao devices` prints it (default the newest PoCL that
    passes the self-test); progress(views_done, views_total) after each batch (with quality the
    total is the level's views; a streamed run on a cluster goes over the views twice, 2V in all).
    keep_counts: True keeps the counts for `Result.counts()`; False streams them into the channel's
    sums, in memory that does not grow with views x faces: VMI, I(V, O) and PMI(v) (and best_view)
    then take a second pass over the views, made when one of them is first read (on a cluster,
    before compute returns; `channel.ViewMeasures`), so that a run read for its map alone
    rasterises the views once; None (default) keeps them while all the views' counts,
    extrapolated from those so far, fit KEEP_COUNTS_BYTES, and streams beyond. The result is the
    same, bit for bit, either way.
    client: a `distributed.Client` whose workers rasterise spans of the views (the mesh goes to
    each worker once) and send back their counts; the result is the same, bit for bit.
    """
    return _computed(vertices, faces, viewpoints, resolution, distance, orthographic, importance,
                     clip, tone, measure, subpixel, quality, device, progress, keep_counts, client,
                     None)


def compute_with_texels(vertices: np.ndarray, faces: np.ndarray, texels: TexelPass,
                        **options: Any) -> tuple[Result, TexelChannel]:
    """`compute(vertices, faces, **options)` (any of its keywords but keep_counts and client),
    and the PMI of the `texels` from the same views, rendered once for both: each batch's
    resolved keys go to the texel kernel as its counts go to the channel (SPEC §7); under
    measure="visibility" their formula (8) visibility too (SPEC §5)."""
    for local in ("keep_counts", "client", "quality"):
        if local in options:
            raise ValueError(f"compute_with_texels takes no {local}")
    bound = inspect.signature(compute).bind(vertices, faces, **options)
    bound.apply_defaults()
    result = _computed(*bound.arguments.values(), texels)
    return result, texels.channel(result.channel, checked_importance(
        bound.arguments["importance"], len(result.viewpoints)))


def _computed(vertices, faces, viewpoints, resolution, distance, orthographic, importance, clip,
              tone, measure, subpixel, quality, device, progress, keep_counts, client,
              texels: TexelPass | None) -> Result:
    """`compute`, whose arguments these are, positionally; with `texels`, their sums made from
    the first pass's keys."""
    start = time.perf_counter()
    clip = checked_clip(clip)
    tone = checked_tone(tone)
    measure = checked_measure(measure)
    vertices, faces = checked_mesh(vertices, faces)
    quality = checked_quality(quality)
    span = levels(viewpoints, quality)
    directions = viewpoint_directions(span[-1]).copy()
    resolution = checked_resolution(resolution)
    distance = checked_distance(distance)
    orthographic = checked_flag("orthographic", orthographic)
    subpixel = checked_flag("subpixel", subpixel)
    if quality is not None and importance is not None:
        raise ValueError("importance needs a fixed number of views: give viewpoints without "
                         "quality")
    weights = checked_importance(importance, len(directions))
    if keep_counts is not None and not isinstance(keep_counts, (bool, np.bool_)):
        raise ValueError(f"keep_counts must be True, False or None, got {keep_counts!r}")
    centre, radius = bounding_sphere(vertices, faces)
    if not radius > 0:
        raise ValueError("the mesh has zero extent: all its vertices coincide")
    if not UnitFrame.around(centre, radius).spans_area(vertices, faces):
        raise ValueError(ZERO_AREA)   # known before the device: no face can cover a pixel
    cameras = Cameras.around(centre, radius, directions, distance, resolution, orthographic)
    if client is None:
        views = contextlib.nullcontext(Rasteriser(vertices, faces, cameras, device,
                                                     subpixel))
    elif _view_splitter is None:
        raise ValueError("compute(client=...) needs the cluster layer: import vbao_mesh")
    else:
        views = _view_splitter(client, vertices, faces, cameras, device, subpixel)
    used = None if quality is None else used_vertices(faces, len(vertices))  # the levels' maps
    previous = estimate = None
    moves: list[tuple[float, float]] = []
    with views as rasteriser:
        run = _LevelRun(rasteriser, keep_counts, weights, progress, texels)
        if measure == "visibility":
            run.visibility = VisibilitySums(vertices, faces, cameras)
        for level in span:
            measures = run.up_to(COUNTS[level], last=level == span[-1])
            if quality is None:
                continue
            ao = face_to_vertex(vertices, faces, run.occlusion(measures, measure, clip, tone),
                                measures.p_o > 0)[used]
            if previous is not None:
                moves.append(map_change(previous, ao))
                estimate = estimated_error(moves)
                if settled(estimate, quality):
                    break
            previous = ao
        channel = run.channel(measures)
    counts = None if run.kept.batches is None else KeptCounts(run.kept.batches)
    visibility = None if run.visibility is None else run.visibility.ao(run.views)
    reached = slice(0, run.views)
    return Result(directions[reached], cameras.eyes[reached], cameras.target, radius, distance,
                  cameras.fovy, resolution, orthographic, channel, visibility,
                  _occlusion(channel, visibility, measure, clip, tone), measure, clip, tone,
                  quality, level, estimate, time.perf_counter() - start, rasteriser.device_name,
                  vertices, faces, counts)


class _LevelRun:
    """The views of a run rendered a stretch at a time (the new views of each level), their
    counts summed in view order (`OrderedSums`, and `visibility`'s sums where it is set) and
    kept or streamed as keep_counts says (`_Kept`); `channel` makes the channel of every view
    so far, bit for bit the one of a run that rendered them at once."""

    def __init__(self, rasteriser, keep_counts: bool | None, weights: np.ndarray | None,
                 progress: Progress | None, texels: TexelPass | None = None):
        self.rasteriser, self.keep, self.weights, self.progress = (rasteriser, keep_counts,
                                                                   weights, progress)
        self.texels = texels   # whose sums the first pass's keys feed (one level only)
        self.sums = OrderedSums(weights)
        self.visibility: VisibilitySums | None = None
        host = None   # where a local rasteriser reads the counts it keeps
        if isinstance(rasteriser, Rasteriser) and texels is None:
            # a run that may stream keeps (so reserves) at most its budget, 8 bytes a non-zero
            host = HostCounts(len(rasteriser.camera_table), rasteriser.n_faces,
                              KEEP_COUNTS_BYTES // 8 if keep_counts is None else None)
        self.kept = _Kept(keep_counts, 0, host)
        self.marks: list[np.ndarray] | None = []   # the first pass's visibility marks
        self.views = 0

    def up_to(self, views: int, last: bool) -> FaceMeasures:
        """Render views self.views..views-1 and return p(v), p(o) and PMI of views 0..views-1;
        `last`: no view follows (the sums are then spent)."""
        span = slice(self.views, views)
        self.kept.views = views
        marks = self._marks(span)
        passes = {} if marks is None else {"visible": marks}
        progress = self.progress and (lambda done, total: self.progress(span.start + done,
                                                                        views))
        reading = {} if self.kept.host is None else {"host": self.kept.host}
        batches = self.kept.passing(
            self.rasteriser.count_batches(progress, views=span, **passes, **reading)
            if self.texels is None
            else self.texels.tapped(self.rasteriser, self.weights, progress, **passes,
                                    face_sums=self.visibility))
        if self.visibility is not None:
            batches = self.visibility.passing(batches)
        self.sums.add(batches)
        self.views = views
        weights = None if self.weights is None else self.weights[:views]
        return FaceMeasures.of(self.sums.total() if last else self.sums.current(), weights)

    def occlusion(self, measures: FaceMeasures, measure: str, clip: tuple[float, float],
                  tone: str) -> np.ndarray:
        """ao_face (F,) of the views so far, from their `measures` (`_occlusion`)."""
        if measure == "visibility":
            return self.visibility.ao(self.views)
        return occlusion_from_pmi(measures.pmi, clip, tone)

    def _marks(self, span: slice) -> np.ndarray | None:
        """Zeroed marks for the views of `span` while the marks of every view so far may be
        kept (`_visibility_masks`), else None from then on."""
        if self.marks is not None:
            marks = _visibility_masks(self.rasteriser, self.keep, span.stop - span.start,
                                      span.stop)
            self.marks = None if marks is None else [*self.marks, marks]
        return None if self.marks is None else self.marks[-1]

    def channel(self, measures: FaceMeasures) -> Channel:
        """The channel of views 0..self.views-1 from their `measures`: the kept counts' view
        sums, or those of a second pass over the views (only the faces each saw, when marked),
        made by the local rasteriser when the view measures are first read (`ViewMeasures`),
        on a cluster now, while its workers hold the mesh."""
        per_face = measures.per_face
        if self.kept.batches is not None:
            return measures.channel(stacked_view_sums(self.kept.batches, per_face))
        passes = {}
        if self.marks is not None:  # a cluster keeps no marks
            passes["visible"] = (self.marks[0] if len(self.marks) == 1
                                 else np.concatenate(self.marks))
        rasteriser, views = self.rasteriser, slice(0, self.views)

        def second_pass(per_face: np.ndarray, progress: Progress | None) -> np.ndarray:
            return rasteriser.view_sums(per_face, _second_pass(progress), views=views, **passes)
        if isinstance(rasteriser, Rasteriser):
            return measures.channel(second_pass)
        return measures.channel(second_pass(per_face, self.progress))


def _occlusion(channel: Channel, visibility: np.ndarray | None, measure: str,
               clip: tuple[float, float], tone: str) -> np.ndarray:
    """ao_face (F,): PMI through clip and tone, or the visibility as it is."""
    if measure == "visibility":
        return visibility
    return occlusion_from_pmi(channel.pmi, clip, tone)


VISIBLE_BYTES = 512 << 20  # marks of the faces each view sees, a bit per face, that a run
# that may stream keeps for its second pass, which then rasterises only those faces


def _visibility_masks(rasteriser, keep_counts: bool | None, views: int,
                      kept_views: int) -> np.ndarray | None:
    """Zeroed marks of `views` views for the local rasteriser's first pass where the counts may
    be streamed and the marks of `kept_views` views fit VISIBLE_BYTES; else None (the second
    pass rasterises every face)."""
    if keep_counts is True or not isinstance(rasteriser, Rasteriser):
        return None
    if kept_views * rasteriser.mark_words * 4 > VISIBLE_BYTES:
        return None
    return rasteriser.visibility_masks(views)


def _second_pass(progress: Progress | None) -> Progress | None:
    """Progress of a streamed run's second pass over the views (on a cluster in compute, else
    when `ViewMeasures.made(progress)`): each view counts twice."""
    if progress is None:
        return None
    return lambda done, total: progress(total + done, 2 * total)


KEEP_COUNTS_BYTES = 1 << 30  # kept non-zeros (8 bytes each) beyond which keep_counts=None streams


class KeptCounts:
    """Kept batches of counts, stacked into one sparse (V, F) array when first asked for (until
    then the counts are held once, in their batches)."""

    def __init__(self, batches: list[scipy.sparse.csr_array]):
        self._batches: list[scipy.sparse.csr_array] | None = batches
        self._stacked: scipy.sparse.csr_array | None = None

    def matrix(self) -> scipy.sparse.csr_array:
        if self._stacked is None:
            self._stacked = stacked_counts(self._batches)
            self._batches = None
        return self._stacked


class _Kept:
    """The batches of counts that pass through, kept as `keep` says (None: while the counts of
    all `views`, extrapolated from the batches so far, fit the budget). A batch owns its arrays,
    or lies in the `host` arrays (a local rasteriser's, while the counts are kept) right after
    the batch before: kept, it holds no more memory than its counts."""

    def __init__(self, keep: bool | None, views: int, host: HostCounts | None = None):
        self.keep, self.views = keep, views
        self.batches: list[scipy.sparse.csr_array] | None = [] if keep is not False else None
        self.host = host if self.batches is not None else None
        self.nbytes = self.rows = 0

    def passing(self, batches: Iterator[scipy.sparse.csr_array]
                ) -> Iterator[scipy.sparse.csr_array]:
        for batch in batches:
            if self.batches is not None:
                self.batches.append(batch)
                self.nbytes += batch.data.nbytes + batch.indices.nbytes
                self.rows += batch.shape[0]
                if self.keep is None and self.nbytes * self.views > KEEP_COUNTS_BYTES * self.rows:
                    self.batches = None
                    if self.host is not None:
                        self.host.stop()
            yield batch
