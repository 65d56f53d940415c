"""video.mp4 (and video.gif) of a run's MuJoCo replay, with the analytic walker as a ghost.

One replay is filmed: tracking if the run has it, else open_loop, else passive
(``MODE_ORDER``); ``video/mode`` in the metrics says which. Each frame shows, in a
world whose vertical is the true vertical (so the slope is tilted in the picture):

- the MuJoCo walker, from the replay's logged hip and foot positions (slope frame,
  walker.replay.ReplayResult.hip_pos / foot_pos): left leg red, right leg green
  (the MJCF's colours), unlit (emission 1) so that their colour is the same in
  every frame;
- the analytic walker (the reference state x_ref at the same phase), translucent
  blue, standing on the MuJoCo walker's stance foot, so that the gap between the
  two is the tracking error in the leg angles;
- a yellow marker on the stance foot (the foot in contact) and the checkered slope;
- a burned-in time stamp and legend (mujoco.Renderer has no text overlay: PIL).

Rendering is offscreen (mujoco.Renderer). On a headless Linux machine that needs
EGL (Debian: libegl1 libegl-mesa0 libgl1-mesa-dri), so MUJOCO_GL defaults to egl
here, before mujoco picks its GL backend at import. Frames are piped to the ffmpeg
binary that imageio-ffmpeg ships (no system ffmpeg), started so that it dies with
this process (PR_SET_PDEATHSIG) and killed on any exception or interrupt.

A video that cannot be made (no GL, no encoder) is not a traceback: ``write_video``
writes its status and reason next to the video (``status_path``), and
experiments.pipeline.write_run turns a failure into a failed ``video`` stage.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from experiments import kinematics
from experiments.options import params_of
from walker.params import LEGS, as_asymmetric

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco reads it (at its import); a user's choice wins

MODE_ORDER = ("tracking", "open_loop", "passive")  # the replay filmed: the first the run has
LEG_RGBA = ((0.85, 0.25, 0.15, 1.0), (0.15, 0.65, 0.25, 1.0))  # physical leg 0 (left), 1 (right)
GHOST_RGBA = (0.25, 0.45, 1.0, 0.35)  # the analytic walker
CONTACT_RGBA = (1.0, 0.85, 0.0, 1.0)  # the stance foot's marker
HIP_RGBA = (0.15, 0.15, 0.5, 1.0)
LEVEL_RGBA = (0.2, 0.2, 0.2, 1.0)  # a horizontal line through the stance foot
GHOST_DEPTH = 0.04  # [m] the ghost's offset away from the camera (perspective: 2 % smaller, < 2 px)
LEG_RADIUS = 0.02  # [m] drawn rod radius (the MJCF's is 0.01: too thin at 640 px)
CAMERA_DISTANCE = 2.4  # [m] from the hip; 45 deg fovy: about 2 m of height, 3.5 m of width in view
GIF_FPS = 15  # [1/s] the GIF takes every other frame of a 30 fps video
STATUS_SUFFIX = ".json"

_RENDER_XML = """
<mujoco model="video">
  <visual>
    <global offwidth="{w}" offheight="{h}"/>
    <quality shadowsize="0" offsamples="4"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5"/>
    <!-- clip planes in units of the extent: the 1 km ramp must not set them -->
    <map znear="0.01" zfar="100"/>
  </visual>
  <statistic extent="1" center="0 0 0"/>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.78 0.78 0.74" rgb2="0.62 0.62 0.58"
             width="64" height="64"/>
    <material name="grid" texture="grid" texrepeat="4 4" texuniform="true"/>
  </asset>
  <worldbody>
    <light pos="0 -3 4" dir="0 0.6 -0.8" directional="true" castshadow="false"/>
    <!-- the slope: a long ramp whose top face is the slope frame's plane z = 0, rotated by
         the slope angle about y; its front face shows the incline in the side view -->
    <body name="slope" quat="{qw} 0 {qy} 0">
      <geom name="slope" type="box" size="500 0.3 0.05" pos="0 0 -0.05" material="grid"/>
    </body>
    <!-- a backdrop far behind the walker (normal -y), instead of the costly skybox -->
    <geom name="backdrop" type="plane" size="0 0 1" pos="0 8 0" quat="0.7071068 0.7071068 0 0"
          rgba="0.86 0.9 0.95 1"/>
  </worldbody>
