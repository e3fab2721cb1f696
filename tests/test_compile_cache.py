"""The object cache of generated units (casadi_model.compile): a unit compiled once is reused wherever the
same compiler and flags compile the same text, and nothing else is reused."""
from __future__ import annotations

import pytest

from casadi_model.compile import object_key, run_compiles

UNIT = "#include <math.h>\ndouble f(double x) { return sin(x) * x; }\n"


def _cmd(src, out, *flags):
    return ["cc", "-O2", "-fPIC", *flags, "-c", "-o", str(out), str(src)]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MIURA_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "units"


def test_same_unit_same_flags_is_compiled_once(tmp_path, cache):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        d.mkdir()
        (d / "unit_f.c").write_text(UNIT)
    first = run_compiles([_cmd(a / "unit_f.c", a / "unit_f.o", f"-I{a}")], a, 1)
    # flags in another order, another -I: the same object
    second = run_compiles([["cc", "-fPIC", f"-I{b}", "-O2", "-c", "-o", str(b / "unit_f.o"), str(b / "unit_f.c")]], b, 1)
    assert first["unit_f.c"] > 0 and second["unit_f.c"] == 0.0
    assert (a / "unit_f.o").read_bytes() == (b / "unit_f.o").read_bytes()
    assert len(list(cache.glob("*.o"))) == 1


def test_other_text_or_flags_compile_again(tmp_path, cache):
    (tmp_path / "unit_f.c").write_text(UNIT)
    run_compiles([_cmd(tmp_path / "unit_f.c", tmp_path / "unit_f.o")], tmp_path, 1)
    again = run_compiles([_cmd(tmp_path / "unit_f.c", tmp_path / "unit_f.o", "-ffp-contract=off")], tmp_path, 1)
    (tmp_path / "unit_f.c").write_text(UNIT.replace("sin", "cos"))
    other = run_compiles([_cmd(tmp_path / "unit_f.c", tmp_path / "unit_f.o")], tmp_path, 1)
    assert again["unit_f.c"] > 0 and other["unit_f.c"] > 0
    assert len(list(cache.glob("*.o"))) == 3


def test_a_unit_with_a_local_header_or_a_link_is_never_cached(tmp_path, cache):
    (tmp_path / "config.h").write_text("#define K 2.0\n")
    (tmp_path / "glue.c").write_text('#include "config.h"\ndouble g(void) { return K; }\n')
    cmd = _cmd(tmp_path / "glue.c", tmp_path / "glue.o")
    assert object_key(cmd, tmp_path) is None
    assert object_key(["cc", "-shared", "-o", "lib.so", "glue.o"], tmp_path) is None
    run_compiles([cmd], tmp_path, 1)
    assert not cache.exists() or not list(cache.glob("*.o"))


def test_a_failed_compile_names_the_command_and_caches_nothing(tmp_path, cache):
    (tmp_path / "unit_bad.c").write_text("double f(double x) { return x }\n")
    with pytest.raises(RuntimeError, match=r"building the unit failed \(cc .*unit_bad\.c\)"):
        run_compiles([_cmd(tmp_path / "unit_bad.c", tmp_path / "unit_bad.o")], tmp_path, 1, RuntimeError, "building the unit")
    assert not cache.exists() or not list(cache.glob("*.o"))


def _build_entry(cache_dir: str, log: str) -> str:
    import os
    import time
    from pathlib import Path

    os.environ["MIURA_CACHE_DIR"] = cache_dir
    from casadi_model.compile import cached_build

    def build(tmp: Path) -> None:
        with open(log, "a") as f:
            f.write(f"{os.getpid()}\n")
        time.sleep(0.5)
        (tmp / "lib.so").write_text("x")
        (tmp / "meta.json").write_text("{}")

    return str(cached_build("entry", "lib.so", False, build))


def test_processes_wanting_one_entry_at_once_build_it_once(tmp_path):
    import multiprocessing

    log = tmp_path / "builds.log"
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(3) as pool:
        entries = pool.starmap(_build_entry, [(str(tmp_path / "cache"), str(log))] * 3)
    assert len(set(entries)) == 1 and (tmp_path / "cache" / "entry" / "lib.so").exists()
    assert len(log.read_text().split()) == 1, "the entry was built by more than one process"
