"""The code base is ruff-clean (lint and format), as the project promises."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

from .conftest import REPO


def _ruff() -> list[str]:
    exe = shutil.which("ruff")
    if exe is None:
        pytest.fail("ruff is not installed: install the test extra (pip install -e '.[test]')")
    return [exe]


def test_ruff_check():
    proc = subprocess.run([*_ruff(), "check", "."], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_ruff_format():
    proc = subprocess.run(
        [*_ruff(), "format", "--check", "."], cwd=REPO, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_package_is_typed():
    import smc_pin

    assert (REPO / "smc_pin" / "py.typed").exists() and sys.modules[smc_pin.__name__]


@pytest.mark.slow
def test_mypy_with_the_projects_settings():
    """``py.typed`` is a promise: the package type-checks with pyproject.toml's settings."""
    proc = subprocess.run([sys.executable, "-m", "mypy"], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.slow
def test_the_documentation_site_builds_strict(tmp_path):
    """Every page, link and API reference of the site resolves (mkdocs build --strict)."""
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
        cwd=REPO, capture_output=True, text=True, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    reference = (tmp_path / "site" / "reference" / "config" / "index.html").read_text()
    for key in ("gamma1", "payload_frame", "residual_compensation", "outlier_threshold"):
        assert key in reference, key


def test_every_config_key_says_what_it_means():
    """The configuration reference (generated from the schema's docstrings and comments) has a
    meaning on every row: a docstring one line off leaves a key blank there."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("docs_hooks", REPO / "docs" / "hooks.py")
    assert spec is not None and spec.loader is not None
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    rows = [line for line in hooks.config_reference().splitlines() if line.startswith("| `")]
    assert len(rows) > 100
    blank = [row for row in rows if not row.rstrip("| ").split("|")[-1].strip()]
    assert blank == [], blank
