"""The built wheel, installed into a fresh venv outside the checkout, flies the demo: the
missions and vehicle sets ship as package data and nothing looks for the source tree. Every
package of the tree is in the wheel's package list.

The fresh venv borrows the third-party dependencies of the test's own environment (a .pth
line), so the check needs no network; nsf_gcs, sitl and lockstep come from the wheel only."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(300)
ROOT = Path(__file__).resolve().parents[2]
CODE = ("nsf_gcs", "sitl", "lockstep")


def test_every_package_of_the_tree_is_listed_for_the_wheel() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    listed = set(config["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for top in CODE for p in (ROOT / top).rglob("__init__.py")}  # fmt: skip
    assert found - listed == set()
    mapped = config["tool"]["setuptools"]["package-dir"]
    assert set(mapped) <= listed
    assert all((ROOT / path / "__init__.py").is_file() for path in mapped.values())


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, (cmd, done.stdout[-2000:], done.stderr[-2000:])
    return done


def test_the_installed_wheel_flies_the_demo_outside_the_checkout(tmp_path: Path) -> None:
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
          "--wheel-dir", str(tmp_path / "dist"), str(ROOT)], cwd=tmp_path)
    (wheel,) = (tmp_path / "dist").glob("nsf_gcs-*.whl")
    assert wheel.name.endswith("-py3-none-any.whl")  # plain Python: nothing compiled in it
    venv = tmp_path / "venv"
    # Without pip of its own (ensurepip costs seconds): this environment's pip installs into it.
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    python = venv / "bin" / "python"
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                      "['purelib'])"], cwd=tmp_path).stdout.strip())  # fmt: skip
    # Every site directory of this interpreter: the compiled build's venv (make test-compiled)
    # borrows .venv's in turn, and a borrowed directory's own .pth files are not read.
    borrowed = [p for p in sys.path if Path(p).name == "site-packages"]
    (site / "borrowed_dependencies.pth").write_text("".join(f"{p}\n" for p in borrowed))
    # --ignore-installed: the borrowed directories may hold an nsf_gcs of the same version.
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
          "--no-deps", "--no-index", "--ignore-installed", str(wheel)], cwd=tmp_path)  # fmt: skip
    where = _run([str(python), "-c", "import nsf_gcs, sitl, lockstep; "
                  "print(nsf_gcs.__file__, sitl.__file__, lockstep.__file__)"], cwd=tmp_path)
    assert all(path.startswith(str(site)) for path in where.stdout.split()), where.stdout
    demo = _run([str(venv / "bin" / "nsf-gcs"), "demo", "--out", str(tmp_path / "demo"),
                 "--no-plots"], cwd=tmp_path)
    assert "result: PASS" in demo.stdout
    assert (tmp_path / "demo" / "summary.json").is_file()
    sets = _run([str(venv / "bin" / "nsf-sitl"), "3quad", "--duration", "0.5"], cwd=tmp_path)
    assert "vehicle 2 sysid 3" in sets.stdout
