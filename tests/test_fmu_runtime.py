"""The run time inside the pythonfmu FMU is the package `miura_fmu.runtime` as it is: the FMU ships it
whole, records its digest, and refuses to run other code under that name."""
from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmu_helpers import LogCapture

from miura_fmu import runtime
from miura_fmu.fmu.builder import build_fmu

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def fmu(tmp_path_factory) -> Path:
    return build_fmu("paper-nominal", {"t_end": 0.5}, tmp_path_factory.mktemp("rt") / "MiuraTube.fmu")


def test_the_fmu_ships_the_runtime_package_as_it_is(fmu):
    with zipfile.ZipFile(fmu) as z:
        shipped = {n[len("resources/"):]: z.read(n) for n in z.namelist()
                   if n.startswith("resources/miura_fmu/") and not n.endswith("/")}
        config = json.loads(z.read("resources/miura_fmu.json"))
    package = {p.relative_to(ROOT).as_posix(): p.read_bytes() for p in runtime.PACKAGE_DIR.rglob("*")
               if p.is_file() and "__pycache__" not in p.parts}
    package["miura_fmu/__init__.py"] = (ROOT / "miura_fmu" / "__init__.py").read_bytes()
    assert shipped == package  # every file, byte for byte, and nothing else of miura_fmu
    assert config["runtime_digest"] == runtime.digest()


def test_other_code_under_the_runtime_name_is_refused_with_a_message(fmu, tmp_path):
    """An FMU whose recorded digest is not the code that runs (here: the record changed) fails
    fmi2Instantiate with a message that says why and what to do; the host goes on."""
    d = Path(extract(str(fmu), str(tmp_path / "x")))
    cfg = d / "resources" / "miura_fmu.json"
    data = json.loads(cfg.read_text())
    data["runtime_digest"] = "0" * 20
    cfg.write_text(json.dumps(data))
    md = read_model_description(str(fmu))
    log = LogCapture()
    s = FMU2Slave(guid=md.guid, unzipDirectory=str(d), modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    with pytest.raises(Exception, match="instantiate"):
        s.instantiate(loggingOn=False, callbacks=log.callbacks)
    text = " ".join(m for _, m in log.messages)
    assert "was built with other code" in text and "rebuild the FMU" in text, log.messages
    shutil.rmtree(d, ignore_errors=True)
