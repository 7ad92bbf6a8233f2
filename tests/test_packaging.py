"""A regular (non-editable) install ships the bundled suites, profiles and report templates."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_wheel_ships_suites_profiles_and_templates(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", "build", "reports", "*.egg-info", "__pycache__", ".pytest_cache"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(tmp_path), str(src)], check=True, capture_output=True)
    wheel = next(tmp_path.glob("toknet_bench-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for suite in (ROOT / "problems").glob("*.toml"):
        assert f"toknet_bench/bundled_problems/{suite.name}" in names
    for profile in (ROOT / "solvers").glob("*.toml"):
        assert f"toknet_bench/bundled_profiles/{profile.name}" in names
    assert any(n.startswith("toknet_bench/report/templates/") for n in names)
    assert "toknet_bench/report/static/plotly-basic.min.js" in names
    assert "toknet_bench/columns.py" in names
    assert not any("browser" in n or "chromium" in n for n in names)  # test tooling stays out
