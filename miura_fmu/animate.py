"""Animations of the deploying tube: `miura animate SCENE -o FILE.gif|.mp4|.png`.

The scene is simulated (`miura_fmu.simulate.simulate`) up to the animated time; at every frame the
model state x = (q, q', E...) is rebuilt from the result (q = theta per half-cell, or the single
angle theta_1 of the rigid-folding model) and the compiled model's `Instance.vertices` gives the
vertices (i, 1..4), drawn by `miura_fmu.plots.draw_tube` (sheet A blue, sheet B orange) on axes
fixed over the whole animation, with the time and the tip displacement in the frame.

- ``.gif``: written with pillow (no other dependency);
- ``.mp4``: H.264 through ``ffmpeg`` (must be on PATH);
- ``.png``: a strip of frames side by side (`frame_strip`), e.g. for a document.
"""
from __future__ import annotations

import math
import shutil
import subprocess
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .plots import draw_tube, pyplot, tube_facets
from .runtime import CompiledModel
from .scenes import Scene, load_scene
from .simulate import initial_state, model_library, simulate

SUFFIXES = (".gif", ".mp4", ".png")
#: the default animated duration when the scene has no later input: deployment is over by then
DEFAULT_WINDOW = 2.0
#: the view (degrees)
ELEV, AZIM = 30, -66


class AnimationError(ValueError):
    """Bad animation request (output type, frame options); the CLI exits with code 2."""


