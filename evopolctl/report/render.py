"""An animated GIF of a stored walking rollout, rendered offscreen with ``mujoco.Renderer``.

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is first imported, and a process that
has already imported it (the report has) cannot switch. Rendering therefore runs in a child
process, ``python -m evopolctl.report.render``, once per backend (EGL, then OSMesa) until one
works; a machine without offscreen GL gets a message instead of a crash (and a GL driver that
crashes takes only the child down).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

#: Offscreen backends tried in order (MUJOCO_GL values).
BACKENDS = ("egl", "osmesa")
#: Whether the report being drawn renders videos (``report --no-video``: most of a walking
#: report's time); the report sections need not pass it along.
_VIDEOS = contextvars.ContextVar("videos", default=True)
#: What a report drawn with ``--no-video`` says in place of its video.
LEFT_OUT = "no video: drawn with --no-video"


@contextlib.contextmanager
def videos(draw: bool) -> Iterator[None]:
    """Within the block, :func:`render_rollout` renders only if ``draw``."""
    token = _VIDEOS.set(draw)
    try:
        yield
    finally:
        _VIDEOS.reset(token)


def frame_times(t: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the trace samples nearest to each frame time at ``fps``, shape (frames,)."""
    times = np.arange(t[0], t[-1], 1.0 / fps)
    return np.clip(np.searchsorted(t, times), 0, t.size - 1)


def quaternion_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """(w, x, y, z) quaternions, shape (n, 4), of roll-pitch-yaw angles (x-y-z extrinsic), rad (n, 3)."""
    h = np.asarray(rpy, dtype=float) / 2
    cr, sr, cp, sp, cy, sy = np.cos(h[:, 0]), np.sin(h[:, 0]), np.cos(h[:, 1]), np.sin(h[:, 1]), np.cos(h[:, 2]), np.sin(h[:, 2])
    return np.column_stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def render_rollout(traces: dict[str, np.ndarray], path: Path, fps: float = 15.0, timeout: float = 300.0) -> str | None:
    """Render a rollout's stored traces (``t``, ``waist_pos``, ``waist_rpy``, ``link_angle``,
    ``deflection``) to an animated GIF at ``path``.

    Returns
    -------
    None when the GIF was written, else a message saying why not (no offscreen GL,
    ``--no-video``, ...).
    """
    if not _VIDEOS.get():
        return LEFT_OUT
    keep = frame_times(np.asarray(traces["t"], dtype=float), fps)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "frames.npz"
        np.savez(src, **{k: np.asarray(traces[k], dtype=float)[keep] for k in
                         ("waist_pos", "waist_rpy", "link_angle", "deflection")}, fps=fps)
        errors = []
        for backend in BACKENDS:
            env = {**os.environ, "MUJOCO_GL": backend}
            if backend == "osmesa":
                env.setdefault("PYOPENGL_PLATFORM", "osmesa")
            try:
                proc = subprocess.run([sys.executable, "-m", "evopolctl.report.render", str(src), str(path)],
                                      env=env, capture_output=True, text=True, timeout=timeout)
            except subprocess.TimeoutExpired:
                errors.append(f"{backend}: timed out after {timeout:g} s")
                continue
            if proc.returncode == 0:
                return None
            last = (proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}"])[-1]
            errors.append(f"{backend}: {last}")
    return ("no video: offscreen rendering failed with every backend (" + "; ".join(errors) + "); install EGL "
            "(libegl1, libgl1-mesa-dri) or OSMesa (libosmesa6), as .ci/run does")


def _write_gif(src: Path, path: Path, size: tuple[int, int] = (320, 480)) -> None:
    """The child process: render every frame of ``src`` and write the GIF (needs MUJOCO_GL set)."""
    import mujoco
    from PIL import Image

    from evopolctl.sim.model import load_model

    data = np.load(src)
    cm = load_model()
    qpos = cm.qpos_from(data["waist_pos"], data["link_angle"], data["deflection"])
    qpos[:, 3:7] = quaternion_from_rpy(data["waist_rpy"])
    d = mujoco.MjData(cm.model)
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = 1.3, 135.0, -15.0
    frames = []
    with mujoco.Renderer(cm.model, *size) as renderer:
        for q in qpos:
            d.qpos[:] = q
            mujoco.mj_forward(cm.model, d)
            cam.lookat[:] = (q[0], q[1], 0.3)  # follow the robot along the walk
            renderer.update_scene(d, camera=cam)
            frames.append(Image.fromarray(renderer.render()))
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / float(data["fps"])), loop=0)


if __name__ == "__main__":
    _write_gif(Path(sys.argv[1]), Path(sys.argv[2]))
