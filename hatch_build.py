"""Optional build step: the estimator core compiled by mypyc.

    TYREWATCH_COMPILE=1 pip install .        # a wheel with the compiled core
    pip install .  /  pip install -e .       # pure Python, as always

The estimator's modules are plain, fully annotated Python (numbers in, numbers out), which
mypyc turns into C extension modules that CPython imports ahead of the ``.py`` files
shipped beside them. The outputs are the same to the bit (tests/test_compiled.py) and a
cycle costs 2.3× less (docs/performance.md § 2.1). The compile takes a minute or
two. It runs on a copy of the sources in a temporary folder, so the checkout is never
left with extension modules in it that an editable install would import instead of the
code being edited. Editable installs stay pure Python.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

ENV = "TYREWATCH_COMPILE"
# The estimator core, every module whose code runs each cycle. reference.py (the numpy
# baseline of bench/bench_estimator.py) stays interpreted: it is the comparison.
MODULES = ("core", "differentiator", "dynamics", "filters", "inputs", "observer",
           "plausibility", "roll", "validity", "vertical")
# The mypy that compiled and checked the modules in tests/test_compiled.py (mypyc's
# output and its run-time library change between releases); numpy for its types, which
# mypy must see to compile the modules that import it.
REQUIRES = ["mypy==2.4.1", "setuptools>=70", "numpy>=1.26,<3"]

SETUP = """\
from setuptools import setup
from mypyc.build import mypycify

setup(name="tyrewatch-native", ext_modules=mypycify({modules!r}, opt_level="3", debug_level="0",
                                                    strict_dunder_typing=False))
"""


def wanted() -> bool:
    return os.environ.get(ENV, "").strip().lower() not in ("", "0", "false", "no")


class CompileEstimator(BuildHookInterface):  # type: ignore[misc]
    PLUGIN_NAME = "custom"

    def dependencies(self) -> list[str]:
        return list(REQUIRES) if wanted() else []

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if not wanted() or self.target_name != "wheel":
            return
        if version == "editable":
            self.app.display_warning(f"{ENV}: editable installs stay pure Python (pip install . compiles)")
            return
        # Outside the checkout and the wheel's folder; removed in finalize.
        self._out = out = Path(tempfile.mkdtemp(prefix="tyrewatch-native-"))
        with tempfile.TemporaryDirectory() as tmp:
            src = Path(tmp) / "src"
            # The whole package: mypy follows the estimator's imports to type it.
            shutil.copytree(Path(self.root) / "src" / "tyrewatch", src / "tyrewatch",
                            ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.pyc"))
            modules = [f"tyrewatch/estimator/{m}.py" for m in MODULES]
            (src / "setup_native.py").write_text(SETUP.format(modules=modules), encoding="utf-8")
            self.app.display_info(f"{ENV}: compiling {len(modules)} estimator modules with mypyc")
            run = subprocess.run([sys.executable, "setup_native.py", "build_ext", "--inplace"],
                                 cwd=src, capture_output=True, text=True)
            if run.returncode:
                raise RuntimeError(f"{ENV}: mypyc failed:\n{run.stdout[-4000:]}\n{run.stderr[-4000:]}")
            suffix = sysconfig.get_config_var("EXT_SUFFIX")
            built = sorted(p for p in src.rglob(f"*{suffix}"))
            expected = {f"tyrewatch/estimator/{m}{suffix}" for m in MODULES}
            found = {p.relative_to(src).as_posix() for p in built}
            if not expected <= found:
                raise RuntimeError(f"{ENV}: mypyc did not build {sorted(expected - found)}")
            for p in built:
                rel = p.relative_to(src).as_posix()
                target = out / rel
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(p, target)
                build_data["force_include"][str(target)] = rel
        build_data["pure_python"] = False
        build_data["infer_tag"] = True

    def finalize(self, version: str, build_data: dict[str, Any], artifact_path: str) -> None:
        out = getattr(self, "_out", None)
        if out is not None:
            shutil.rmtree(out, ignore_errors=True)