</mujoco>
"""


class VideoError(RuntimeError):
    """The video cannot be made on this machine (rendering or encoding); the message says why."""


@dataclass(frozen=True)
class VideoOptions:
    """fps [1/s]; width, height [px] (rounded down to even: H.264's yuv420p needs it);
    gif: also write the first gif_seconds [s] at half size and GIF_FPS."""

    fps: int = 30
    width: int = 640
    height: int = 360
    gif: bool = False
    gif_seconds: float = 4.0


def status_path(path: Path) -> Path:
    """Where write_video leaves its metrics (video/status, video/reason, ...) for the run."""
    return path.with_suffix(STATUS_SUFFIX)


def pick_replay(replays: dict[str, Any]) -> tuple[str, Any] | None:
    """(mode, ReplayResult) of the replay to film (MODE_ORDER), or None."""
    for mode in MODE_ORDER:
        if mode in replays and len(getattr(replays[mode], "t", ())) > 0:
            return mode, replays[mode]
    return None


def frame_times(t0: float, t1: float, fps: int) -> np.ndarray:
    """(n,) times [s] of the frames of a replay logged over [t0, t1]: t0 + k / fps up
    to t1, so n = floor((t1 - t0) fps) + 1 and the video lasts n / fps, within one
    frame of the replay's duration."""
    n = math.floor((t1 - t0) * fps + 1e-9) + 1
    return t0 + np.arange(n) / fps


def slope_to_world(slope: float) -> np.ndarray:
    """(3, 3) rotation from the slope frame (x down the slope, z its normal; the
    MJCF's world) to a frame with z up: x_slope -> (cos g, 0, -sin g)."""
    c, s = math.cos(slope), math.sin(slope)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True)
class Poses:
    """Per frame (n frames), world frame [m]: hip (n, 3), feet (n, 2, 3) of physical
    legs 0, 1; ghost_hip (n, 3) and ghost_feet (n, 2, 3) of the analytic walker (NaN
    without a reference); stance (n,) int, the physical stance leg; step (n,) int,
    strikes before the frame."""

    t: np.ndarray
    hip: np.ndarray
    feet: np.ndarray
    ghost_hip: np.ndarray
    ghost_feet: np.ndarray
    stance: np.ndarray
    step: np.ndarray


def poses(res: Any, slope: float, fps: int, params: Any) -> Poses:
    """The walkers' positions at the frame times of a ReplayResult ``res`` of the
    walker ``params`` (WalkerParams or AsymmetricWalkerParams).

    The MuJoCo positions are interpolated linearly between log samples (they are
    physical, continuous through a strike); the stance leg is the last sample's at
    or before the frame, and the reference state is interpolated only between two
    samples of that step, so a frame never mixes two steps.
    The analytic walker stands on the MuJoCo stance foot, its hip and swing foot
    placed from there by walker.model's ``points`` (the one model's kinematics, in
    the slope frame; each step with its stance leg's parameter vector).
    """
    t = np.asarray(res.t, float)
    ft = frame_times(float(t[0]), float(t[-1]), fps)
    rot = slope_to_world(slope)
    hip_s = np.stack([np.interp(ft, t, res.hip_pos[:, k]) for k in range(3)], axis=1)
    feet_s = np.stack([np.stack([np.interp(ft, t, res.foot_pos[:, j, k]) for k in range(3)], axis=1)
                       for j in range(2)], axis=1)
    i = np.clip(np.searchsorted(t, ft + 1e-12, side="right") - 1, 0, len(t) - 1)
    j = np.minimum(i + 1, len(t) - 1)
    legs = np.asarray(res.stance_leg, int)
    stance = legs[i]
    refs = np.asarray(res.x_ref, float)
    # linear between the samples around the frame while they are of one step (the
    # roles swap at a strike); held at the earlier one across a strike
    span = np.where(j > i, t[j] - t[np.minimum(i, j)], 1.0)
    w = np.where(legs[j] == stance, np.clip((ft - t[i]) / span, 0.0, 1.0), 0.0)[:, None]
    x_ref = (1 - w) * refs[i] + w * refs[j]
    n = len(ft)
    rows = np.arange(n)
    foot = feet_s[rows, stance]
    vectors = [as_asymmetric(params).vector(slope, side) for side in LEGS]  # per physical stance leg
    points = kinematics.points()
    hip_rel, swing_rel = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    for k in np.flatnonzero(np.all(np.isfinite(x_ref[:, :2]), axis=1)):
        h, _, _, f = points(x_ref[k, :2], vectors[stance[k]])  # (s, n) from the stance foot [m]
        hip_rel[k] = (h[0], 0.0, h[1])
        swing_rel[k] = (f[0], 0.0, f[1])
    g_hip = foot + hip_rel
    g_feet = np.empty_like(feet_s)
    g_feet[rows, stance] = foot
    g_feet[rows, 1 - stance] = foot + swing_rel
    step = np.searchsorted(np.asarray(res.strike_times, float), ft, side="right")
    return Poses(t=ft, hip=hip_s @ rot.T, feet=feet_s @ rot.T, ghost_hip=g_hip @ rot.T,
                 ghost_feet=g_feet @ rot.T, stance=stance, step=step)


