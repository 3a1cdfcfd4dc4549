"""Offscreen previews of a figure performing joint-angle sequences: .mp4, .gif or a contact-sheet .png.

Rendering is headless (MUJOCO_GL=egl unless set otherwise), with shadows and reflections off (about ten times
faster on a software renderer). Frames flagged in a tint mask (inserted, bridged postures) are drawn in a
warm tint; `compare` renders a second sequence beside the first (original | variation).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np
from PIL import Image, ImageDraw

FORMATS = (".mp4", ".gif", ".png")
TINT = np.array([1.0, 0.55, 0.15, 1.0])  # inserted postures
SHEET_COLUMNS = 4
SHEET_TILES = 12


def _headless_gl() -> None:
    """Make mujoco.Renderer use EGL when MUJOCO_GL was unset (mujoco picks its GL back end at import)."""
    from mujoco.rendering.classic import gl_context

    if os.environ.get("MUJOCO_GL"):
        return
    os.environ["MUJOCO_GL"] = "egl"
    from mujoco.egl import GLContext

    gl_context.GLContext = GLContext


class FigureRenderer:
    """Renders postures (servo order, rad) of one figure from a fixed three-quarter front camera."""

    def __init__(self, figure, width: int = 320, height: int = 240, model: mujoco.MjModel | None = None):
        _headless_gl()
        self.figure = figure
        self.model = _preview_model(figure) if model is None else model
        self.data = mujoco.MjData(self.model)
        self.qadr = np.asarray(figure.qpos_addresses(self.model), dtype=int)
        m = self.model
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
        m.vis.global_.offheight = max(m.vis.global_.offheight, height)
        m.vis.quality.offsamples = 0  # no multisampling: 2x the frame rate on a software renderer
        m.vis.headlight.ambient[:] = 0.35
        m.vis.headlight.diffuse[:] = 0.6
        self.renderer = mujoco.Renderer(m, height, width)
        flags = self.renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self.moving = m.body_weldid[m.geom_bodyid] != 0  # figure geoms (not the stand or floor)
        self.rgba = m.geom_rgba.copy()
        self.camera = self._frame_camera()

    def _frame_camera(self) -> mujoco.MjvCamera:
        m, d = self.model, self.data
        d.qpos[self.qadr] = np.asarray(self.figure.safe_pose, dtype=float)
        mujoco.mj_kinematics(m, d)
        centres, radii = d.geom_xpos[self.moving], m.geom_rbound[self.moving][:, None]
        lo, hi = (centres - radii).min(axis=0), (centres + radii).max(axis=0)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = (lo + hi) / 2
        # fit the safe-pose bounding sphere, with room for limbs that reach out
        half_fov = np.radians(m.vis.global_.fovy) / 2
        cam.distance = 1.3 * float(np.linalg.norm(hi - lo)) / 2 / np.sin(half_fov)
        cam.azimuth, cam.elevation = 160.0, -15.0
        return cam

    def render(self, angles, tinted: bool = False) -> np.ndarray:
        """One RGB frame (height, width, 3) uint8 of the figure at `angles`."""
        m, d = self.model, self.data
        d.qpos[self.qadr] = angles
        mujoco.mj_kinematics(m, d)
        if tinted:
            m.geom_rgba[self.moving] = TINT
        self.renderer.update_scene(d, self.camera)
        m.geom_rgba[:] = self.rgba
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


def _preview_model(figure) -> mujoco.MjModel:
    """The figure's free-base variant when it has one (no stand in the way), else its own model."""
    return figure.load_model(free_base=True)


def frame_indices(n_rows: int, rate_hz: float, fps: float) -> np.ndarray:
    """Rows of an n_rows sequence sampled at rate_hz that fall on the frames of a fps video."""
    n_frames = max(1, int(np.floor((n_rows - 1) / rate_hz * fps)) + 1)
    return np.minimum(np.round(np.arange(n_frames) * rate_hz / fps).astype(int), n_rows - 1)


