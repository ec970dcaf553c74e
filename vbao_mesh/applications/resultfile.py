"""A small result file: the channel's per-view and per-face arrays in a NumPy `.npz`.

Format "vbao-result" version 1 holds viewpoints (V, 3) unit directions, p_v, pmi_v and vmi
(V,), pmi (F,) in bits (NaN where unseen) and ao_face (F,) in [0, 1], plus the resolution
(W, H) in pixels, the distance factor and whether views were orthographic. No pickles.
"""
from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from ..engine.api import Result
from ..files import opened_file

MAX_RESULT_BYTES = 1 << 30  # 1 GiB: 16 bytes a face, so 67 million faces
FORMAT = "vbao-result"
VERSION = 1


@dataclass(frozen=True)
class SavedResult:
    """The arrays a result file holds; shapes as in `Result`."""

    viewpoints: np.ndarray
    p_v: np.ndarray
    pmi_v: np.ndarray
    vmi: np.ndarray
    pmi: np.ndarray
    ao_face: np.ndarray
    resolution: tuple[int, int]
    distance: float
    orthographic: bool


def save_result(result: Result, path: str | Path) -> None:
    """Write `result`'s arrays to `path` (any name; no suffix is added)."""
    with open(path, "wb") as file:
        np.savez_compressed(file, format=FORMAT, version=VERSION, viewpoints=result.viewpoints,
                            p_v=result.p_v, pmi_v=result.pmi_v, vmi=result.vmi, pmi=result.pmi,
                            ao_face=result.ao_face, resolution=np.asarray(result.resolution),
                            distance=result.distance, orthographic=result.orthographic)


def _inflated_size(file: BinaryIO) -> int:
    """What the members of the open zip `file` say they inflate to, read from its directory
    alone (0 for a file that is no zip: np.load says why)."""
    try:
        with zipfile.ZipFile(file) as archive:
            return sum(member.file_size for member in archive.infolist())
    except (OSError, zipfile.BadZipFile):
        return 0


def load_result(path: str | Path) -> SavedResult:
    """The result saved at `path`, or ValueError saying why it cannot be read. The file is
    opened once: what its size check saw is what is read."""
    path = Path(path)
    with opened_file(path) as file:
        inflated = _inflated_size(file)
        if inflated > MAX_RESULT_BYTES:
            raise ValueError(f"{path}: inflates to {inflated:,} bytes, more than a result file "
                             f"holds (at most {MAX_RESULT_BYTES:,}); refusing to read it")
        file.seek(0)
        try:
            with np.load(file, allow_pickle=False) as stored:
                arrays = {name: stored[name] for name in stored.files}
        except (OSError, ValueError, EOFError, MemoryError, zipfile.BadZipFile) as error:
            reason = "pickled" if "pickle" in str(error) else type(error).__name__  # unquoted
            raise ValueError(f"{path}: not a vbao result file ({reason})") from None
    if str(arrays.get("format", "")) != FORMAT:
        raise ValueError(f"{path}: not a vbao result file (no format '{FORMAT}')")
    if int(arrays.get("version", -1)) != VERSION:
        raise ValueError(f"{path}: result file version {arrays.get('version')} is not "
                         f"supported (this is version {VERSION})")
    missing = [field for field in SavedResult.__dataclass_fields__ if field not in arrays]
    if missing:
        raise ValueError(f"{path}: result file lacks {', '.join(missing)}")
    saved = SavedResult(arrays["viewpoints"], arrays["p_v"], arrays["pmi_v"], arrays["vmi"],
                        arrays["pmi"], arrays["ao_face"],
                        tuple(int(side) for side in arrays["resolution"]),
                        float(arrays["distance"]), bool(arrays["orthographic"]))
    views = len(saved.viewpoints)
    if (saved.viewpoints.shape != (views, 3) or
            any(a.shape != (views,) for a in (saved.p_v, saved.pmi_v, saved.vmi)) or
            saved.pmi.shape != saved.ao_face.shape or saved.pmi.ndim != 1 or
            len(saved.resolution) != 2):
        raise ValueError(f"{path}: result file arrays have inconsistent shapes")
    if not (np.isfinite(saved.viewpoints).all() and np.isfinite(saved.pmi_v).all()):
        raise ValueError(f"{path}: result file has NaN or infinite viewpoints or PMI(v)")
    return saved
