"""The annotations are checked (pyproject.toml [tool.mypy]): type hints throughout, and
true, so that a reader can rely on them and the estimator stays compilable by mypyc
(which refuses code mypy rejects; docs/performance.md § 2.1)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _mypy(tmp_path: Path, *targets: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"),
                           "--cache-dir", str(tmp_path / "cache"), "--no-error-summary", *targets],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_the_package_type_checks(tmp_path):
    r = _mypy(tmp_path)  # the files of [tool.mypy]: src/tyrewatch
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_check_finds_a_wrong_annotation(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f(x: int) -> str:\n    return x\n")
    r = _mypy(tmp_path, str(bad))
    assert r.returncode == 1, r.stdout
    assert 'Incompatible return value type (got "int", expected "str")' in r.stdout, r.stdout