def render_angles(
    figure,
    angles,
    out_path: str | Path,
    tint_mask=None,
    *,
    rate_hz: float | None = None,
    fps: float = 30.0,
    width: int = 320,
    height: int = 240,
    compare=None,
    compare_tint=None,
    labels: tuple[str, str] = ("original", "variation"),
    progress: bool = True,
) -> Path:
    """Render an (N, n) angle sequence (rows at `rate_hz`, default one row per video frame) to a file.

    The suffix picks the format: .mp4 (H.264), .gif, or .png (contact sheet of SHEET_TILES frames).
    `tint_mask` (N,) bool tints rows (inserted postures). `compare` (M, n) renders beside the sequence, on
    the left (labels[0]); the main sequence is on the right (labels[1]).
    """
    out = Path(out_path)
    if out.suffix.lower() not in FORMATS:
        raise ValueError(f"unknown preview format {out.suffix!r}; use one of {', '.join(FORMATS)}")
    angles = np.asarray(angles, dtype=float)
    rate = fps if rate_hz is None else float(rate_hz)
    tint = np.zeros(len(angles), bool) if tint_mask is None else np.asarray(tint_mask, bool)
    rows = frame_indices(len(angles), rate, fps)
    if compare is not None:
        compare = np.asarray(compare, dtype=float)
        ctint = np.zeros(len(compare), bool) if compare_tint is None else np.asarray(compare_tint, bool)
        crows = frame_indices(len(compare), rate, fps)
        n = max(len(rows), len(crows))
        rows = np.pad(rows, (0, n - len(rows)), mode="edge")
        crows = np.pad(crows, (0, n - len(crows)), mode="edge")
    if out.suffix.lower() == ".png":
        pick = np.unique(np.linspace(0, len(rows) - 1, min(SHEET_TILES, len(rows))).round().astype(int))
    else:
        pick = np.arange(len(rows))
    even = lambda v: int(v) + int(v) % 2  # noqa: E731  (H.264 4:2:0 needs even sizes)
    renderer = FigureRenderer(figure, even(width), even(height))
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with _progress(progress, len(pick), f"rendering {out.name}") as advance:
            def frames():
                for k in pick:
                    img = renderer.render(angles[rows[k]], bool(tint[rows[k]]))
                    if compare is not None:
                        left = renderer.render(compare[crows[k]], bool(ctint[crows[k]]))
                        img = np.hstack([_label(left, labels[0]), _label(img, labels[1])])
                    advance()
                    yield img
            _write(out, frames(), fps, [rows[k] / rate for k in pick])
    finally:
        renderer.close()
    return out


def _label(img: np.ndarray, text: str, at: tuple[int, int] = (4, 2)) -> np.ndarray:
    pil = Image.fromarray(img)
    ImageDraw.Draw(pil).text(at, text, fill=(255, 255, 255), stroke_width=1, stroke_fill=(0, 0, 0))
    return np.asarray(pil)


def _write(out: Path, frames: Iterator[np.ndarray], fps: float, times: list[float]) -> None:
    """Write frames as they come (.mp4 streams; a .gif or contact sheet is assembled at the end)."""
    suffix = out.suffix.lower()
    if suffix == ".mp4":
        import imageio.v2 as imageio

        with imageio.get_writer(out, fps=fps, codec="libx264", macro_block_size=2, quality=7) as writer:
            for f in frames:
                writer.append_data(f)
    elif suffix == ".gif":
        images = [Image.fromarray(f) for f in frames]
        images[0].save(out, save_all=True, append_images=images[1:], duration=max(1, round(1000 / fps)), loop=0)
    else:
        tiles = list(frames)
        h, w = tiles[0].shape[:2]
        cols = min(SHEET_COLUMNS, len(tiles))
        sheet = Image.new("RGB", (cols * w, -(-len(tiles) // cols) * h), "white")
        for i, (f, t) in enumerate(zip(tiles, times)):
            sheet.paste(Image.fromarray(_label(f, f"t = {t:.2f} s", (4, h - 14))), ((i % cols) * w, (i // cols) * h))
        sheet.save(out)


class _progress:
    """Context manager yielding an `advance()` callable; a rich bar when enabled."""

    def __init__(self, enabled: bool, total: int, description: str) -> None:
        self.enabled, self.total, self.description = enabled, total, description

    def __enter__(self):
        if not self.enabled:
            return lambda: None
        from rich.progress import Progress

        self.bar = Progress(transient=True)
        self.bar.start()
        task = self.bar.add_task(self.description, total=self.total)
        return lambda: self.bar.advance(task)

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.bar.stop()


def view_angles(figure, angles, rate_hz: float, tint_mask=None) -> None:
    """Play a sequence in the interactive MuJoCo viewer (needs a display; check `has_display()` first)."""
    import mujoco.viewer

    if not has_display():
        raise RuntimeError("no display: the MuJoCo viewer would end the process")
    model = _preview_model(figure)
    data = mujoco.MjData(model)
    qadr = np.asarray(figure.qpos_addresses(model), dtype=int)
    moving = model.body_weldid[model.geom_bodyid] != 0
    rgba = model.geom_rgba.copy()
    tint = np.zeros(len(angles), bool) if tint_mask is None else np.asarray(tint_mask, bool)
    with mujoco.viewer.launch_passive(model, data) as viewer:
        start = time.perf_counter()
        while viewer.is_running():
            i = int((time.perf_counter() - start) * rate_hz) % len(angles)
            data.qpos[qadr] = angles[i]
            model.geom_rgba[:] = rgba
            if tint[i]:
                model.geom_rgba[moving] = TINT
            mujoco.mj_kinematics(model, data)
            viewer.sync()
            time.sleep(1.0 / 60)


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY"))
