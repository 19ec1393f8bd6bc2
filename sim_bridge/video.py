"""Headless video of a run, replayed from the q array of its saved run.npz.

Shows the robot, the virtual foot outline (+-0.1 m) and the COM: a marker on the floor under
it (its ground projection) and a small sphere at the COM itself.  The plant's scale factors
in run.npz rebuild the same geometry.

Offscreen OpenGL: MUJOCO_GL=egl, falling back to osmesa.  PyOpenGL fixes its platform once
per process, so each attempt renders in a fresh subprocess (`python -m sim_bridge.video`).
Output is MP4 (H.264 through imageio-ffmpeg); if that fails, a GIF next to it.

    render_video("out/run.npz", "out/run.mp4")  ->  Path of the file written
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

GL_BACKENDS = ("egl", "osmesa")


def _frames(npz: Path, fps: float, width: int, height: int, max_s: float | None):
    import mujoco  # imported here: MUJOCO_GL must be set first

    from sim_bridge.plant import load_model

    with np.load(npz, allow_pickle=False) as z:
        t = z["t"]
        q = z["q"]
        ms = z["mass_scale"] if "mass_scale" in z.files else np.ones(3)
        ls = z["length_scale"] if "length_scale" in z.files else np.ones(3)
    model = load_model(ms, ls)
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height=height, width=width)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = [0.0, 0.0, 0.6]
    cam.distance = 3.2
    cam.azimuth = 90.0            # look along +y: x to the right, z up
    cam.elevation = -8.0
    t_end = t[-1] if max_s is None else min(t[-1], t[0] + max_s)
    times = np.arange(t[0], t_end + 1e-9, 1.0 / fps)
    idx = np.minimum(np.searchsorted(t, times - 1e-9), len(t) - 1)
    eye = np.eye(3).flatten()
    for k in idx:
        data.qpos[:] = q[k]
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera=cam)
        scn = renderer.scene
        c = data.subtree_com[1].copy()
        for pos, size, rgba, kind in (
                ([c[0], 0.0, 0.012], [0.035, 0.035, 0.002], [0.9, 0.1, 0.1, 1.0],
                 mujoco.mjtGeom.mjGEOM_CYLINDER),
                (c, [0.03, 0.03, 0.03], [0.9, 0.1, 0.1, 0.8], mujoco.mjtGeom.mjGEOM_SPHERE)):
            if scn.ngeom >= scn.maxgeom:
                break
            mujoco.mjv_initGeom(scn.geoms[scn.ngeom], int(kind), np.array(size, float),
                                np.array(pos, float), eye, np.array(rgba, np.float32))
            scn.ngeom += 1
        yield renderer.render().copy()


def _write(frames, out: Path, fps: float) -> Path:
    import imageio.v2 as imageio

    frames = list(frames)
    if not frames:
        raise RuntimeError("no frames")
    if out.suffix.lower() != ".gif":
        try:
            w = imageio.get_writer(out, fps=fps, codec="libx264", quality=7,
                                   macro_block_size=8, pixelformat="yuv420p")
            for f in frames:
                w.append_data(f)
            w.close()
            return out
        except Exception as e:  # noqa: BLE001 - any ffmpeg problem: fall back to GIF
            print(f"mp4 failed ({e}); writing a GIF", file=sys.stderr)
            out = out.with_suffix(".gif")
    imageio.mimsave(out, frames, duration=1.0 / fps, loop=0)
    return out


def render_video(npz: str | Path, out: str | Path, fps: float = 30.0, width: int = 640,
                 height: int = 480, max_s: float | None = None,
                 backends: tuple[str, ...] = GL_BACKENDS, timeout_s: float = 600.0) -> Path:
    """Render run.npz to out (.mp4, or .gif); tries each GL backend in a subprocess."""
    npz, out = Path(npz), Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    repo = Path(__file__).resolve().parent.parent
    errors = []
    for gl in backends:
        env = dict(os.environ, MUJOCO_GL=gl, PYOPENGL_PLATFORM=gl)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(repo), env.get("PYTHONPATH")]))
        cmd = [sys.executable, "-m", "sim_bridge.video", str(npz), str(out), "--fps", str(fps),
               "--width", str(width), "--height", str(height)]
        if max_s is not None:
            cmd += ["--max-s", str(max_s)]
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout_s)
        if p.returncode == 0 and p.stdout.strip():
            return Path(p.stdout.strip().splitlines()[-1])
        errors.append(f"{gl}: {p.stderr.strip()[-400:]}")
    raise RuntimeError("offscreen rendering failed with every backend:\n" + "\n".join(errors))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="render a run.npz to MP4/GIF (offscreen)")
    ap.add_argument("npz", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--max-s", type=float, default=None)
    a = ap.parse_args(argv)
    if "MUJOCO_GL" not in os.environ:        # direct call: pick EGL (the subprocess path)
        os.environ["MUJOCO_GL"] = "egl"
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    path = _write(_frames(a.npz, a.fps, a.width, a.height, a.max_s), a.out, a.fps)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
