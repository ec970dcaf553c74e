"""Files shipped beside the code: kernels/*.cl and filters/*.mlx, installed as package data."""
from __future__ import annotations

from importlib import resources
from pathlib import Path


def shipped_file(folder: str, name: str) -> Path:
    """Path of `folder/name` (folder 'kernels' or 'filters'), installed or in a source tree."""
    try:
        return Path(str(resources.files(f"vbao_mesh.{folder}").joinpath(name)))
    except ModuleNotFoundError:  # running from a source tree that was not installed
        return Path(__file__).resolve().parent.parent / folder / name
