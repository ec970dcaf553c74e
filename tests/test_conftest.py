"""The real-mesh tests skip where ../shared/models is absent, and fail the run under CI=true."""
from pathlib import Path

import pytest

WANTS_A_MODEL = """
def test_needs_a_model(model_path):
    assert model_path("dragon.ply").is_file()
"""


@pytest.mark.parametrize("ci, outcome", [("", "skipped"), ("true", "failed")])
def test_missing_models_skip_locally_and_fail_loudly_on_ci(pytester, monkeypatch, tmp_path,
                                                           ci, outcome):
    monkeypatch.setenv("VBAO_MODELS", str(tmp_path / "no-models-here"))
    monkeypatch.setenv("CI", ci)
    pytester.makeconftest((Path(__file__).parent / "conftest.py").read_text())
    pytester.makepyfile(WANTS_A_MODEL)
    run = pytester.runpytest("-q")
    run.assert_outcomes(**{outcome: 1})
    if ci:
        assert run.ret != 0
        run.stdout.fnmatch_lines(["*no-models-here*is not present (CI=true*"])
