"""What the wheel ships: every file of the packages that is not Python (the C the binaries and the design's
compiled runs are built from, their headers, the scenes, templates) matches a package-data pattern of
pyproject.toml, so what works from a checkout works installed (.ci/installed runs it from a wheel)."""
from __future__ import annotations

import fnmatch
import os
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("miura_fmu", "casadi_model")


def _package_of(folder: Path) -> Path:
    """The innermost package (a folder with an __init__.py) holding `folder`."""
    while not (folder / "__init__.py").exists():
        folder = folder.parent
    return folder


def test_every_data_file_of_the_packages_is_in_the_wheel():
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    missing, seen = [], 0
    for top in PACKAGES:
        for folder, dirs, files in os.walk(ROOT / top, followlinks=True):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            for name in files:
                if name.endswith((".py", ".pyc")):
                    continue
                path = Path(folder) / name
                pkg = _package_of(Path(folder))
                dotted = ".".join(pkg.relative_to(ROOT).parts)
                rel = path.relative_to(pkg).as_posix()
                seen += 1
                if not any(fnmatch.fnmatch(rel, pat) for pat in patterns.get(dotted, [])):
                    missing.append(f"{dotted}: {rel}")
    assert seen > 10  # the C of the runtime, the FMU engine and the design, and the scenes
    assert not missing, f"not in [tool.setuptools.package-data], so not in the wheel: {missing}"