def _use_egl_if_headless() -> None:
    """mujoco reads MUJOCO_GL once, when it is first imported. If that was before this
    module (an in-process write, after the replays), GL is off, as walker.replay sets
    it by default (its replays never render), or it is GLFW, which needs a display:
    on Linux without a display, use EGL all the same (outputs.video asked for frames)."""
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:
        return
    chosen = getattr(gl_context, "_MUJOCO_GL", None)
    if sys.platform.startswith("linux") and chosen in ("disable", "") and not os.environ.get("DISPLAY"):
        with contextlib.suppress(ImportError, AttributeError, OSError):
            from mujoco.egl import GLContext

            gl_context.GLContext = GLContext


def _renderer(slope: float, width: int, height: int):
    """A mujoco.Renderer of the slope scene; VideoError when there is no GL here."""
    import mujoco

    _use_egl_if_headless()
    xml = _RENDER_XML.format(w=width, h=height, qw=math.cos(slope / 2), qy=math.sin(slope / 2))
    model = mujoco.MjModel.from_xml_string(xml)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as err:  # no GL context: EGL/OSMesa missing, or no display for GLFW
        gl = os.environ.get("MUJOCO_GL", "")
        raise VideoError(f"offscreen rendering is not available (MUJOCO_GL={gl!r}: {type(err).__name__}: "
                         f"{err}); on a headless Debian machine install libegl1 libegl-mesa0 "
                         "libgl1-mesa-dri and use MUJOCO_GL=egl") from None
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)  # the static geoms' poses (the scene reads data.geom_xpos)
    return model, data, renderer


def _add_geom(scene, kind: int, size, pos, mat, rgba) -> Any:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return None
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float),
                        np.asarray(mat, float).ravel(), np.asarray(rgba, np.float32))
    g.emission, g.specular = 0.4, 0.0  # nearly flat colour: about the same in every frame
    scene.ngeom += 1
    return g


def _rod(scene, a: np.ndarray, b: np.ndarray, radius: float, rgba) -> None:
    import mujoco

    g = _add_geom(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, (radius, 0, 0), a, np.eye(3), rgba)
    if g is not None:
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, np.asarray(a, float), np.asarray(b, float))


def _sphere(scene, p: np.ndarray, radius: float, rgba) -> None:
    import mujoco

    _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, (radius, radius, radius), p, np.eye(3), rgba)


def _walker(scene, hip: np.ndarray, feet: np.ndarray, rgba: tuple, radius: float) -> None:
    for j in range(2):
        _rod(scene, hip, feet[j], radius, rgba[j])
    _sphere(scene, hip, 2.5 * radius, rgba[2])


