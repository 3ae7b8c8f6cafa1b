"""The optional compiled build's configuration (docs/compiled.md). The build itself takes a
minute and a C compiler: `make test-compiled` runs the whole suite against it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from build_under_test import compiled_modules

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "build_compiled.py"


def test_every_module_of_the_list_is_a_source_file_of_sitl_or_nsf_gcs() -> None:
    names = compiled_modules()
    assert names and len(set(names)) == len(names)
    for name in names:
        assert name.split(".")[0] in ("sitl", "nsf_gcs"), name  # setup.py's two libraries
        assert (ROOT / (name.replace(".", "/") + ".py")).is_file(), name


def test_the_build_says_why_it_cannot_run_without_a_compiler(tmp_path: Path) -> None:
    env = {**os.environ, "PATH": str(tmp_path)}  # no cc, no gcc
    done = subprocess.run([sys.executable, str(TOOL), str(tmp_path / "venv")], env=env,
                          capture_output=True, text=True, timeout=60, check=False)  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip() == ("build_compiled: cannot build here: no C compiler (cc or gcc) "
                                   "on PATH")  # fmt: skip
    assert not (tmp_path / "venv").exists()
