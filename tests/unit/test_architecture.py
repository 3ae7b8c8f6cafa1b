"""The house rules, enforced: dependencies point one way (formation <- mavlink <- runtime <-
mission <- cli), the formation math is pure, nothing headless loads textual, the emulator is
imported by one module only (the launcher, and only when it runs it in lockstep; otherwise it is
a separate process), and `lockstep` is plain asyncio that knows neither side."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "nsf_gcs"
#: The one module that may import the emulator (to run it on the GCS's virtual-time loop).
EMULATOR_LAUNCHER = PACKAGE / "mission" / "emulator.py"
LAYERS = ["formation", "mavlink", "runtime", "mission"]
#: Modules the pure formation core may use: no I/O, no asyncio, no MAVLink.
PURE_ALLOWED = {"__future__", "collections", "dataclasses", "enum", "math", "numpy", "types",
                "typing", "functools", "itertools", "operator", "re", "abc"}


def imports_of(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
    return found


@pytest.mark.parametrize("layer", LAYERS)
def test_layers_only_import_downwards(layer: str) -> None:
    above = [*LAYERS[LAYERS.index(layer) + 1 :], "cli", "tui"]
    offenders = []
    for path in sorted((PACKAGE / layer).rglob("*.py")):
        for line, name in imports_of(path):
            parts = name.split(".")
            if parts[0] == "nsf_gcs" and len(parts) > 1 and parts[1] in above:
                offenders.append(f"{path.name}:{line} imports {name}")
            if parts[0] == "textual" or (parts[0] == "sitl" and path != EMULATOR_LAUNCHER):
                offenders.append(f"{path.name}:{line} imports {name}")
    assert offenders == []


def test_lockstep_knows_neither_the_gcs_nor_the_emulator() -> None:
    offenders = [f"{path.name}:{line} imports {name}"
                 for path in sorted((ROOT / "lockstep").rglob("*.py"))
                 for line, name in imports_of(path)
                 if name.split(".")[0] in ("nsf_gcs", "sitl", "numpy", "pymavlink")]
    assert offenders == []


def test_formation_core_is_pure() -> None:
    offenders = []
    files = sorted((PACKAGE / "formation").rglob("*.py"))
    assert len(files) >= 6
    for path in files:
        for line, name in imports_of(path):
            top = name.split(".")[0]
            if top != "nsf_gcs" and top not in PURE_ALLOWED:
                offenders.append(f"{path.name}:{line} imports {name}")
    assert offenders == []


def test_no_headless_module_loads_textual_or_sitl() -> None:
    code = (
        "import importlib, json, pkgutil, sys, nsf_gcs\n"
        "mods = [m.name for m in pkgutil.walk_packages(nsf_gcs.__path__, 'nsf_gcs.')\n"
        "        if not m.name.startswith('nsf_gcs.tui')]\n"
        "for m in mods: importlib.import_module(m)\n"
        "bad = sorted(k for k in sys.modules if k.split('.')[0] in ('textual', 'sitl'))\n"
        "print(json.dumps({'n': len(mods), 'bad': bad}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["n"] > 20
    assert result["bad"] == []
