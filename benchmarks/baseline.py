"""The code before a change, beside the code now, in one benchmark run: a commit of this repository unpacked into
a temporary folder (``git archive``) and run through its own Python modules (``PYTHONPATH``), so old and new are
timed in the same session on the same machine (benchmarks/rhs_cost.py, benchmarks/before_after.py).

Both share the model cache ($MIURA_CACHE_DIR): the cache keys hash the sources, so each builds its own entries.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: the last commit before the fused right-hand side in Kane's form: what the speed of issue 32 is measured against
BEFORE_FUSED_RHS = "b12cec9"


def checkout(rev: str) -> Path:
    """The tree of commit ``rev`` of this repository in a new temporary folder (the caller removes it). Raises
    ValueError naming the commit if git or the commit is not there (a shallow clone lacks it: fetch it, or pass
    another commit)."""
    folder = Path(tempfile.mkdtemp(prefix=f"miura-baseline-{rev}-"))
    try:
        data = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", rev], check=True,
                              capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        err = getattr(exc, "stderr", b"") or b""
        raise ValueError(f"the baseline commit {rev!r} cannot be unpacked from {ROOT} ({err.decode().strip() or exc}): "
                         "it needs git and the commit in the history (git fetch --unshallow), or --baseline none") from None
    tar = folder / "tree.tar"
    tar.write_bytes(data)
    with tarfile.open(tar) as tf:
        tf.extractall(folder, filter="data")
    tar.unlink()
    return folder


def env_for(tree: Path) -> dict:
    """The environment of a process that runs ``tree``'s modules: ``tree`` first on the import path."""
    return dict(os.environ, PYTHONPATH=str(tree) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def run_python(tree: Path, code: str, *args: str, timeout: float | None = None) -> str:
    """Run ``code`` (python -c) with ``tree`` first on the import path, from inside it; return its stdout."""
    out = subprocess.run([sys.executable, "-c", code, *args], cwd=tree, env=env_for(tree), check=True,
                         capture_output=True, text=True, timeout=timeout)
    return out.stdout
