"""Shared fixtures: the real meshes beside the checkout (../shared/models).

Where they are missing the tests that need them skip, except under CI=true, where a missing
model fails the run loudly: CI must not stay green because the test data went away."""
import os
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

MODELS = Path(os.environ.get("VBAO_MODELS",
                             Path(__file__).resolve().parents[2] / "shared" / "models"))


def on_ci() -> bool:
    return os.environ.get("CI", "").lower() == "true"


@pytest.fixture(scope="session")
def model_path():
    """Path of a named mesh in ../shared/models; skips where the test data is not laid out,
    fails under CI=true."""
    def path(name: str) -> Path:
        found = MODELS / name
        if not found.is_file():
            message = f"test data {found} is not present"
            if on_ci():
                pytest.fail(f"{message} (CI=true: the real-mesh tests must run)", pytrace=False)
            pytest.skip(message)
        return found
    return path


def opencl_platforms() -> list:
    """One pytest param per OpenCL device with double precision, its device name as value and
    its platform ("pocl-3.1+debian", say) in the test's id: the exactness tests run on each."""
    from pyopencl import device_type

    from vbao_mesh.engine.opencl import all_devices, device_name, platform_version
    return [pytest.param(device_name(device), id=platform_version(device.platform).lower()
                         .replace(" ", "-")
                         + ("" if device.type & device_type.CPU else "-" + device.name))
            for device in all_devices() if "cl_khr_fp64" in device.extensions]


PLATFORMS = opencl_platforms()
