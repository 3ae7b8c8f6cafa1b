"""The build's one hook beyond pyproject.toml: the optional compiled build.

A plain build (`pip install`, `make`) is pure Python. With NSF_GCS_COMPILED=1 in the
environment (what `make compiled` sets, through tools/build_compiled.py) the modules listed
under [tool.nsf-gcs.compiled] in pyproject.toml are compiled with mypyc as well: one shared
library per package (sitl never imports nsf_gcs, so neither does its compiled code), built side
by side, with no fused multiply-add so that compiled flights give the same bits as the
interpreter's (docs/compiled.md).
"""

from __future__ import annotations

import os
import sys
import tomllib
from pathlib import Path

from setuptools import Extension, setup

HERE = Path(__file__).resolve().parent
PACKAGES = ("sitl", "nsf_gcs")


def compiled_modules() -> list[str]:
    config = tomllib.loads((HERE / "pyproject.toml").read_text(encoding="utf-8"))
    return list(config["tool"]["nsf-gcs"]["compiled"]["modules"])


def compiled_extensions() -> list[Extension]:
    if os.environ.get("NSF_GCS_COMPILED") != "1":
        return []
    from mypyc.build import mypycify  # only this build needs mypy (a dev dependency)

    modules = compiled_modules()
    groups: list[tuple[list[str], str | None]] = [
        ([m for m in modules if m.startswith(f"{top}/")], f"{top}.native") for top in PACKAGES
    ]
    extensions = mypycify(modules, separate=groups, opt_level="3")
    if sys.platform != "win32":
        # The interpreter never fuses a multiply and an add; a C compiler may (aarch64's
        # baseline has FMA), and then compiled flights would differ in the last bits.
        for extension in extensions:
            extension.extra_compile_args.append("-ffp-contract=off")
    return extensions


# Both packages' libraries compile at once (setuptools builds extensions in parallel).
setup(ext_modules=compiled_extensions(),
      options={"build_ext": {"parallel": os.cpu_count() or 1}})
