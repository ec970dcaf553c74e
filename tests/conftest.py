"""Shared fixtures: the real meshes beside the checkout (../shared/models) when present."""
import os
from pathlib import Path

import pytest

MODELS = Path(os.environ.get("VBAO_MODELS", Path(__file__).resolve().parents[2] / "shared" / "models"))


@pytest.fixture(scope="session")
def model_path():
    """Path of a named mesh in ../shared/models; skips where the test data is not laid out."""
    def path(name: str) -> Path:
        found = MODELS / name
        if not found.is_file():
            pytest.skip(f"test data {found} is not present")
        return found
    return path
