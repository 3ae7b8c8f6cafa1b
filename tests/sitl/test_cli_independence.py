"""`sitl` is an independent implementation: it never imports `nsf_gcs` (checked in the sources
and in a fresh interpreter that imports every sitl module)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

SITL = Path(__file__).resolve().parents[2] / "sitl"


def test_no_nsf_gcs_import_in_sitl_sources() -> None:
    offenders = []
    files = sorted(SITL.rglob("*.py"))
    assert len(files) > 10
    for path in files:
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            if any(n == "nsf_gcs" or n.startswith("nsf_gcs.") for n in names):
                offenders.append(f"{path}:{node.lineno}")
    assert offenders == []


def test_importing_all_of_sitl_loads_no_nsf_gcs_module() -> None:
    code = (
        "import importlib, json, pkgutil, sys, sitl\n"
        "mods = [m.name for m in pkgutil.walk_packages(sitl.__path__, 'sitl.')]\n"
        "for m in mods: importlib.import_module(m)\n"
        "print(json.dumps({'n': len(mods), 'bad': sorted(k for k in sys.modules "
        "if k == 'nsf_gcs' or k.startswith('nsf_gcs.'))}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["n"] > 10
    assert result["bad"] == []
