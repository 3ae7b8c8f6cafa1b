"""Which build of the code the suite runs against: the plain Python of `make test`, or the
compiled build of `make test-compiled` (docs/compiled.md). The report's header says which
(tests/conftest.py); a test that needs something only the plain build allows says so with
`needs_plain`."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from build_compiled import compiled_modules  # the tool's list, not repeated


def is_compiled(module_name: str) -> bool:
    """True if `module_name` was imported as compiled code (an extension module)."""
    return str(importlib.import_module(module_name).__file__).endswith(".so")


def describe() -> str:
    names = compiled_modules()
    compiled = sum(is_compiled(name) for name in names)
    where = Path(str(importlib.import_module("nsf_gcs").__file__)).parent.parent
    build = "plain" if compiled == 0 else f"compiled ({compiled} of {len(names)} modules)"
    return f"nsf_gcs build: {build}, from {where}"


def needs_plain(module_name: str) -> pytest.MarkDecorator:
    """For a test that replaces or spies on a method of a class of `module_name` (a fault no
    real peer can cause, a path taken or not): compiled classes have fixed methods, and compiled
    code calls them directly, so only the plain build runs it."""
    return pytest.mark.skipif(
        is_compiled(module_name),
        reason=f"replaces a method of {module_name}: fixed in the compiled build")
