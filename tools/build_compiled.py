"""Build the optional compiled variant of the project into a venv of its own.

    .venv/bin/python tools/build_compiled.py .venv-compiled     (what `make compiled` runs)

Builds a wheel of this checkout with NSF_GCS_COMPILED=1 (setup.py: the modules listed under
[tool.nsf-gcs.compiled] in pyproject.toml compiled with mypyc), creates the venv without pip of
its own, lets it borrow this interpreter's installed dependencies (a .pth line: nothing is
downloaded or installed twice), installs the wheel there, and checks that every listed module
imports as compiled code. The venv is a snapshot, like any installed package: run the build
again after changing the code (`make compiled` does when a source file is newer).

Exit codes: 0 built; 2 no C compiler or no mypyc here; 3 the build or its check failed (the
message says which step and why). Needs a C compiler and Python's headers; 1.5-3 min here.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
import tomllib
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXIT_UNAVAILABLE = 2
EXIT_FAILED = 3
BUILD_TIMEOUT_S = 1200.0
STEP_TIMEOUT_S = 300.0
NOT_COPIED = (".git", ".venv*", "runs", "build", "__pycache__", ".*_cache", ".hypothesis",
              "*.egg-info")  # fmt: skip


class BuildError(RuntimeError):
    """A step of the build failed; the message names it."""


def compiled_modules(root: Path = ROOT) -> list[str]:
    """The module names (dotted) that the compiled build of the tree at `root` compiles."""
    config = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))
    paths = config["tool"]["nsf-gcs"]["compiled"]["modules"]
    return [p.removesuffix(".py").replace("/", ".") for p in paths]


def unavailable() -> str | None:
    """Why the compiled build cannot be made here, or None."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        return "no C compiler (cc or gcc) on PATH"
    if importlib.util.find_spec("mypyc") is None:
        return "mypyc is not installed (it comes with mypy: pip install mypy)"
    return None


def _step(what: str, command: list[str], *, env: dict[str, str] | None = None,
          timeout: float = STEP_TIMEOUT_S) -> str:  # fmt: skip
    try:
        done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=timeout, check=False)  # fmt: skip
    except subprocess.TimeoutExpired as exc:
        raise BuildError(f"{what}: no end within {timeout:.0f} s") from exc
    if done.returncode != 0:
        errors = [line for line in done.stdout.splitlines() if ": error:" in line]
        detail = "; ".join(errors[:3]) or (done.stderr.strip() or done.stdout.strip())[-600:]
        raise BuildError(f"{what} failed (exit {done.returncode}): {detail}")
    return done.stdout


def build(venv: Path) -> None:
    """Build the compiled wheel and install it into a new venv at `venv` (replaced if there)."""
    env = {**os.environ, "NSF_GCS_COMPILED": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        # Built in a copy: setuptools and mypyc write their intermediate files into the source
        # tree's build/, where a later plain build could pick up a compiled library.
        source, dist = Path(tmp) / "source", Path(tmp) / "dist"
        shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(*NOT_COPIED))
        _step("the compiled wheel (mypyc)",
              [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
               "--no-build-isolation", "--wheel-dir", str(dist), str(source)],
              env=env, timeout=BUILD_TIMEOUT_S)  # fmt: skip
        wheels = sorted(dist.glob("nsf_gcs-*.whl"))
        if len(wheels) != 1:
            raise BuildError(f"the wheel build left {len(wheels)} wheels, not one")
        if venv.exists():
            shutil.rmtree(venv)
        _step("the venv", [sys.executable, "-m", "venv", "--without-pip", str(venv)])
        python = venv / "bin" / "python"
        site = Path(_step("the venv's site-packages",
                          [str(python), "-c", "import sysconfig; "
                           "print(sysconfig.get_paths()['purelib'])"]).strip())  # fmt: skip
        # The dependencies of this interpreter (numpy, pymavlink, textual, pytest...): a path
        # line, so the editable install of the plain code there is not picked up with them.
        (site / "borrowed_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n",
                                                        encoding="utf-8")  # fmt: skip
        _step("installing the wheel",
              [sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
               "--no-deps", "--no-index", str(wheels[0])])  # fmt: skip
        check(python, compiled_modules(source))  # the list the build had, edits since aside


def check(python: Path, modules: list[str]) -> None:
    """Every module of `modules` imports from `python`'s venv as compiled code."""
    code = ("import importlib, sys\n"
            "for name in sys.argv[1:]:\n"
            "    print(name, importlib.import_module(name).__file__)\n")  # fmt: skip
    # -P: never the checkout's own (plain) packages from the working directory.
    out = _step("the check of the installed modules", [str(python), "-P", "-c", code, *modules])
    plain = [line.split()[0] for line in out.splitlines() if not line.endswith(".so")]
    if plain:
        raise BuildError(f"the check: not compiled in the venv: {', '.join(plain)}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("venv", type=Path, help="where to create the venv (replaced if there)")
    args = parser.parse_args(argv)
    why = unavailable()
    if why is not None:
        print(f"build_compiled: cannot build here: {why}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    started = time.monotonic()
    try:
        build(args.venv)
    except BuildError as exc:
        print(f"build_compiled: {exc}", file=sys.stderr)
        return EXIT_FAILED
    print(f"build_compiled: {len(compiled_modules())} modules compiled, installed in "
          f"{args.venv} ({time.monotonic() - started:.0f} s)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
