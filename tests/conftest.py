"""Shared fixtures: the real meshes beside the checkout (../shared/models).

Where they are missing the tests that need them skip, except under CI=true, where a missing
model fails the run loudly: CI must not stay green because the test data went away."""
import os
import shutil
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


TRIVIAL_KERNEL = "__kernel void one(__global int *a) { a[0] = 1; }"


def compiler_refusal(device) -> str | None:
    """Why `device`'s OpenCL compiler builds no kernel at all on this machine (pip's PoCL 3.0,
    LLVM 14, on a CPU LLVM 14 does not know, AMD Zen 5: "unknown target CPU 'generic'"), or
    None where it builds a one-line kernel. Such a platform cannot run any test of vbao's
    kernels; vbao refuses it, naming the cause (tests/test_devices.py)."""
    import pyopencl as cl

    from vbao_mesh.engine.opencl import build_error
    program = cl.Program(cl.Context([device]), TRIVIAL_KERNEL)
    try:
        program.build()
    except cl.Error as error:
        return build_error(program, device) or str(error).splitlines()[0]
    return None


def opencl_platforms() -> list:
    """One pytest param per OpenCL device with double precision, its device name as value and
    its platform ("pocl-3.1+debian", say) in the test's id: the exactness tests run on each.
    A device whose compiler builds no kernel at all here is skipped, with the compiler's
    words as the reason."""
    from pyopencl import device_type

    from vbao_mesh.engine.opencl import all_devices, device_name, platform_version
    params = []
    for device in all_devices():
        if "cl_khr_fp64" not in device.extensions:
            continue
        refusal = compiler_refusal(device)
        marks = [] if refusal is None else [pytest.mark.skip(
            reason=f"{device_name(device)} builds no OpenCL kernel on this CPU: {refusal}")]
        params.append(pytest.param(device_name(device), marks=marks,
                                   id=platform_version(device.platform).lower().replace(" ", "-")
                                   + ("" if device.type & device_type.CPU else "-" + device.name)))
    return params


PLATFORMS = opencl_platforms()
USABLE = [param for param in PLATFORMS if not param.marks]  # those whose compiler works here


@pytest.fixture
def usable_device() -> str:
    """The name of the first device whose compiler builds kernels here; the test skips where
    none does (pip's PoCL alone on AMD Zen 5), with the compilers' words."""
    if not USABLE:
        pytest.skip("no OpenCL device builds kernels here: "
                    + ("; ".join(mark.kwargs["reason"] for param in PLATFORMS
                                 for mark in param.marks) or "no device"))
    return USABLE[0].values[0]


@pytest.fixture
def work(tmp_path) -> Path:
    """A scratch folder holding dragon.ply (the bundled mesh), where a run of `vbao` may write
    its output, or leave a core file."""
    from vbao_mesh.meshlab.meshfile import default_mesh_path
    folder = tmp_path / "work"
    folder.mkdir()
    shutil.copyfile(default_mesh_path(), folder / "dragon.ply")
    return folder


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Where no OpenCL device builds kernels here (pip's PoCL alone on AMD Zen 5), a test that
    needed one, and got vbao's one-line refusal (DeviceError, raised or behind the error
    raised, or its line written by a `vbao` the test ran, in this process or a child, and
    shown in the failure or the output captured), is skipped with that line."""
    outcome = yield
    report = outcome.get_result()
    if USABLE or call.excinfo is None or report.when == "teardown":
        return
    from vbao_mesh.engine.opencl import DeviceError
    error = call.excinfo.value
    while error is not None and not isinstance(error, DeviceError):
        error = error.__cause__ or error.__context__
    if error is None:
        shown = "\n".join([report.longreprtext, *(text for _, text in report.sections)])
        error = next((line.strip() for line in shown.splitlines() if REFUSAL in line), None)
    if error is not None:
        report.outcome = "skipped"
        report.longrepr = (str(item.path), item.location[1] or 0,
                           f"Skipped: no OpenCL device builds kernels here: {error}")


REFUSAL = "cannot build vbao's kernels"  # DeviceError's words for a device whose compiler fails


@pytest.fixture(scope="session")
def warm(tmp_path_factory) -> dict[str, str]:
    """Per usable device, a kernel cache folder holding its genuine kernels, to name as
    POCL_CACHE_DIR (this process builds them into its own kernel cache, which is copied): a
    run whose planted fault leaves one kernel file as it is builds only the other."""
    from vbao_mesh.engine import kernelcache, probe
    folders = {}
    for param in USABLE:
        probe.runtime(param.values[0])
        folders[param.values[0]] = str(tmp_path_factory.mktemp("pocl") / "pocl")
        shutil.copytree(kernelcache.prepare().folder, folders[param.values[0]],
                        ignore=shutil.ignore_patterns("tempfile_*"))
    return folders
