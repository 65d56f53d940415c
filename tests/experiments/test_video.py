"""video.mp4 (experiments/video.py, issue 17 deliverable 2): a run with outputs.video
writes it; read back with imageio-ffmpeg, its frame count, size and duration match
the replay's logged duration and outputs.video_fps; frames at the start, middle and
end show the MuJoCo walker inside the picture; a machine that cannot render gives a
failed ``video`` stage with a reason, not a traceback; a signal while the video is
written ends the run in time with no ffmpeg left behind.

Cost: one tiny uphill computation (N = 10, 3 tracking steps, about 2.6 s of walking,
78 frames) shared by the in-process tests, and two short subprocesses.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from experiments import config, interrupts, pipeline
from experiments.options import params_of

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")

REPO = Path(__file__).resolve().parent.parent.parent
TINY = ["optimizer.intervals=10", "mujoco.modes=[tracking]", "mujoco.steps=3", "expect.mujoco={}",
        "outputs.figures=false", "outputs.recording=false", "outputs.video=true"]
FPS = 30


@pytest.fixture(scope="module")
def computed():
    cfg = config.load(REPO / "configs" / "uphill.yaml", TINY)
    result = pipeline.compute(cfg)
    assert result.ok, result.metrics.get("run/reason")
    return result


def _frames(path: Path) -> tuple[dict, list[np.ndarray]]:
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return meta, [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]


def _leg_pixels(frame: np.ndarray, leg: int) -> np.ndarray:
    """(k, 2) row, column of the pixels of physical leg 0 (red) or 1 (green): the
    channel of that leg well above both others (the floor is grey, the backdrop
    pale blue, the ghost blue, the contact marker yellow: none of them passes)."""
    rgb = frame.astype(int)
    main, others = rgb[..., 0 if leg == 0 else 1], np.delete(rgb, 0 if leg == 0 else 1, axis=2)
    mask = (main > 100) & (main > 1.5 * others.max(axis=2))
    return np.argwhere(mask)


@pytest.mark.parametrize("forked", [True, False], ids=["forked_writer", "in_process"])
def test_run_writes_a_video_of_the_replay(computed, tmp_path, forked):
    # forked: the CLI's OutputWriter child (imports experiments.video before mujoco);
    # in-process: mujoco was imported by the replays with GL off (walker.replay)
    writers = pipeline.start_writers(computed.config) if forked else {}
    assert set(writers) == ({"video"} if forked else set())
    try:
        pipeline.write_run(computed, tmp_path, writers=writers)
    finally:
        for writer in writers.values():
            writer.stop()
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["run/status"] == "ok" and m["video/status"] == "ok", m.get("run/reason")
    assert m["video/mode"] == "tracking"
    assert not (tmp_path / "video.json").exists()  # moved into metrics.json

    # The replay's own log (trajectories.npz), not the video module's frame times.
    t = np.load(tmp_path / "trajectories.npz")["mujoco_tracking_t"]
    duration = float(t[-1] - t[0])
    assert duration > 2.0  # three steps of about 0.8 s
    meta, frames = _frames(tmp_path / "video.mp4")
    count, secs = imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "video.mp4"))
    # One frame of tolerance: a frame per 1/FPS from the first sample, and whether
    # one falls on the last sample depends on how duration * FPS rounds.
    assert abs(count - duration * FPS) <= 1.0, (count, duration)
    assert len(frames) == count == m["video/frames"]
    assert meta["size"] == (640, 360) and meta["fps"] == FPS
    assert abs(secs - duration) <= 1.0 / FPS + 0.01, (secs, duration)  # ffmpeg rounds secs to 10 ms

    h, w = frames[0].shape[:2]
    for k in (0, len(frames) // 2, len(frames) - 1):
        for leg in (0, 1):
            px = _leg_pixels(frames[k], leg)
            # a 1 m leg is about 170 px long and 6 px wide here: ~0.4 % of the frame
            assert len(px) > 0.001 * h * w, f"frame {k}: leg {leg} has {len(px)} pixels"
            row, col = px.mean(axis=0)
            assert 0.1 * h < row < 0.9 * h and 0.1 * w < col < 0.9 * w, f"frame {k}, leg {leg} at {row, col}"


def test_ghost_geometry_agrees_with_mujoco(computed):
    """The ghost's construction (stance foot, leg angles from the slope normal,
    slope-to-world rotation), fed MuJoCo's own state instead of the reference, must
    land on MuJoCo's logged hip and swing foot: an independent check of the angle
    and rotation conventions. Tolerance 0.1 mm: angles and positions are each
    interpolated linearly between 10 ms log samples, which differ by about
    w^2 dt^2 L / 8 = 3e-5 m at w = 1.5 rad/s. Frames within a log interval of a
    strike are left out: there the roles are held, not interpolated (up to v dt = 5 mm)."""
    import dataclasses

    from experiments import video

    res = computed.replays["tracking"]
    own = video.poses(dataclasses.replace(res, x_ref=res.x), math.radians(computed.config.slope_deg), FPS,
                      params_of(computed.config))
    dt = float(np.median(np.diff(res.t)))
    away = np.all(np.abs(own.t[:, None] - res.strike_times[None, :]) > dt, axis=1)
    assert away.sum() > 0.8 * len(own.t)
    assert np.abs(own.ghost_hip - own.hip)[away].max() < 1e-4
    assert np.abs(own.ghost_feet - own.feet)[away].max() < 1e-4
    # the world frame's z is up: the hip is above both feet, and uphill means the hip
    # rises as it moves forward (+x)
    assert np.all(own.hip[:, 2] > own.feet[:, :, 2].max(axis=1))
    assert own.hip[-1, 0] > own.hip[0, 0] and own.hip[-1, 2] > own.hip[0, 2]


def test_no_gl_is_a_failed_video_stage(computed, tmp_path, monkeypatch):
    from experiments import video

    def no_gl(*_args):
        raise video.VideoError("offscreen rendering is not available (test)")

    monkeypatch.setattr(video, "_renderer", no_gl)
    pipeline.write_run(computed, tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["video/status"] == "failed" and m["run/status"] == "failed"
    assert "video" in m["run/failed_stages"].split(",")
    assert "offscreen rendering is not available" in m["run/reason"]
    assert not (tmp_path / "video.mp4").exists()
    computed.stages.pop("video")  # write_run recorded the stage on the shared result


def test_missing_gl_backend_gives_a_clear_reason():
    """osmesa is not installed here (libosmesa6); the real renderer must say so
    plainly. Skipped where osmesa works."""
    code = ("import os; os.environ['MUJOCO_GL'] = 'osmesa'\n"
            "from experiments import video\n"
            "try:\n    video._renderer(0.0, 64, 64)\nexcept video.VideoError as e:\n    print('VideoError', e)\n"
            "else:\n    print('rendered')\n")
    env = dict(os.environ, PYTHONPATH=str(REPO), OPENBLAS_NUM_THREADS="1")
    env.pop("MUJOCO_GL", None)
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    if out.stdout.startswith("rendered"):
        pytest.skip("osmesa renders on this machine")
    assert out.stdout.startswith("VideoError"), out.stdout + out.stderr
    assert "MUJOCO_GL='osmesa'" in out.stdout and "libegl1" in out.stdout


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and PR_SET_PDEATHSIG")
def test_signal_while_the_video_is_written_stops_ffmpeg(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO), OPENBLAS_NUM_THREADS="1",
               **{interrupts.TEST_HOOK_ENV: "write/video@1.0:SIGTERM"})
    # 120 fps: about 310 frames, several seconds of rendering, so that the signal a
    # second after the result reaches the writer meets ffmpeg at work on any machine
    cmd = [sys.executable, "-m", "experiments", "run", str(REPO / "configs" / "uphill.yaml"), "--out",
           str(tmp_path / "r"), "-q", *(x for o in (*TINY, "outputs.video_fps=120") for x in ("--set", o))]
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = False  # an ffmpeg writing into the run was alive at some point (so the signal met one)
    deadline = time.time() + 300
    while proc.poll() is None and time.time() < deadline:
        seen = seen or any(_cmdline_has(p, "ffmpeg") and _cmdline_has(p, str(tmp_path)) for p in _pids())
        time.sleep(0.02)
    _, err = proc.communicate(timeout=10)
    t_exit = time.time()
    sent = re.search(r"test-signal \S+ ([0-9.]+)", err)
    assert sent, err[-2000:]
    assert seen, "no ffmpeg was seen during the run"
    assert proc.returncode == interrupts.EXIT_INTERRUPTED, err[-2000:]
    assert t_exit - float(sent.group(1)) < 2.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.interrupted"]
    time.sleep(0.2)  # PR_SET_PDEATHSIG is delivered as the writer dies
    leftover = [p for p in _pids() if _cmdline_has(p, str(tmp_path))]
    assert not leftover, f"processes still writing into the run: {leftover}"


def _cmdline_has(p: Path, text: str) -> bool:
    try:
        return text.encode() in (p / "cmdline").read_bytes()
    except OSError:
        return False


def _pids() -> list[Path]:
    return [p for p in Path("/proc").iterdir() if p.name.isdigit()]
