"""Viewpoint selection: views ranked by the PMI they see (paper, formula 11), by VMI or by saliency
(the paper's ref. 9), a greedy representative set of views, and cameras ready to render any view.

A picture's view (`parse_view`) is "best" or "worst" by PMI(v), an index into the viewpoint
sphere, or (azimuth, elevation) in degrees: azimuth turns about +Y from +Z towards +X, elevation
rises from the XZ plane towards +Y, so (0, 0) looks from +Z and (90, 0) from +X.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.special import xlogy

from ..engine.cameras import Cameras, bounding_sphere
from ..engine.channel import joint_matrix
from ..engine.sphere import COUNTS, level_of, viewpoint_directions
from .saliency import viewpoint_saliency

if TYPE_CHECKING:
    from ..engine.api import Result

RANKINGS = ("pmi", "vmi", "saliency")
LN2 = np.log(2.0)
View = str | int | tuple[float, float]
RANKED_VIEWS = ("best", "worst")
PICTURE_DISTANCE = 3.0  # camera distance of a picture in bounding-sphere radii


def view_scores(result: "Result", by: str = "pmi") -> np.ndarray:
    """Score per view (V,), higher is better: PMI(v) for "pmi", -I(v, O) for "vmi" (the minimum
    VMI is the most representative view), viewpoint saliency for "saliency"; -inf for blind views.
    """
    if by == "pmi":
        score = result.pmi_v
    elif by == "vmi":
        score = -result.vmi
    elif by == "saliency":
        score = viewpoint_saliency(result)
    else:
        raise ValueError(f"views are ranked by one of {', '.join(RANKINGS)}; got {by!r}")
    return np.where((result.a_v > 0) & ~np.isnan(score), score, -np.inf)


def ranked_views(result: "Result", by: str = "pmi") -> np.ndarray:
    """Every view index (V,), best first by `view_scores`; ties keep the lower index first and
    blind views come last."""
    return np.argsort(-view_scores(result, by), kind="stable")


def checked_count(n: int, views: int) -> int:
    """`n` as an int in 1..views, or ValueError."""
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or not 1 <= n <= views:
        raise ValueError(f"the number of views must be an integer in 1..{views}, got {n!r}")
    return int(n)


def sphere_size(viewpoints: int) -> int | None:
    """The number of views of the sphere `viewpoints` names (a level or a count, as compute
    takes it), None where it names none (compute says so)."""
    try:
        return COUNTS[level_of(viewpoints)]
    except ValueError:
        return None


def check_index(view: View, viewpoints: int) -> None:
    """ValueError, as `view_direction` words it, where `view` is an index out of range of the
    sphere `viewpoints` names: known from the arguments, before any work (and the device)."""
    if isinstance(view, int) and sphere_size(viewpoints) is not None:
        view_direction(view, viewpoint_directions(viewpoints))


def best_views(result: "Result", n: int = 1, by: str = "pmi") -> np.ndarray:
    """The `n` best view indices (n,), best first (see `ranked_views`)."""
    return ranked_views(result, by)[:checked_count(n, len(result.viewpoints))]


def worst_views(result: "Result", n: int = 1, by: str = "pmi") -> np.ndarray:
    """The `n` worst of the views that see the mesh, worst first (fewer if fewer see it)."""
    n = checked_count(n, len(result.viewpoints))
    ranked = ranked_views(result, by)
    return ranked[result.a_v[ranked] > 0][::-1][:n]


def representative_views(result: "Result", n: int,
                         ratio: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Greedy set of up to `n` views that together see the mesh as the whole sphere does (ref. 9).

    The minimum-VMI view comes first; each step then adds the view whose merge with those chosen
    gives the merged view v^ of least VMI, where p(v^) = sum p(v) and
    p(O|v^) = sum p(v) p(O|v) / p(v^) over the chosen views, against the channel's p(O).
    Stops after `n` views, when I(v^, O) / I(V, O) falls below `ratio` (that last view is kept;
    0 never stops early), or when no view with p(v) > 0 is left.
    Returns the chosen view indices (k,) in order and I(v^, O) in bits after each addition (k,).
    """
    views, faces = len(result.viewpoints), len(result.p_o)
    n = checked_count(n, views)
    if not (np.isfinite(ratio) and 0.0 <= ratio <= 1.0):
        raise ValueError(f"the stopping ratio I(v^, O) / I(V, O) must lie in [0, 1], got {ratio}")
    joint = joint_matrix(result.counts(), result.channel)  # q(v, o) = p(v) p(o|v)
    entries = joint.tocoo()
    rows, cols, q = entries.row, entries.col, entries.data
    p_o, p_v = result.p_o, result.p_v

    def information(mass: np.ndarray, where: np.ndarray) -> np.ndarray:
        """m log2(m / p(o)) for merged masses m = p(v^) p(o|v^) on faces `where` (0 log 0 = 0)."""
        return xlogy(mass, mass / p_o[where]) / LN2

    merged = np.zeros(faces)   # p(v^) p(o|v^)
    merged_p, merged_sum = 0.0, 0.0  # p(v^) and sum_o merged log2(merged / p(o))
    available = p_v > 0
    chosen, merged_vmi = [], []
    while len(chosen) < n and available.any():
        before = merged[cols]
        gain = np.bincount(rows, information(before + q, cols) - information(before, cols), views)
        candidate_p = merged_p + p_v
        with np.errstate(divide="ignore", invalid="ignore"):
            candidate_vmi = (merged_sum + gain) / candidate_p - np.log2(candidate_p)
        view = int(np.argmin(np.where(available, candidate_vmi, np.inf)))
        row = slice(joint.indptr[view], joint.indptr[view + 1])
        merged[cols[row]] += q[row]
        merged_p += p_v[view]
        seen = merged > 0
        merged_sum = float(information(merged[seen], seen).sum())
        chosen.append(view)
        merged_vmi.append(merged_sum / merged_p - np.log2(merged_p))
        available[view] = False
        if result.mi > 0 and merged_vmi[-1] / result.mi < ratio:
            break
    return np.array(chosen, dtype=np.int64), np.array(merged_vmi)