class _Text:
    """Burns lines of text into an (h, w, 3) uint8 frame (PIL)."""

    def __init__(self, height: int) -> None:
        from PIL import ImageFont

        self.size = max(10, height // 24)
        try:
            self.font = ImageFont.load_default(size=self.size)
        except TypeError:  # Pillow < 10.1: a fixed bitmap font
            self.font = ImageFont.load_default()

    def draw(self, frame: np.ndarray, lines: list[str], right: str = "") -> np.ndarray:
        from PIL import Image, ImageDraw

        img = Image.fromarray(frame)
        d = ImageDraw.Draw(img)
        pad = self.size // 2
        for k, line in enumerate(lines):
            d.text((pad, pad + k * (self.size + 4)), line, fill=(0, 0, 0), font=self.font)
        if right:
            width = d.textlength(right, font=self.font)
            d.text((img.width - pad - width, pad), right, fill=(0, 0, 0), font=self.font)
        return np.asarray(img)


def _die_with_parent() -> None:  # in the ffmpeg child, before exec
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG


class _Encoder:
    """An ffmpeg (imageio-ffmpeg's binary) child that encodes raw RGB frames from its
    stdin to H.264; killed by ``close(ok=False)`` and when this process dies."""

    def __init__(self, path: Path, width: int, height: int, fps: int) -> None:
        try:
            import imageio_ffmpeg

            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except Exception as err:  # not installed, or no binary for this platform
            raise VideoError(f"no ffmpeg: imageio-ffmpeg is missing or has no binary here ({err})") from None
        cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}",
               "-r", str(fps), "-i", "-", "-an", "-vcodec", "libx264", "-preset", "veryfast", "-crf", "23",
               "-pix_fmt", "yuv420p", "-movflags", "+faststart", str(path)]
        linux = sys.platform.startswith("linux")
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     preexec_fn=_die_with_parent if linux else None)

    def write(self, frame: np.ndarray) -> None:
        try:
            self.proc.stdin.write(np.ascontiguousarray(frame).tobytes())
        except BrokenPipeError:
            raise VideoError(f"ffmpeg stopped: {self._stderr()}") from None

    def _stderr(self) -> str:
        with contextlib.suppress(Exception):
            return self.proc.stderr.read().decode(errors="replace").strip()[-500:]
        return ""

    def close(self, ok: bool) -> None:
        if not ok:  # an error or an interrupt: no half-written encoder left behind
            self.proc.kill()
            self.proc.wait()
            return
        self.proc.stdin.close()
        code = self.proc.wait()
        if code != 0:
            raise VideoError(f"ffmpeg failed (exit status {code}): {self._stderr()}")


