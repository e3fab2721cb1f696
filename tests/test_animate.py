"""`miura animate`: GIF frames, the frame strip, the state rebuilt per frame, bad requests (exit 2)."""
import numpy as np
import pytest
from PIL import Image

from miura_fmu import animate as anim
from miura_fmu.cli import main


def _frames(path):
    im = Image.open(path)
    out = []
    for k in range(im.n_frames):
        im.seek(k)
        out.append(np.asarray(im.convert("RGB"), dtype=np.int16))
    return im, out


def test_gif_frames(tmp_path, capsys):
    out = tmp_path / "deploy.gif"
    # 0 .. 0.2 s, one frame per 20 outputs (20 ms): 11 frames
    rc = main(["animate", "paper-nominal", "-o", str(out), "--t-end", "0.2", "--every", "20", "--fps", "10"])
    assert rc == 0
    assert "11 frames" in capsys.readouterr().out
    assert out.exists() and out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    im, frames = _frames(out)
    assert im.format == "GIF" and im.n_frames == 11
    assert im.info.get("duration") == 100  # 10 fps
    assert frames[0].shape == frames[-1].shape
    # the tube deploys: the picture changes over time, and most between the start and the end
    d = [np.abs(frames[k] - frames[0]).mean() for k in range(1, 11)]
    assert all(v > 0 for v in d)
    assert d[-1] > 5 * d[0] > 0


def test_frames_follow_the_result(nominal_scene):
    from dataclasses import replace

    from miura_fmu.simulate import simulate

    r = simulate(replace(nominal_scene, t_end=0.1))
    fr = anim.tube_frames(r, [0, 50, 100])
    n2 = 2 * nominal_scene.params.N
    assert fr.vertices.shape == (3, 4, n2 + 1, 3)
    # vertex (2N,1) of the rebuilt state is the result's tip, (i,3) sits at y_i + 2 W_i, z = 0
    np.testing.assert_allclose(fr.vertices[:, 0, -1, 0], r.tip_x[[0, 50, 100]] * 1e3, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fr.vertices[:, 0, -1, 1], r.tip_y[[0, 50, 100]] * 1e3, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fr.vertices[:, 2, :, 2], 0.0, atol=1e-12)
    assert fr.tip_x[-1] > fr.tip_x[0] + 0.05  # deployed by more than 50 mm in 0.1 s


def test_rigid_state_is_one_angle(nominal_scene):

    class M:
        n_dof = 1

    class R:
        theta = np.array([[0.3] * 12, [0.4] * 12])
        theta_dot = np.array([[1.0] * 12, [2.0] * 12])

    x = anim.state_at(R, M, 1, np.zeros(3))
    np.testing.assert_array_equal(x, [0.4, 2.0, 0.0])

    class M2:
        n_dof = 12

    x = anim.state_at(R, M2, 0, np.zeros(25))
    np.testing.assert_array_equal(x[:12], 0.3)
    np.testing.assert_array_equal(x[12:24], 1.0)


def test_png_strip(tmp_path):
    out = tmp_path / "strip.png"
    assert main(["animate", "-o", str(out), "--t-end", "0.1", "--times", "0,0.05,0.1"]) == 0
    im = Image.open(out)
    assert im.format == "PNG" and im.size[0] > im.size[1]


def test_default_duration():
    from miura_fmu.scenes import load_scene

    assert anim.default_t_end(load_scene("paper-nominal")) == 2.0
    # the boom's manoeuvre ends at 4.2 s: shown to 4.7 s
    assert anim.default_t_end(load_scene("boom-on-spacecraft")) == pytest.approx(4.7)


@pytest.mark.parametrize("name", ["tube.avi", "tube", "tube.GIFF"])
def test_bad_suffix_exit_2(tmp_path, capsys, name):
    rc = main(["animate", "paper-nominal", "-o", str(tmp_path / name)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "must end in .gif" in err and ".mp4" in err
    assert not (tmp_path / name).exists()


def test_mp4_without_ffmpeg_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(anim.shutil, "which", lambda name: None)
    rc = main(["animate", "paper-nominal", "-o", str(tmp_path / "tube.mp4")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "ffmpeg" in err and "install" in err and ".gif" in err


@pytest.mark.parametrize("args, words", [
    (["--every", "0"], "--every"),
    (["--fps", "0"], "--fps"),
    (["--t-end", "-1"], "--t-end"),
    (["--t-end", "7"], "beyond"),
    (["--times", "a,b"], "--times"),
])
def test_bad_options_exit_2(tmp_path, capsys, args, words):
    rc = main(["animate", "paper-nominal", "-o", str(tmp_path / "t.gif"), *args])
    assert rc == 2
    assert words in capsys.readouterr().err
