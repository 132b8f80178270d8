"""The optional compiled build (hatch_build.py): ``TYREWATCH_COMPILE=1 pip install .``.

The wheel is built as a user builds it (pip, build isolation, the hook's pinned mypy),
installed into a folder of its own, and a replay run from it must import the estimator's
extension modules and write the same CSV, byte for byte, as the interpreted estimator of
this checkout. Without the variable the wheel is pure Python. The build takes 1-3 minutes.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def _hook_modules() -> tuple[str, ...]:
    """hatch_build.MODULES, read without importing the hook (hatchling is a build
    dependency, not installed in the test environment)."""
    tree = ast.parse((ROOT / "hatch_build.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "MODULES" for t in node.targets):
            return tuple(ast.literal_eval(node.value))
    raise AssertionError("hatch_build.py has no MODULES")


MODULES = _hook_modules()

pytestmark = pytest.mark.slow


def _wheel(tmp: Path, compile_: bool) -> Path:
    env = {**os.environ, "TYREWATCH_COMPILE": "1" if compile_ else "0"}
    out = tmp / ("compiled" if compile_ else "pure")
    run = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
                         env=env, capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    (wheel,) = out.glob("tyrewatch-*.whl")
    return wheel


@pytest.fixture(scope="module")
def compiled(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("compiled")
    wheel = _wheel(tmp, True)
    site = tmp / "site"
    with zipfile.ZipFile(wheel) as z:
        z.extractall(site)
    return wheel, site


def test_the_compiled_wheel_holds_the_estimator_as_extension_modules(compiled):
    wheel, _ = compiled
    assert "-cp3" in wheel.name and "none-any" not in wheel.name, wheel.name  # a platform wheel
    names = zipfile.ZipFile(wheel).namelist()
    for m in MODULES:
        assert any(n.startswith(f"tyrewatch/estimator/{m}.") and n.endswith(".so") for n in names), m
        assert f"tyrewatch/estimator/{m}.py" in names  # the source stays beside it
    assert not any(n.startswith("tyrewatch/estimator/reference.") and n.endswith(".so") for n in names)
    # The compile ran on a copy: the checkout has no extension module an editable install would pick up.
    assert not list((ROOT / "src").rglob("*.so"))


@pytest.mark.parametrize(("drive", "config"), [("dlc", None), ("step_steer", "dlc")],
                         ids=["dlc", "step_steer-weighed"])
def test_compiled_replay_equals_the_interpreted_one(compiled, simulated, tmp_path, drive, config):
    """Byte-identical CSVs; the second drive with the other loading's config, so that the
    trailer is weighed and the estimator rebuilt (estimator/payload.py) in compiled code."""
    _, site = compiled
    folder = simulated(drive)
    vehicle = folder / "vehicle.toml" if config is None else ROOT / "config" / f"{config}.toml"
    script = (
        "import sys, tyrewatch.estimator.core as c, tyrewatch.estimator.vertical as v\n"
        "assert c.__file__.endswith('.so') and v.__file__.endswith('.so'), (c.__file__, v.__file__)\n"
        "from tyrewatch.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n")
    args = ["replay", str(folder / "drive.log"), "--config", str(vehicle)]
    env = {**os.environ, "PYTHONPATH": str(site)}
    run = subprocess.run([sys.executable, "-c", script, *args, "--csv", str(tmp_path / "compiled.csv")],
                         env=env, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    if config is not None:
        assert "weighed by its bellows at 1.01 s: 19550 kg" in run.stdout, run.stdout
    from tyrewatch.cli import main

    assert main([*args, "--csv", str(tmp_path / "interpreted.csv")]) == 0
    import tyrewatch.estimator.core as here

    assert here.__file__.endswith(".py")  # this process runs the checkout's interpreted code
    compiled_csv = (tmp_path / "compiled.csv").read_bytes()
    assert len(compiled_csv) > 100_000
    assert compiled_csv == (tmp_path / "interpreted.csv").read_bytes()


def test_without_the_variable_the_wheel_is_pure_python(tmp_path):
    wheel = _wheel(tmp_path, False)
    assert wheel.name.endswith("-py3-none-any.whl"), wheel.name
    assert not any(n.endswith(".so") for n in zipfile.ZipFile(wheel).namelist())