def view_camera(result: "Result", view: int) -> dict:
    """A camera to render view `view` as the channel saw it, in plain Python types.

    eye, target (mesh units), up (unit image-up vector), forward (unit viewing direction),
    fovy_deg and fovy_rad (vertical field of view), width and height (pixels), orthographic, and
    half_height (image half-height in mesh units for orthographic views, None for perspective).
    """
    views = len(result.viewpoints)
    if not isinstance(view, (int, np.integer)) or not 0 <= view < views:
        raise ValueError(f"view index must be an integer in 0..{views - 1}, got {view!r}")
    cameras = result.cameras()
    _, up, forward = cameras.frames()
    width, height = result.resolution
    return dict(eye=cameras.eyes[view].tolist(), target=cameras.target.tolist(),
                up=up[view].tolist(), forward=forward[view].tolist(),
                fovy_deg=float(np.degrees(result.fovy)), fovy_rad=float(result.fovy),
                width=int(width), height=int(height), orthographic=bool(result.orthographic),
                half_height=float(result.radius) if result.orthographic else None)


def parse_view(text: str) -> View:
    """'best', 'worst', an integer index, or 'AZ,EL' in degrees; ValueError otherwise."""
    text = text.strip().lower()
    if text in RANKED_VIEWS:
        return text
    try:
        if "," in text:
            azimuth, elevation = (float(part) for part in text.split(","))
            if not (np.isfinite(azimuth) and -90.0 <= elevation <= 90.0):
                raise ValueError
            return azimuth, elevation
        return int(text)
    except ValueError:
        raise ValueError(f"view must be best, worst, a viewpoint index or AZ,EL in degrees "
                         f"(elevation -90..90), got {text!r}") from None


def needs_channel(view: View) -> bool:
    """Whether the view is ranked by PMI(v), so the channel must be computed to find it."""
    return view in RANKED_VIEWS


def direction_from_angles(azimuth: float, elevation: float) -> np.ndarray:
    """Unit direction (3,) from the target towards the eye, for angles in degrees."""
    az, el = np.radians(azimuth), np.radians(elevation)
    return np.array([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)])


def view_direction(view: View, viewpoints: np.ndarray,
                   result: "Result | None" = None) -> np.ndarray:
    """Unit direction (3,) towards the eye of a picture's view: viewpoints (V, 3) for an index,
    the result's PMI(v) ranking (`best_views`, `worst_views`) for best and worst."""
    if isinstance(view, tuple):
        return direction_from_angles(*view)
    if needs_channel(view):
        if result is None:
            raise ValueError(f"the {view} view needs PMI(v), which was not computed")
        ranked = best_views(result) if view == "best" else worst_views(result)
        return result.viewpoints[ranked[0]]
    if not 0 <= view < len(viewpoints):
        raise ValueError(f"viewpoint index {view} is out of range 0..{len(viewpoints) - 1}")
    return viewpoints[view]


def picture_camera(vertices: np.ndarray, faces: np.ndarray, direction: np.ndarray,
                   size: tuple[int, int]) -> Cameras:
    """One perspective camera PICTURE_DISTANCE bounding radii from the bounding-sphere centre
    along `direction` (3,), the sphere filling the image height; size (W, H) in pixels."""
    centre, radius = bounding_sphere(vertices, faces)
    return Cameras.around(centre, radius, np.asarray(direction, dtype=np.float64)[None, :],
                          PICTURE_DISTANCE, size)
