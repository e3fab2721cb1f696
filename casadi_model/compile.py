"""Compiling C and the cache it fills: commands run in parallel, the objects of self-contained units cached
by content, and the cache entries (a model library, a platform's objects) built once, by one process at a time.

A generated unit (CasADi's C of one function) includes nothing but the standard headers, so its object
depends on three things only: the compiler (its resolved path, `--version` and `-dumpmachine`), the flags
that reach the code (every flag except `-I`, `-c`, `-o`, order ignored) and the unit's text. The object is
kept under that hash in ``<cache>/units/``: the same unit compiled for the in-process library, the
separate Jacobian library, the FMU's model library and the native FMU's linux64 objects is compiled once.
A unit that includes a local header (the glue, the FMI layers, the engine) is compiled every time its
cache entry is built, as before; so is every link.

    run_compiles(cmds, cwd, jobs, error)   # cmds: [cc, *flags, "-c", "-o", out, src]; seconds per source

Cache folder: $MIURA_CACHE_DIR/units, else ~/.cache/miura-fmu/units.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

try:
    import fcntl
except ImportError:  # not on Windows: there, processes building the same entry at once both build it
    fcntl = None


def cache_root() -> Path:
    root = os.environ.get("MIURA_CACHE_DIR")
    return Path(root) if root else Path.home() / ".cache" / "miura-fmu"


@functools.cache
def compiler_identity(cc: str) -> str:
    """What names a compiler: its resolved path, `--version` and target (FileNotFoundError if absent)."""
    path = shutil.which(cc)
    if path is None:
        raise FileNotFoundError(cc)
    version = subprocess.run([path, "--version"], capture_output=True, text=True).stdout
    target = subprocess.run([path, "-dumpmachine"], capture_output=True, text=True).stdout
    return "\n".join([os.path.realpath(path), version.strip(), target.strip()])


def _parts(cmd: list[str]) -> tuple[str, list[str], Path, Path] | None:
    """(compiler, flags, output, source) of a compile command `[cc, ..., "-c", ..., "-o", out, ..., src]`;
    None for anything else (a link)."""
    if "-c" not in cmd or "-o" not in cmd or not cmd[-1].endswith(".c"):
        return None
    i = cmd.index("-o")
    flags = [f for k, f in enumerate(cmd[1:-1], 1) if f != "-c" and k not in (i, i + 1) and not f.startswith("-I")]
    return cmd[0], flags, Path(cmd[i + 1]), Path(cmd[-1])


def object_key(cmd: list[str], cwd: Path) -> str | None:
    """The content hash of the object `cmd` makes, or None if it is not cached (its source includes a
    local header, or `cmd` does not compile one C file)."""
    parts = _parts(cmd)
    if parts is None:
        return None
    cc, flags, _, src = parts
    text = (cwd / src).read_bytes()
    if b'#include "' in text:
        return None
    spec = json.dumps([compiler_identity(cc), sorted(flags)]).encode()
    return hashlib.sha256(spec + b"\0" + text).hexdigest()[:32]


def _unit_object(key: str) -> Path:
    return cache_root() / "units" / f"{key}.o"


def _store(key: str, obj: Path) -> None:
    """Keep `obj` under `key` (atomic: a reader sees the whole object or none)."""
    target = _unit_object(key)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{key}.{os.getpid()}.tmp")
    shutil.copyfile(obj, tmp)
    os.replace(tmp, target)


def run_compiles(cmds: list[list[str]], cwd: Path, jobs: int, error: type[Exception] = RuntimeError,
                 what: str = "compiling") -> dict[str, float]:
    """Run `cmds` in `cwd`, `jobs` at a time; a compile whose object is cached (`object_key`) copies it
    instead. Returns the seconds each source took (0 for a cached one); a failure raises `error` ("`what`
    failed", the command and the compiler's message) and stops the rest."""
    times: dict[str, float] = {}
    pending: list[tuple[list[str], str | None]] = []
    for cmd in cmds:
        key = object_key(cmd, cwd)
        if key is not None and _unit_object(key).exists():
            shutil.copyfile(_unit_object(key), cwd / _parts(cmd)[2])
            times[Path(cmd[-1]).name] = 0.0
        else:
            pending.append((cmd, key))
    running: list = []
    try:
        while pending or running:
            while pending and len(running) < jobs:
                cmd, key = pending.pop(0)
                log = tempfile.TemporaryFile(mode="w+")  # the compiler's messages (a pipe could fill and block it)
                running.append((cmd, key, subprocess.Popen(cmd, cwd=cwd, stdout=log, stderr=log), time.perf_counter(), log))
            # the next job starts as soon as any one finishes (not the oldest: the largest unit runs first, beside
            # the many small ones)
            done = next((job for job in running if job[2].poll() is not None), None)
            if done is None:
                time.sleep(0.002)
                continue
            running.remove(done)
            cmd, key, proc, t0, log = done
            times[Path(cmd[-1]).name] = time.perf_counter() - t0
            log.seek(0)
            err = log.read()
            log.close()
            if proc.returncode != 0:
                raise error(f"{what} failed ({' '.join(cmd)}):\n{err[-4000:]}")
            if key is not None:
                _store(key, cwd / _parts(cmd)[2])
    finally:
        for _, _, proc, _, log in running:
            proc.kill()
            log.close()
    return times


def cached_build(key: str, library: str, force: bool, build) -> Path:
    """The cache entry ``key`` (its ``library`` and ``meta.json``): returned as it is when complete
    (unless ``force``), else ``build(tmp)`` writes both into a fresh folder beside it, which then
    replaces the entry by an atomic rename. Processes that want the same entry at once (a sweep's
    workers, parallel test runs) take turns on a lock file: one builds, the others find it complete.
    A failed build leaves nothing behind."""
    root = cache_root()
    entry = root / key
    complete = lambda: (entry / "meta.json").exists() and (entry / library).exists()  # noqa: E731
    if not force and complete():
        return entry
    root.mkdir(parents=True, exist_ok=True)
    with open(root / f".{key}.lock", "w") as lock:
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not force and complete():
            return entry  # another process built it while this one waited
        tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=root))
        try:
            build(tmp)
            if entry.exists() and (force or not complete()):
                shutil.rmtree(entry, ignore_errors=True)  # rebuilt on request, or a broken entry
            try:
                os.rename(tmp, entry)  # atomic; fails if another process (no lock) finished it first
            except OSError:
                if not complete():
                    raise
                shutil.rmtree(tmp, ignore_errors=True)  # the other build of the same content wins
            return entry
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
