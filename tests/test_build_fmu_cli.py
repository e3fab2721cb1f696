"""`miura build-fmu` and `build_fmu.py` (one command, `miura_fmu.fmu.cli`): bad arguments exit 2 with
a message naming the value, and write nothing."""
from __future__ import annotations

import pytest

import build_fmu as build_fmu_cli
from miura_fmu import cli

SCENE = "boom-on-spacecraft"


# -- bad arguments ---------------------------------------------------------------------------------
@pytest.mark.parametrize("args, expect", [
    (["--ssp", "paper-nominal"], ["paper-nominal", "base_motion"]),
    (["--ssp", SCENE, "--set", "bus.mass=1"], ["bus.mass", "M_b"]),
    (["--ssp", SCENE, "--set", "bus.M_b=-1"], ["bus.M_b", "-1.0", "> 0"]),
    (["--ssp", SCENE, "--set", "nonsense=1"], ["nonsense"]),
    (["--ssp", SCENE, "--step-size", "0"], ["step size", "0.0", "> 0"]),
    (["--ssp", SCENE, "--step-size", "7"], ["step size", "7.0", "t_end"]),
    (["--ssp", SCENE, "--step-size", "abc"], ["--step-size abc", "not a number"]),
    (["--ssp", "no-such-scene"], ["no-such-scene"]),
    (["--scene", "paper-nominal", "--ssp", SCENE], ["--scene", "--ssp"]),
    (["--step-size", "1e-3"], ["--step-size", "--ssp"]),
])
def test_bad_arguments_exit_2_naming_the_value(args, expect, tmp_path, capsys):
    assert build_fmu_cli.main(args + ["-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert all(e in err for e in expect), err
    assert not list(tmp_path.iterdir())  # nothing written


def test_output_folder_that_is_a_file_exits_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("")
    assert build_fmu_cli.main(["--ssp", SCENE, "-o", str(f)]) == 2
    assert str(f) in capsys.readouterr().err





@pytest.mark.parametrize("args, expect", [
    (["--scene", "no-such-scene"], ["no-such-scene"]),
    (["--set", "k=-1"], ["`k`", "-1", "> 0"]),
    (["--set", "c0=[1, 2"], ["c0"]),
])
def test_miura_build_fmu_is_build_fmu_py(args, expect, tmp_path, capsys):
    """The same options and exit codes through `miura build-fmu` as through build_fmu.py."""
    out = ["-o", str(tmp_path / "x.fmu")]
    assert build_fmu_cli.main(args + out) == 2
    err_script = capsys.readouterr().err
    assert cli.main(["build-fmu", *args, *out]) == 2
    err_miura = capsys.readouterr().err
    assert all(e in err_script for e in expect), err_script
    assert err_miura.split(": ", 1)[1] == err_script.split(": ", 1)[1]
    assert not list(tmp_path.iterdir())