def render(res: Any, mode: str, slope: float, path: Path, params: Any, options: VideoOptions = VideoOptions(),
           gif_path: Path | None = None) -> dict[str, Any]:
    """Render the replay ``res`` (a ReplayResult of ``mode``, walker ``params``) on
    the slope ``slope`` [rad] to the H.264 file ``path`` (and the GIF ``gif_path``);
    its video/* metrics.
    Raises VideoError when the machine cannot render or encode."""
    import mujoco

    from experiments import interrupts

    t_start = time.perf_counter()
    w, h = options.width - options.width % 2, options.height - options.height % 2
    pz = poses(res, slope, options.fps, params)
    _, data, renderer = _renderer(slope, w, h)
    text = _Text(h)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    # side view, x to the right, from a little above so that the ramp's top shows
    cam.distance, cam.azimuth, cam.elevation = CAMERA_DISTANCE, 90.0, -8.0
    flags = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX)
    ghost = (GHOST_RGBA, GHOST_RGBA, GHOST_RGBA)
    solid = (*LEG_RGBA, HIP_RGBA)
    legs = ("left", "right")
    behind = np.array([0.0, GHOST_DEPTH, 0.0])
    level = np.array([[-1.5, -0.32, 0.0], [1.5, -0.32, 0.0]])  # [m] in front of the ramp's front face
    n_steps = max(len(res.strike_times), 1)
    ending = "" if res.status == "completed" else f", {res.status} at t = {float(res.t[-1]):.2f} s"
    slope_text = "level" if slope == 0 else \
        f"slope {abs(math.degrees(slope)):.1f} deg {'uphill' if slope < 0 else 'downhill'}"
    gif_frames: list = []
    gif_every = max(1, round(options.fps / GIF_FPS))
    try:
        encoder = _Encoder(path, w, h, options.fps)
    except BaseException:
        renderer.close()
        raise
    ok = False
    try:
        for k, t in enumerate(pz.t):
            interrupts.check()
            cam.lookat[:] = pz.hip[k] - np.array([0.0, 0.0, 0.45])  # the walker centred, its feet in view
            renderer.update_scene(data, cam)
            for flag in flags:  # each is about 2x the frame time under software GL (llvmpipe)
                renderer.scene.flags[flag] = 0
            if np.all(np.isfinite(pz.ghost_hip[k])):  # a wider halo just behind: hidden where the two agree
                _walker(renderer.scene, pz.ghost_hip[k] + behind, pz.ghost_feet[k] + behind, ghost, 1.8 * LEG_RADIUS)
            foot = pz.feet[k, pz.stance[k]]
            _rod(renderer.scene, foot + level[0], foot + level[1], 0.004, LEVEL_RGBA)  # true level, for the incline
            _walker(renderer.scene, pz.hip[k], pz.feet[k], solid, LEG_RADIUS)
            _sphere(renderer.scene, pz.feet[k, pz.stance[k]], 2.2 * LEG_RADIUS, CONTACT_RGBA)
            frame = renderer.render()
            frame = text.draw(frame, [
                f"t = {t:6.2f} s   step {min(pz.step[k] + 1, n_steps)} of {n_steps}{ending}",
                f"MuJoCo {mode} (solid; red left, green right leg)",
                "analytic reference (blue ghost); yellow: stance foot in contact; dark line: level",
                f"stance: {legs[pz.stance[k]]}",
            ], right=slope_text)
            encoder.write(frame)
            if gif_path is not None and t - pz.t[0] <= options.gif_seconds and k % gif_every == 0:
                gif_frames.append(frame.copy())
        ok = True
    finally:
        encoder.close(ok)
        renderer.close()
    if gif_path is not None and gif_frames:
        from PIL import Image

        # half size by box averaging (not every other pixel): the text stays legible
        images = [Image.fromarray(f).reduce(2).quantize(colors=64, method=Image.Quantize.MEDIANCUT)
                  for f in gif_frames]
        images[0].save(gif_path, save_all=True, append_images=images[1:], duration=round(1000 * gif_every
                       / options.fps), loop=0, optimize=True)
    return {"video/status": "ok", "video/reason": "", "video/mode": mode, "video/frames": len(pz.t),
            "video/fps": options.fps, "video/width_px": w, "video/height_px": h,
            "video/duration_s": len(pz.t) / options.fps, "video/replay_duration_s": float(res.t[-1] - res.t[0]),
            "video/render_time_s": time.perf_counter() - t_start}


def options_from(outputs: Any) -> VideoOptions:
    """VideoOptions from a config's OutputsSection."""
    return VideoOptions(fps=outputs.video_fps, width=outputs.video_width, height=outputs.video_height,
                        gif=outputs.gif, gif_seconds=outputs.gif_seconds)


def write_video(result: Any, path: Path) -> None:
    """The OutputWriter entry (experiments.pipeline.WRITERS): film ``result``'s replay
    to ``path`` (video.mp4; video.gif beside it with outputs.gif), and write the
    video/* metrics to status_path(path). A run without a MuJoCo replay gets status
    "skipped"; one that cannot render or encode, "failed" and the reason."""
    cfg = result.config
    opts = options_from(cfg.outputs)
    picked = pick_replay(result.replays)
    if picked is None:
        status = {"video/status": "skipped", "video/reason": "the run has no MuJoCo replay"}
    else:
        mode, res = picked
        try:
            status = render(res, mode, math.radians(cfg.slope_deg), path, params_of(cfg), opts,
                            path.with_suffix(".gif") if opts.gif else None)
        except VideoError as err:
            with contextlib.suppress(OSError):
                path.unlink()
            status = {"video/status": "failed", "video/reason": str(err), "video/mode": mode}
    status_path(path).write_text(json.dumps(status, indent=1, sort_keys=True) + "\n")