def check_output(path: str | Path) -> str:
    """The output kind ('gif', 'mp4', 'png'), or AnimationError with what to do instead."""
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise AnimationError(f"output file {str(path)!r} must end in .gif (pillow), .mp4 (ffmpeg) or .png "
                             f"(a strip of frames), not {suffix or 'no suffix'!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise AnimationError("writing .mp4 needs ffmpeg, which is not on PATH: install it (e.g. "
                             "`apt-get install ffmpeg`) or write a .gif instead")
    return suffix[1:]


def default_t_end(scene) -> float:
    """The animated duration: the first DEFAULT_WINDOW s (the deployment), extended to 0.5 s past the
    last change of an input (e.g. a manoeuvre later in the scene), at most the scene's t_end."""
    last = max((t for sched in scene.inputs.values() for t, _ in sched), default=0.0)
    return min(scene.t_end, max(DEFAULT_WINDOW, last + 0.5))


@dataclass
class TubeFrames:
    """Vertices of the tube at the frame times (mm), with the tip history of the whole result."""

    scene: object
    t: np.ndarray           # (nf,) s
    vertices: np.ndarray    # (nf, 4, 2N+1, 3) mm
    tip_x: np.ndarray       # (nf,) m
    tip_y: np.ndarray       # (nf,) m
    t_all: np.ndarray       # result's time grid (s)
    tip_x_all: np.ndarray   # m
    tip_y_all: np.ndarray   # m
    n_dof: int

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        pts = self.vertices.reshape(-1, 3)
        lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
        pad = 0.04 * float((hi - lo).max())
        return lo - pad, hi + pad


def state_at(result, model, k: int, template: np.ndarray) -> np.ndarray:
    """The model state at output k of `result`: q and q' from theta and theta_dot, the rest as `template`."""
    x = np.array(template, dtype=float)
    n = model.n_dof
    if n == 1:  # rigid folding: every half-cell at the same angle, q = theta_1
        x[0], x[1] = result.theta[k, 0], result.theta_dot[k, 0]
    else:
        x[:n], x[n:2 * n] = result.theta[k], result.theta_dot[k]
    return x


def frame_indexes(result, every: int) -> np.ndarray:
    """Every `every`-th output up to the last one the integration reached."""
    ok = np.nonzero(np.all(np.isfinite(result.theta), axis=1))[0]
    last = int(ok[-1]) if ok.size else 0
    return np.arange(0, last + 1, every)


def tube_frames(result, indexes, library: str | Path | None = None) -> TubeFrames:
    """Vertices (mm) of the result's tube at the outputs `indexes`."""
    scene = result.scene
    folder = Path(library) if library else model_library(scene.params.N, scene.effects, scene.params.per_half_cell)
    model = CompiledModel.load(folder)
    inst = model.instance()
    try:
        p = np.array(scene.params.values_for(model.param_names))
        x0 = initial_state(scene, model)
        V = np.stack([inst.vertices(state_at(result, model, int(k), x0), p) for k in indexes]) * 1e3
    finally:
        inst.close()
    idx = np.asarray(indexes, dtype=int)
    return TubeFrames(scene=scene, t=result.t[idx], vertices=V, tip_x=result.tip_x[idx], tip_y=result.tip_y[idx],
                      t_all=result.t, tip_x_all=result.tip_x, tip_y_all=result.tip_y, n_dof=model.n_dof)


def _title(scene, n_dof: int) -> str:
    eff = ", ".join(scene.effects) or "none"
    kind = "rigid folding, 1 DOF" if n_dof == 1 else f"{n_dof} DOF"
    return f"{scene.name}: N = {scene.params.N} ({kind}), effects: {eff}"


def _info(fr: TubeFrames, f: int) -> str:
    dx = (fr.tip_x[f] - fr.tip_x[0]) * 1e3
    dy = (fr.tip_y[f] - fr.tip_y[0]) * 1e3
    return (f"t = {fr.t[f]:6.3f} s    tip displacement  dx = {dx:+7.2f} mm   dy = {dy:+6.2f} mm"
            f"    (length {fr.tip_x[f] * 1e3:6.1f} mm)")


class _Renderer:
    """One figure, updated in place per frame: the 3-D tube on fixed axes, the tip's x history with a
    marker at the current time, and the time and tip displacement as text."""

    def __init__(self, fr: TubeFrames, size=(8.0, 5.0), dpi=100):
        plt = pyplot()

        self.plt, self.fr = plt, fr
        self.fig = fig = plt.figure(figsize=size, dpi=dpi)
        ax = fig.add_axes([-0.06, 0.17, 1.12, 0.74], projection="3d")
        self.coll = draw_tube(ax, fr.vertices[0], limits=fr.limits, cube=False, elev=ELEV, azim=AZIM, zoom=1.45)
        ax.set_xlabel("x (mm)", labelpad=8)
        ax.set_ylabel("y (mm)", labelpad=2)
        ax.set_zlabel("z (mm)", labelpad=2)
        ax.tick_params(labelsize=7)
        self.ax3 = ax
        fig.text(0.5, 0.97, _title(fr.scene, fr.n_dof), ha="center", va="center", fontsize=10)
        fig.text(0.5, 0.935, "blue: sheet A (inner), orange: sheet B (outer, see-through)", ha="center",
                 va="center", fontsize=8, color="0.3")
        self.info = fig.text(0.5, 0.89, _info(fr, 0), ha="center", va="center", fontsize=9, family="monospace")
        axt = fig.add_axes([0.1, 0.06, 0.86, 0.13])
        keep = fr.t_all <= fr.t[-1] + 1e-12
        axt.plot(fr.t_all[keep], (fr.tip_x_all[keep] - fr.tip_x[0]) * 1e3, color="tab:blue", lw=1)
        self.marker, = axt.plot([fr.t[0]], [0.0], "o", color="tab:red", ms=5)
        axt.set_xlim(0, max(fr.t[-1], 1e-9))
        axt.set_xlabel("time (s)", fontsize=8, labelpad=1)
        axt.set_ylabel("tip dx (mm)", fontsize=8)
        axt.tick_params(labelsize=7)
        axt.grid(alpha=0.3)
        self.axt = axt

    def frame(self, f: int):
        """The RGB image (H, W, 3) uint8 of frame f."""
        fr = self.fr
        self.coll.set_verts(tube_facets(fr.vertices[f])[0])
        self.info.set_text(_info(fr, f))
        self.marker.set_data([fr.t[f]], [(fr.tip_x[f] - fr.tip_x[0]) * 1e3])
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self):
        self.plt.close(self.fig)


def _write_gif(images, path: Path, fps: float) -> None:
    from PIL import Image  # pillow only for a .gif

    frames = [Image.fromarray(im).quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
              for im in images]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=max(20, int(round(1000 / fps))),
                   loop=0, optimize=False, disposal=1)


def _write_mp4(images, path: Path, fps: float) -> None:
    h, w = images[0].shape[:2]
    cmd = ["ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", f"{fps:g}", "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264",
           "-pix_fmt", "yuv420p", "-movflags", "+faststart", str(path)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for im in images:
            proc.stdin.write(np.ascontiguousarray(im).tobytes())
        proc.stdin.close()
    except BrokenPipeError:
        pass
    err = proc.stderr.read().decode(errors="replace")
    if proc.wait() != 0:
        raise RuntimeError(f"ffmpeg failed writing {path}: {err[-2000:]}")


def frame_strip(fr: TubeFrames, path: str | Path, picks=None, *, columns: int | None = None, dpi=110) -> Path:
    """The tube at a few frames (one 3-D panel each, all on the same fixed axes), in a grid of
    `columns` (default 2 for more than 3 frames), as a PNG."""
    plt = pyplot()

    picks = list(range(len(fr.t))) if picks is None else list(picks)
    n = len(picks)
    cols = columns or (2 if n > 3 else n)
    rows = math.ceil(n / cols)
    fig = plt.figure(figsize=(4.6 * cols, 2.5 * rows + 0.4), dpi=dpi)
    lo, hi = fr.limits
    for c, f in enumerate(picks):
        ax = fig.add_subplot(rows, cols, c + 1, projection="3d")
        draw_tube(ax, fr.vertices[f], limits=(lo, hi), cube=False, elev=ELEV, azim=AZIM, labels=False, zoom=1.5)
        ax.tick_params(labelsize=6, pad=0)
        dx = (fr.tip_x[f] - fr.tip_x[0]) * 1e3
        ax.text2D(0.03, 0.88, f"t = {fr.t[f]:.3f} s\ntip dx = {dx:+.1f} mm", transform=ax.transAxes, fontsize=9,
                  family="monospace", va="top")
    fig.suptitle(_title(fr.scene, fr.n_dof) + "\n(axes in mm; blue: sheet A, orange: sheet B)", fontsize=9)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=1 - 0.45 / (2.5 * rows + 0.4), wspace=0.0, hspace=0.0)
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def strip_times(t_end: float) -> list[float]:
    """The default times of a frame strip: 0 and 1, 3, 6, 12 and 100 % of the animated time (the
    deployment is fast, so most panels are early)."""
    return [f * t_end for f in (0.0, 0.01, 0.03, 0.06, 0.12, 1.0)]


def animate(scene, output: str | Path, *, fps: float = 25.0, every: int | None = None, t_end: float | None = None,
            times=None, size=(8.0, 5.0), dpi: int = 100, library: str | Path | None = None) -> dict:
    """Simulate `scene` up to `t_end` (default `default_t_end`) and write the animation to `output`
    (.gif, .mp4, or .png: a strip of frames at `times`). One frame per `every` outputs (default: real
    time at `fps`). Returns {path, frames, t_end, every, fps, result}."""
    kind = check_output(output)
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    if isinstance(fps, bool) or not (isinstance(fps, (int, float)) and math.isfinite(fps) and 0 < fps <= 100):
        raise AnimationError(f"--fps {fps!r} is invalid: it must be a number of frames per second in (0, 100]")
    if every is not None and (isinstance(every, bool) or not isinstance(every, int) or every < 1):
        raise AnimationError(f"--every {every!r} is invalid: it must be a whole number of outputs >= 1")
    if t_end is not None:
        if not (math.isfinite(t_end) and t_end > 0):
            raise AnimationError(f"--t-end {t_end!r} is invalid: it must be a number of seconds > 0")
        if t_end > scene.t_end + 1e-12:
            raise AnimationError(f"--t-end {t_end!r} is beyond the scene's t_end = {scene.t_end!r} s "
                                 "(raise it with --set t_end=...)")
    te = default_t_end(scene) if t_end is None else float(t_end)
    if te < scene.t_end:
        scene = replace(scene, t_end=max(te, scene.dt_out))
    if every is None:
        every = max(1, int(round(1.0 / (fps * scene.dt_out))))
    result = simulate(scene, library=library)
    idx = frame_indexes(result, every)
    if kind == "png":  # the outputs nearest to the strip's times, up to the last one reached
        tt = strip_times(float(result.t[-1])) if times is None else list(times)
        idx = np.unique([int(np.argmin(np.abs(result.t - v))) for v in tt])
        idx = idx[np.all(np.isfinite(result.theta[idx]), axis=1)]
    fr = tube_frames(result, idx, library=library)
    out = Path(output)
    out.parent.mkdir(parents=True, exist_ok=True)
    if kind == "png":
        frame_strip(fr, out)
    else:
        r = _Renderer(fr, size=size, dpi=dpi)
        try:
            images = [r.frame(f) for f in range(len(fr.t))]
        finally:
            r.close()
        (_write_gif if kind == "gif" else _write_mp4)(images, out, fps)
    return {"path": out, "frames": len(fr.t), "t_end": float(fr.t[-1]), "every": every, "fps": fps,
            "result": result}


__all__ = ["animate", "AnimationError", "check_output", "default_t_end", "frame_strip", "state_at", "tube_frames"]
