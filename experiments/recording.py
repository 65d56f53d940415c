"""Rerun recording of a run: one ``recording.rrd`` with its layout (blueprint) inside.

Entity layout (degrees in logged values, as at every report boundary):

* ``world/``                 3D, Z up, X forward; ``world/ground`` the slope line;
  ``world/<source>/walker``  animated: a Transform3D at the hip, children ``legs``
                             (two strips hip -> foot) and ``hip``; ``world/<source>/
                             hip_path`` and ``footprints`` are static. Sources:
                             ``analytic`` (the optimized gait, or the passive cycle,
                             repeated) and ``mujoco_<mode>`` for each replay, each in
                             its own colour;
* ``series/angles|rates|torques/<source>/<name>``  time series on ``sim_time``
                             (torques: ``*_ff`` feedforward, ``*_fb`` feedback [N m];
                             an all-zero torque is not logged), named in the legend by
                             source ("analytic θs", "MuJoCo tracking θs"): the analytic
                             curve wide, each MuJoCo one thin over it;
* ``convergence/<name>``     post-impact states of the 100-step simulation on ``step``
                             and, at each strike's time, on ``sim_time`` (so that the
                             view is not blank under the default timeline);
* ``decay/<source>/...``     log10 deviation from the cycle per step, the same way;
* ``phase/<source>``         phase portraits of leg 0 (paper Fig. 1), LineStrips2D of
                             (angle [deg], -rate x sqrt(L/g) [deg]; image y points down,
                             so a positive rate is up): the phases wide, each impact
                             jump thin (both jumps of a closed cycle, the closing one
                             included); ``phase/axes`` axes, ticks and labels; the view's
                             bounds hold every gait and completed replay;
* ``multipliers/``           unit circle and multipliers (LineStrips2D, Points2D);
* ``sweep/<metric>``         sweep metrics on the ``sweep_index`` timeline and on
                             ``sweep_value_x1000`` (the swept value times 1000);
                             ``sweep_figure`` the sweep figure (figures/sweep.png) as an
                             encoded image, the panel the layout shows (static, so it
                             is not blank under ``sim_time``);
* ``cascade/theta_s_deg``     the bifurcation diagram (cascade runs): every recorded
                             theta_S+ [deg] as a point on the ``slope_x1000``
                             timeline (the slope [deg] times 1000); ``cascade/
                             distinct`` the number of distinct values per slope,
                             ``cascade/fell`` 1 at slopes where the walker fell;
                             ``cascade/doublings`` a markdown table of the doublings;
* ``basin/figure``           the basin maps figure (basin stage; basin.png as an
                             encoded image), and ``basin/<gait>/<engine>`` each map as an
                             image, one pixel per grid point coloured by class (stance
                             angle offset up, stance rate offset to the right);
* ``map/figure``             the feasibility map of a two-axis optimizer sweep
                             (feasibility_map.png, experiments.feasibility) as an
                             encoded image;
* ``metrics/<name>``         every numeric metric of metrics.json (static Scalars);
* ``summary``                markdown summary.

Two-step (stride) runs (``steps: 2``) log the legs by side instead of by
role, so that the left and right steps can be told apart:

* ``series/angles|rates/<source>/left_deg|right_deg`` (``_deg_s``) each physical leg;
* ``series/torques/<source>/ankle_left_ff_nm``, ``ankle_right_ff_nm`` (each ankle's
  torque, zero while that leg swings) and ``hip_ff_nm`` (tau_H on the swing leg);
* ``phase/<source>/left`` and ``/right`` each leg's phase portrait over the walk;
* the analytic walker is the optimized stride (or the passive stride cycle) repeated;
  the left leg is drawn darker than the right one everywhere;
* ``asymmetry``: a markdown table of left / right / symmetry index of each gait
  (passive, optimized, unconstrained, MuJoCo), shown before the summary.

Size: whatever the walker's time scale, each animated walker has at most
``MAX_FRAMES`` frames (``FRAME_RATE`` of simulated time, decimated evenly beyond
that) and each analytic step at most ``kinematics.MAX_STEP_SAMPLES`` samples (200 Hz
below that), so a huge walker (``walker.leg_length: 1e6``) writes as much as a small one.

Timelines: ``sim_time`` (duration, s), ``step`` (sequence), ``sweep_index`` and
``sweep_value_x1000`` (sequence) for sweeps, ``slope_x1000`` (sequence) for the
cascade. Only this module calls Rerun.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from experiments.kinematics import Walk, leg_angles, periodic_samples, simulation_walk, slope_line, stride_samples, walk
from experiments.outcome import verdict

COLORS = {
    "analytic": (31, 119, 180),
    "passive_sim": (44, 160, 44),
    "optimized": (214, 39, 40),
    "unconstrained": (127, 127, 127),
    "passive": (31, 119, 180),
    "mujoco_passive": (227, 119, 194),
    "mujoco_open_loop": (148, 103, 189),
    "mujoco_tracking": (255, 127, 14),
}
# Time series: the analytic curve wide and drawn under the MuJoCo ones, each MuJoCo
# curve thin, so that a replay that tracks the reference leaves it visible on both
# sides (at equal widths the MuJoCo curve covered the analytic one).
SERIES_WIDTH = {"analytic": 3.5}
MUJOCO_WIDTH = 1.2  # [px]
FRAME_RATE = 50.0  # [Hz] of the 3D animation
# Bounds on what one replay writes, whatever the walker's time scale: with L = 1e6 m
# a step lasts minutes and a fixed rate of physical time wrote for 146 s (issue 12).
MAX_FRAMES = 2000  # 3D walker frames per source; longer walks are decimated evenly
LEG_Y = (0.06, -0.06)  # [m] legs drawn side by side so that they do not overlap


SIDES = ("left", "right")


def _color(name: str) -> tuple[int, int, int]:
    return COLORS.get(name, (23, 190, 207))


def _side_shade(color, side: str) -> tuple[int, int, int]:
    """The left leg darker, the right one lighter (as the legs of the 3D walker)."""
    if side == "left":
        return tuple(int(c * 0.6) for c in color)
    return tuple(min(255, int(c * 0.55 + 110)) for c in color)


def _xyz(xz: np.ndarray, y: float = 0.0) -> np.ndarray:
    """(…, 3) from world (X, Z) with depth Y."""
    xz = np.asarray(xz)
    return np.stack([xz[..., 0], np.full(xz.shape[:-1], y), xz[..., 1]], axis=-1)


def _log_walk(rec: rr.RecordingStream, source: str, w: Walk, radius: float = 0.02) -> None:
    color = _color(source)
    base = f"world/{source}"
    rec.log(f"{base}/hip_path", rr.LineStrips3D([_xyz(w.hip)], colors=[color], radii=0.004), static=True)
    strikes = []
    for leg in (0, 1):
        on_ground = np.abs(w.feet[:, leg, 1] - 0.0) < 1e-9
        if np.any(on_ground):
            strikes.append(_xyz(np.unique(np.round(w.feet[on_ground, leg], 6), axis=0), LEG_Y[leg]))
    if strikes:
        rec.log(f"{base}/footprints", rr.Points3D(np.vstack(strikes), colors=[color], radii=0.025), static=True)
    if len(w.t) == 0:
        return
    frames = _frame_times(w.t[0], w.t[-1])
    idx = np.clip(np.searchsorted(w.t, frames), 0, len(w.t) - 1)
    rec.log(f"{base}/walker/hip", rr.Points3D([[0.0, 0.0, 0.0]], colors=[color], radii=0.06), static=True)
    # One column per entity (send_columns), not a log per frame: 2000 frames took
    # 15 s as separate logs on a loaded machine, 0.1 s as columns.
    n = len(frames)
    hip = _xyz(w.hip[idx])  # (n, 3)
    feet = np.stack([_xyz(w.feet[idx, leg], LEG_Y[leg]) - hip for leg in (0, 1)], axis=1)  # (n, 2, 3)
    at_hip = np.broadcast_to([[0.0, LEG_Y[0], 0.0], [0.0, LEG_Y[1], 0.0]], (n, 2, 3))  # each leg from the hip
    strips = np.stack([at_hip, feet], axis=2)  # (n, 2 legs, 2 points, 3), hip frame
    shade = np.tile([tuple(int(c * 0.6) for c in color), color], (n, 1))  # leg 0 darker
    per_frame = [2] * n
    times = [rr.TimeColumn("sim_time", duration=frames)]
    rec.send_columns(f"{base}/walker", indexes=times, columns=rr.Transform3D.columns(translation=hip))
    rec.send_columns(f"{base}/walker/legs", indexes=times, columns=rr.LineStrips3D.columns(
        strips=strips.reshape(2 * n, 2, 3), colors=shade, radii=np.full(2 * n, radius)).partition(per_frame))
    rec.send_columns(f"{base}/walker/feet", indexes=times, columns=rr.Points3D.columns(
        positions=feet.reshape(2 * n, 3), colors=shade, radii=np.full(2 * n, 0.03)).partition(per_frame))


def _frame_times(t0: float, t1: float) -> np.ndarray:
    """Animation times [s] from t0 to t1: FRAME_RATE, or MAX_FRAMES evenly spaced
    when that would be more (a slower-than-real-time animation of a long walk)."""
    if (t1 - t0) * FRAME_RATE < MAX_FRAMES:
        return np.arange(t0, t1 + 1e-12, 1.0 / FRAME_RATE)
    return np.linspace(t0, t1, MAX_FRAMES)


def _label(source: str) -> str:
    """A source's name in legends: ``mujoco_open_loop`` -> ``MuJoCo open loop``."""
    if source.startswith("mujoco_"):
        return "MuJoCo " + source[len("mujoco_"):].replace("_", " ")
    return source.replace("_", " ")


def _width(source: str) -> float:
    return MUJOCO_WIDTH if source.startswith("mujoco_") else SERIES_WIDTH.get(source, 1.5)


def _send_series(rec: rr.RecordingStream, path: str, t: np.ndarray, values: np.ndarray, color, name: str,
                 timeline: str = "sim_time", width: float = 1.5, sim_time: np.ndarray | None = None) -> None:
    """Scalars ``values`` (K,) at ``t`` (K,) on ``timeline`` ([s] on ``sim_time``, else
    a sequence), and also at ``sim_time`` (K,) [s] when given: a series on a sequence
    timeline is blank under the default ``sim_time`` timeline unless it has a time there."""
    values = np.asarray(values, dtype=float)
    keep = np.isfinite(values)
    if not np.any(keep):
        return
    rec.log(path, rr.SeriesLines(colors=[color], names=[name], widths=[width]), static=True)
    if timeline == "sim_time":
        indexes = [rr.TimeColumn(timeline, duration=np.asarray(t, float)[keep])]
    else:
        indexes = [rr.TimeColumn(timeline, sequence=np.asarray(t, np.int64)[keep])]
        if sim_time is not None:
            indexes.append(rr.TimeColumn("sim_time", duration=np.asarray(sim_time, float)[keep]))
    rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=values[keep]))


def _log_state_series(rec, source: str, t, x, u_ff=None, u_fb=None) -> None:
    color, label, width = _color(source), _label(source), _width(source)
    x = np.asarray(x)
    deg = np.rad2deg(x)
    names = (("angles", "theta_s_deg", 0, "θs"), ("angles", "theta_n_deg", 1, "θn"),
             ("rates", "rate_s_deg_s", 2, "θs rate"), ("rates", "rate_n_deg_s", 3, "θn rate"))
    for group, name, i, what in names:
        shade = color if i % 2 == 0 else tuple(min(255, int(c * 0.55 + 110)) for c in color)
        _send_series(rec, f"series/{group}/{source}/{name}", t, deg[:, i], shade, f"{label} {what}", width=width)
    for tag, u in (("ff", u_ff), ("fb", u_fb)):
        if u is None:
            continue
        u = np.asarray(u)
        for j, joint in enumerate(("ankle", "hip")):
            if not np.any(u[:, j]):  # e.g. a passive replay's: a zero series only crowds the legend
                continue
            shade = color if j == 0 else tuple(min(255, int(c * 0.55 + 110)) for c in color)
            _send_series(rec, f"series/torques/{source}/{joint}_{tag}_nm", t, u[:, j], shade,
                         f"{label} {joint} {tag}", width=width)


def _leg0(x: np.ndarray, stance_leg: np.ndarray) -> np.ndarray:
    own = np.asarray(stance_leg) == 0
    return np.rad2deg(np.stack([np.where(own, x[:, 0], x[:, 1]), np.where(own, x[:, 2], x[:, 3])], 1))


@dataclass(frozen=True)
class PhaseCurve:
    """One leg's phase path as drawn in the 2D view.

    entity: ``phase/<source>`` (or ``.../left|right`` in two-step runs).
    points: (K, 2) (angle [deg], -rate x sqrt(L/g) [deg]): the rate in the pendulum's
        time unit so that both axes span similar ranges in a 2D view, which draws x
        and y to the same scale (deg and deg/s differ about five-fold); negated
        because image y points down.
    breaks: indices k at which the stance leg changed between samples k-1 and k:
        an impact, where the rate jumps at a constant angle.
    closed: a periodic cycle, whose last sample is followed by its first across the
        impact that closes it.
    frames: the view's bounds hold this curve: the gaits and the replays that walked
        to the end, not a fall (whose path runs far out and would shrink the gaits).
    """

    entity: str
    points: np.ndarray
    breaks: np.ndarray
    closed: bool
    color: tuple[int, int, int]
    frames: bool = True


def _phase_curve(entity: str, ang_deg, rate_deg_s, stance_leg, time_scale: float, closed: bool, color,
                 frames: bool = True) -> PhaseCurve:
    pts = np.c_[np.asarray(ang_deg, float), -np.asarray(rate_deg_s, float) * time_scale]
    breaks = np.nonzero(np.diff(np.asarray(stance_leg)) != 0)[0] + 1
    return PhaseCurve(entity, pts, breaks, closed, color, frames)


def _phase_curves(result) -> list[PhaseCurve]:
    """Every phase path of the run: the passive cycle, the optimized and unconstrained
    gaits (closed, two steps: leg 0 stance then swing), and each MuJoCo replay (open)."""
    params, opt, passive = result.params, result.optimization, result.passive
    ts = params.time_scale
    sets: list[tuple] = []  # (source, x (K, 4), stance_leg (K,), closed, frames)
    if result.two_step:
        if passive is not None and passive.stride is not None and passive.cycle_trajectory is not None:
            sets.append(("passive", passive.cycle_trajectory.x, passive.cycle_trajectory.stance_leg, True, True))
        if opt is not None:
            for source, sol in (("optimized", opt.solution), ("unconstrained", opt.unconstrained)):
                if sol is not None and sol.success:
                    _, x, _, _, leg = stride_samples(sol, 1)
                    sets.append((source, x, leg, True, True))
    else:
        if passive is not None and passive.gait is not None:
            sets.append(("passive", passive.cycle_trajectory.x, passive.cycle_trajectory.stance_leg, True, True))
        if opt is not None:
            for source, sol in (("optimized", opt.solution), ("unconstrained", opt.unconstrained)):
                if sol is not None and sol.success:
                    _, x, _, step = periodic_samples(sol, 2)
                    sets.append((source, x, step % 2, True, True))
    for mode, res in result.replays.items():
        sets.append((f"mujoco_{mode}", res.x, res.stance_leg, False, bool(res.ok)))
    curves = []
    for source, x, leg, closed, frames in sets:
        x, leg = np.asarray(x, float), np.asarray(leg)
        if result.two_step:
            ang, rate = leg_angles(x, leg)
            for j, side in enumerate(SIDES):
                curves.append(_phase_curve(f"phase/{source}/{side}", np.rad2deg(ang[:, j]), np.rad2deg(rate[:, j]),
                                           leg, ts, closed, _side_shade(_color(source), side),
                                           frames))
        else:
            a = _leg0(x, leg)
            curves.append(_phase_curve(f"phase/{source}", a[:, 0], a[:, 1], leg, ts, closed, _color(source), frames))
    return curves


def _log_phase(rec: rr.RecordingStream, c: PhaseCurve) -> None:
    """The continuous phases as wide strips, then each impact jump as a thin one (both
    jumps of a leg's cycle: into swing and into stance, the closing one included)."""
    strips = [s for s in np.split(c.points, c.breaks) if len(s) > 1]
    jumps = [c.points[k - 1 : k + 1] for k in c.breaks]
    if c.closed and len(c.points) > 1:
        jumps.append(c.points[[-1, 0]])
    light = tuple(min(255, int(v * 0.5 + 128)) for v in c.color)
    # the closed gaits drawn over the replays, which would otherwise cover them
    rec.log(c.entity, rr.LineStrips2D(strips + jumps, colors=[c.color] * len(strips) + [light] * len(jumps),
                                      radii=[0.5] * len(strips) + [0.2] * len(jumps),
                                      draw_order=20.0 if c.closed else 10.0), static=True)


def _nice_step(span: float) -> float:
    """A tick step of 1, 2 or 5 x 10^k giving about 5 ticks over ``span``."""
    raw = max(span, 1e-12) / 5.0
    mag = 10.0 ** np.floor(np.log10(raw))
    return float(mag * min((m for m in (1.0, 2.0, 5.0, 10.0) if m * mag >= raw), default=10.0))


def _phase_bounds(curves: list[PhaseCurve]) -> tuple[tuple[float, float], tuple[float, float]]:
    """(x_range, y_range) of the view: every framing curve (all curves if none frames)
    and the origin, with a margin for the tick labels, so that no gait is clipped."""
    if not curves:
        return (-30.0, 30.0), (-30.0, 30.0)
    framing = [c for c in curves if c.frames] or curves
    pts = np.vstack([c.points for c in framing] + [np.zeros((1, 2))])
    lo, hi = pts.min(0), pts.max(0)
    pad = 0.2 * np.maximum(hi - lo, 1e-9)
    return (float(lo[0] - pad[0]), float(hi[0] + pad[0])), (float(lo[1] - pad[1]), float(hi[1] + pad[1]))


def _log_phase_axes(rec: rr.RecordingStream, curves: list[PhaseCurve]) -> None:
    """Axes through the origin with ticks and labels in the view's units (a 2D view
    draws no axes of its own): x the leg angle [deg], y the rate x sqrt(L/g) [deg], up."""
    (x0, x1), (y0, y1) = _phase_bounds(curves)
    grey = (170, 170, 170)
    rec.log("phase/axes", rr.LineStrips2D([[[x0, 0.0], [x1, 0.0]], [[0.0, y0], [0.0, y1]]], colors=[grey],
                                          radii=0.15), static=True)
    step = _nice_step(max(x1 - x0, y1 - y0))
    xt = [v for v in np.arange(np.ceil(x0 / step), np.floor(x1 / step) + 1) * step if abs(v) > 1e-9]
    yt = [v for v in np.arange(np.ceil(y0 / step), np.floor(y1 / step) + 1) * step if abs(v) > 1e-9]
    tick = 0.012 * max(x1 - x0, y1 - y0)
    marks = [[[v, -tick], [v, tick]] for v in xt] + [[[-tick, v], [tick, v]] for v in yt]
    if marks:
        rec.log("phase/axes/ticks", rr.LineStrips2D(marks, colors=[grey], radii=0.15), static=True)
    # Tick labels (the y ones negated back: image y points down), then the axis titles.
    pos = [[v, 3 * tick] for v in xt] + [[-3 * tick, v] for v in yt]
    labels = [f"{v:g}" for v in xt] + [f"{-v:g}" for v in yt]
    # the titles in the corners the padding keeps clear of the curves
    pos += [[x1 - 0.12 * (x1 - x0), y1 - 0.1 * (y1 - y0)], [x0 + 0.15 * (x1 - x0), y0 + 0.04 * (y1 - y0)]]
    labels += ["x: leg angle [deg]", "y: rate x sqrt(L/g) [deg]"]
    rec.log("phase/axes/labels", rr.Points2D(pos, labels=labels, colors=[grey], radii=0.01,
                                             show_labels=True), static=True)


def _log_leg_series(rec, source: str, t, x, stance_leg, u_ff=None, u_fb=None) -> None:
    """Two-step runs: angles and rates of each physical leg, each ankle's torque
    (zero while that leg swings) and the hip torque."""
    color, label, width = _color(source), _label(source), _width(source)
    stance_leg = np.asarray(stance_leg)
    ang, rate = leg_angles(np.asarray(x), stance_leg)
    ang, rate = np.rad2deg(ang), np.rad2deg(rate)
    for j, side in enumerate(SIDES):
        shade = _side_shade(color, side)
        _send_series(rec, f"series/angles/{source}/{side}_deg", t, ang[:, j], shade, f"{label} {side} leg",
                     width=width)
        _send_series(rec, f"series/rates/{source}/{side}_deg_s", t, rate[:, j], shade,
                     f"{label} {side} leg rate", width=width)
    for tag, u in (("ff", u_ff), ("fb", u_fb)):
        if u is None:
            continue
        u = np.asarray(u)
        for j, side in enumerate(SIDES):
            ankle = np.where(stance_leg == j, u[:, 0], 0.0)
            if not np.any(ankle):
                continue
            _send_series(rec, f"series/torques/{source}/ankle_{side}_{tag}_nm", t, ankle, _side_shade(color, side),
                         f"{label} {side} ankle {tag}", width=width)
        if np.any(u[:, 1]):
            _send_series(rec, f"series/torques/{source}/hip_{tag}_nm", t, u[:, 1], color, f"{label} hip {tag}",
                         width=width)


def _walk_of_stride(params, slope, sol, n_steps: int) -> tuple[Walk, np.ndarray]:
    t, x, u, step, leg = stride_samples(sol, max((n_steps + 1) // 2, 1))
    return walk(params, slope, t, x, step, leg), u


def _walk_of_gait(params, slope, gait, n_steps: int) -> tuple[Walk, np.ndarray]:
    t, x, u, step = periodic_samples(gait, n_steps)
    return walk(params, slope, t, x, step, step % 2), u


def _mujoco_walk(res, slope: float) -> Walk:
    """Walk from a ReplayResult's MuJoCo positions (hip_pos (K, 3), foot_pos (K, 2, 3)),
    given in the slope frame (x along the slope, z along its normal) and rotated
    here like the analytic walker."""
    from experiments.kinematics import to_world

    hip = np.asarray(res.hip_pos)
    feet = np.asarray(res.foot_pos)
    return Walk(
        t=np.asarray(res.t, float),
        hip=to_world(slope, hip[:, 0], hip[:, 2]),
        feet=to_world(slope, feet[..., 0], feet[..., 2]),
        stance_leg=np.asarray(res.stance_leg),
        x=np.asarray(res.x),
    )


def _perturbed(res) -> bool:
    """A replay started off the cycle, with a reference to measure the deviation from."""
    return getattr(res, "initial_offset", 0.0) != 0.0 and len(res.cycle_states) > 0


def _log_decay(rec: rr.RecordingStream, source: str, fit, step_times: np.ndarray) -> None:
    """log10 of the deviation from the cycle per step (walker.decay's weighted norm)
    and the fitted line over its window, on the step timeline and at each step's
    start on sim_time (``step_times`` (n + 1,) [s]: t0, then each strike)."""
    d = np.asarray(fit.deviations, dtype=float)
    n = min(len(d), len(step_times))
    d, steps, at = d[:n], np.arange(n), np.asarray(step_times, float)[:n]
    with np.errstate(divide="ignore"):
        _send_series(rec, f"decay/{source}/log10_deviation", steps, np.log10(d), _color(source),
                     f"{_label(source)} log10 deviation", timeline="step", sim_time=at)
    if fit.ok and fit.last < n:
        j = np.arange(fit.first, fit.last + 1)
        # the least-squares line passes through the window's mean step and mean log
        line = np.mean(np.log10(d[j])) + (j - j.mean()) * np.log10(fit.rate)
        _send_series(rec, f"decay/{source}/fit", j, line, (200, 200, 200),
                     f"{_label(source)} fit: {fit.rate:.3f} per step", timeline="step", sim_time=at[j])


def _slope_word(deg: float) -> str:
    return "downhill" if deg > 0 else "level" if deg == 0 else "uphill"


def _summary(result) -> str:
    cfg, m = result.config, result.metrics
    swept = next((a.points for a in cfg.sweep.axes if a.key == "slope_deg"), None)
    slope = (f"Slope swept over {min(swept):g} to {max(swept):g} deg" if swept else
             f"Slope {cfg.slope_deg:g} deg ({_slope_word(cfg.slope_deg)})")
    lines = [f"# Run `{cfg.name}`", "", f"{cfg.description}", "",
             f"**Status: {verdict(m)}**", "",
             f"{slope},"
             f" walker mu = {cfg.walker.mass_ratio:g}, beta = {cfg.walker.mass_distribution:g}, "
             f"L = {cfg.walker.leg_length:g} m, M_H = {cfg.walker.hip_mass:g} kg.", "",
             "| stage | status | note |", "| --- | --- | --- |"]
    for name, st in result.stages.items():
        lines.append(f"| {name} | {st.status} | {st.reason} |")
    lines += ["", "| metric | value |", "| --- | --- |"]
    for k in sorted(m):
        if k.startswith(("sweep/", "run/stage/")) and not k.startswith("sweep/period") and k not in (
                "sweep/points", "sweep/failed_points"):
            continue
        v = m[k]
        lines.append(f"| `{k}` | {v:.6g} |" if isinstance(v, float) else f"| `{k}` | {v} |")
    lines += ["", "Step period and step length are the paper's *stride period* and *stride length* (eq. 15).",
              "Colours: blue analytic (wide), MuJoCo thin: orange tracking, purple open loop, pink passive; "
              "red optimized, grey unconstrained. Phase portraits are leg 0; thin light segments are the impact "
              "jumps."]
    return "\n".join(lines)


def _asymmetry_table(result) -> list[str]:
    """Two-step runs: the walker's legs and left / right / symmetry index of each gait."""
    cfg, m = result.config, result.metrics
    left, right = cfg.walker.leg("left"), cfg.walker.leg("right")
    lines = [f"# Left and right steps, `{cfg.name}`", "",
             f"**Status: {verdict(m)}**", "",
             "Left step: the left leg swings and strikes, the right one is the stance leg.",
             f"Left leg mu = {left['mass_ratio']:g}, beta = {left['mass_distribution']:g}, "
             f"L = {left['leg_length']:g} m; right leg mu = {right['mass_ratio']:g}, "
             f"beta = {right['mass_distribution']:g}, L = {right['leg_length']:g} m; leg-length discrepancy "
             f"{100 * m.get('walker/leg_length_discrepancy', 0.0):.3g}%.", ""]
    quantities = (("step length [m]", "step_length_{}_m", "step_length_symmetry_index"),
                  ("step period [s]", "step_period_{}_s", "step_period_symmetry_index"),
                  ("RMS ankle torque [N m]", "torque_rms_ankle_{}_nm", None),
                  ("RMS hip torque [N m]", "torque_rms_hip_{}_nm", None),
                  ("effort [rad^2/s^4]", "effort_{}", "effort_symmetry_index"))
    candidates = [("passive/stride", "passive"), ("passive/stride/last", "passive, last found"),
                  ("opt/stride", "optimized"), ("opt_unconstrained/stride", "unconstrained"),
                  *((f"mujoco/{mode}", f"MuJoCo {mode}") for mode in result.replays)]
    sources = [(p, name) for p, name in candidates if f"{p}/step_length_left_m" in m]
    if not sources:
        return [*lines, "No stride was found."]
    lines += ["| gait | " + " | ".join(q[0] for q in quantities) + " |", "| --- |" + " --- |" * len(quantities)]

    def fmt(v):
        return "-" if v is None else f"{v:.4g}"

    for p, name in sources:
        rows = {"L": [], "R": [], "SI": []}
        for _, key, si in quantities:
            a, b = m.get(f"{p}/{key.format('left')}"), m.get(f"{p}/{key.format('right')}")
            if si:
                index = m.get(f"{p}/{si}")
            else:
                index = 2 * (a - b) / (a + b) if a is not None and b is not None and max(a, b) > 1e-6 else None
            rows["L"].append(fmt(a))
            rows["R"].append(fmt(b))
            rows["SI"].append("-" if a is None or b is None else fmt(index))
        for tag, cells in rows.items():
            lines.append(f"| {name} {tag} | " + " | ".join(cells) + " |")
    if "passive/stride/lost_discrepancy_lo" in m:
        lines += ["", f"No passive stride cycle: the leg homotopy loses it between leg-length discrepancy "
                      f"{100 * m['passive/stride/lost_discrepancy_lo']:.4g}% and "
                      f"{100 * m['passive/stride/lost_discrepancy_hi']:.4g}% ('passive, last found' is there)."]
    return [*lines, "", "L: the left step (left leg swinging) or left leg; SI = 2 (L - R) / (L + R). "
                        "Left legs are drawn darker than right legs."]


def _has_analytic_walk(result) -> bool:
    """write_recording logs an analytic walker (the same conditions as there)."""
    opt, passive = result.optimization, result.passive
    if opt is not None and opt.solution.success:
        return True
    if result.two_step:
        return passive is not None and passive.stride is not None
    return passive is not None and passive.gait is not None


def _has_torques(result) -> bool:
    """write_recording logs a torque series: the optimized gait's feedforward, or a
    replay's nonzero feedforward or feedback (the same conditions as there)."""
    opt = result.optimization
    if opt is not None and opt.solution.success:
        return True
    return any(np.any(np.asarray(u)) for res in result.replays.values()
               for u in (getattr(res, "u_ff", None), getattr(res, "u_fb", None)) if u is not None)


def _followed_walker(result) -> str | None:
    """The walker entity whose hip frame the 3D view rides in: the analytic walker,
    else the first MuJoCo replay's, else None (a fixed world view)."""
    if _has_analytic_walk(result):
        return "world/analytic/walker"
    for mode in result.replays:
        return f"world/mujoco_{mode}/walker"
    return None


def _time_axis(t0: float, t1: float) -> rrb.TimeAxis:
    """The x axis over [t0, t1] [s] on sim_time. (By default a view showed a window
    centred on the time cursor once the data spanned about a minute: uphill_stable's
    82 s walk showed 50-110 s at its end; and an axis over the whole timeline left a
    short walk in a corner of it.)"""
    return rrb.TimeAxis(view_range=rr.TimeRange(start=rr.TimeRangeBoundary.absolute(seconds=t0),
                                                end=rr.TimeRangeBoundary.absolute(seconds=max(t1, t0 + 1e-3))))


def blueprint(result, series_span: tuple[float, float] | None = None) -> rrb.Blueprint:
    """The layout of a run's recording; ``series_span`` [s] the sim_time span of the
    angle, rate and torque series (their views' x axis; None: the viewer's default)."""
    has_sweep = result.sweep is not None
    # The view's origin is the analytic walker's hip frame, and it shows the whole
    # world in that frame: the camera rides with the hip for the whole recording.
    # (EyeControls3D.tracking_entity left the eye where it started in the saved
    # recording: the walker walked out of the view, checked with rrd_screenshot.)
    followed = _followed_walker(result)
    left = [
        rrb.Spatial3DView(
            origin=followed or "world", contents=["/world/**"],
            name="walker on the slope (hip frame)" if followed else "walker on the slope",
            eye_controls=rrb.EyeControls3D(position=(0.0, -3.0, 0.2), look_target=(0.0, 0.0, -0.5),
                                           eye_up=(0.0, 0.0, 1.0)),
            line_grid=False,
        ),
        rrb.TextDocumentView(origin="summary", name="summary"),
    ]
    if result.two_step:  # the left / right table first, the full summary behind its tab
        left[1] = rrb.Tabs(rrb.TextDocumentView(origin="asymmetry", name="left / right"), left[1], active_tab=0)
    # Legends on: each curve is named by its source ("analytic", "MuJoCo tracking")
    # and quantity; the analytic curve is wide and the MuJoCo ones thin on top of it.
    legend = rrb.PlotLegend(visible=True, corner=rrb.Corner2D.RightBottom)
    whole = _time_axis(*series_span) if series_span is not None else None
    middle = [
        rrb.TimeSeriesView(origin="series/angles", name="leg angles [deg]", plot_legend=legend, axis_x=whole),
        rrb.TimeSeriesView(origin="series/rates", name="leg rates [deg/s]", plot_legend=legend, axis_x=whole),
    ]
    if _has_torques(result):  # a passive-only run has none, and the view would be blank
        middle.append(rrb.TimeSeriesView(origin="series/torques", name="torques ff / fb [N m]", plot_legend=legend,
                                         axis_x=whole))
    legs = "left and right legs" if result.two_step else "leg 0"
    (x0, x1), (y0, y1) = _phase_bounds(_phase_curves(result))
    right = [
        rrb.Spatial2DView(origin="phase", name=f"phase portrait, {legs}: angle [deg] vs rate x sqrt(L/g) [deg]",
                          visual_bounds=rrb.VisualBounds2D(x_range=[x0, x1], y_range=[y0, y1])),
        rrb.Spatial2DView(origin="multipliers", name="multipliers (unit circle)",
                          visual_bounds=_multiplier_bounds(result)),
    ]
    if getattr(result, "basins", None):
        right.append(rrb.Spatial2DView(origin="basin/figure", name="basins of attraction: analytic | MuJoCo"))
    if _has_map(result):
        right.append(rrb.Spatial2DView(origin="map/figure", name="feasibility map: success, effort, period, "
                                                                 "max |multiplier|"))
    if has_sweep and len(result.sweep.values) and not (len(result.sweep.keys) > 1 and result.config.sweep.grid):
        # The sweep's figure (as figures.sweep_figure draws it) (figures/sweep.png) as an image: a time series over the
        # swept value is blank under sim_time, the timeline of every other panel; the
        # sweep/<metric> series stay in the recording on sweep_value_x1000.
        right.append(rrb.Spatial2DView(origin="sweep_figure", name="sweep metrics against the swept value"))
    elif result.passive is not None and result.passive.simulation is not None:
        sim = result.passive.simulation
        right.append(rrb.TimeSeriesView(origin="convergence", name="100-step convergence: post-impact states "
                                                                   "at each strike", plot_legend=legend,
                                        axis_x=_time_axis(float(sim.t[0]), float(np.max(sim.strike_times,
                                                                                        initial=sim.t[0])))))
    if any(_perturbed(res) for res in result.replays.values()):
        right.append(rrb.TimeSeriesView(origin="decay", name="log10 deviation from the cycle at each strike",
                                        plot_legend=legend, axis_x=whole))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*left, row_shares=[3, 2]), rrb.Vertical(*middle), rrb.Vertical(*right),
                       column_shares=[3, 2, 2]),
        rrb.TimePanel(timeline="sim_time", expanded=False),
        collapse_panels=True,
    )


def map_blueprint() -> rrb.Blueprint:
    """A feasibility-map run (a two-axis optimizer sweep and nothing else): the map
    figure large, beside the summary. (The sweep/<metric> series stay in the
    recording; over the point index, which runs through the grid row by row, their
    curves mix the cells of different slopes, so they get no view of their own.)"""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="map/figure", name="feasibility map: success, effort, step period, "
                                                         "open-loop max |multiplier|"),
            rrb.TextDocumentView(origin="summary", name="summary"),
            column_shares=[3, 1]),
        rrb.TimePanel(timeline="sweep_index", expanded=False),
        collapse_panels=True,
    )


def cascade_blueprint() -> rrb.Blueprint:
    """The bifurcation diagram (theta_S+ against slope x 1000) over the distinct
    counts and falls, beside the doublings table and the summary."""
    hidden = rrb.PlotLegend(visible=False)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(origin="cascade/theta_s_deg", name="theta_S+ [deg] against slope x 1000 [deg]",
                                   plot_legend=hidden),
                rrb.TimeSeriesView(origin="cascade/counts", name="distinct theta_S+ values; fell (1)",
                                   plot_legend=hidden),
                row_shares=[3, 1]),
            rrb.Vertical(rrb.TextDocumentView(origin="cascade/doublings", name="doublings"),
                         rrb.TextDocumentView(origin="summary", name="summary")),
            column_shares=[3, 1]),
        rrb.TimePanel(timeline="slope_x1000", expanded=False), collapse_panels=True)


def _log_cascade(rec: rr.RecordingStream, res) -> None:
    """The diagram's points, counts and doublings (experiments.cascade.CascadeResult)."""
    milli = np.round(res.slopes_deg * 1000.0).astype(np.int64)
    times = np.concatenate([np.full(len(t), m) for m, t in zip(milli, res.theta_s_deg)]) if len(milli) else []
    values = np.concatenate(res.theta_s_deg) if len(res.theta_s_deg) else np.zeros(0)
    rec.log("cascade/theta_s_deg", rr.SeriesPoints(colors=[(230, 230, 230)], marker_sizes=[1.0], names=["theta_S+"]),
            static=True)
    if len(values):
        rec.send_columns("cascade/theta_s_deg", indexes=[rr.TimeColumn("slope_x1000", sequence=times)],
                         columns=rr.Scalars.columns(scalars=values))
    fell = np.asarray(res.fell, bool)
    # distinct values where it walked; a point at 1 only where it fell (a row of zeros hid the counts)
    for name, at, vals, color in (("distinct", ~fell, np.asarray(res.distinct, float), (31, 119, 180)),
                                  ("fell", fell, np.ones(len(fell)), (214, 39, 40))):
        rec.log(f"cascade/counts/{name}", rr.SeriesPoints(colors=[color], marker_sizes=[2.0], names=[name]),
                static=True)
        if np.any(at):
            rec.send_columns(f"cascade/counts/{name}", indexes=[rr.TimeColumn("slope_x1000", sequence=milli[at])],
                             columns=rr.Scalars.columns(scalars=vals[at]))
    lines = ["| doubling | slope [deg] |", "| --- | --- |"]
    for d in res.doublings:
        where = f"{np.degrees(d.slope):.9f}" if np.isfinite(d.slope) else f"not found: {d.reason}"
        lines.append(f"| {d.steps} -> {2 * d.steps} | {where} |")
    rec.log("cascade/doublings", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN), static=True)


def _log_basins(rec: rr.RecordingStream, result) -> None:
    """The basin maps: the figure (as PNG bytes) and each engine's map as an image."""
    import io

    from experiments import figures
    from walker.basin import CLASSES

    fig = figures.basin_figure(result)
    if fig is not None:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=figures.DPI, bbox_inches="tight")
        figures.plt.close(fig)
        rec.log("basin/figure", rr.EncodedImage(contents=buf.getvalue(), media_type="image/png"), static=True)
    palette = np.array([[int(c[i:i + 2], 16) for i in (1, 3, 5)] for c in (figures.C_BASIN[k] for k in CLASSES)],
                       dtype=np.uint8)
    for gait, res in result.basins.items():
        for engine, m in res.maps.items():
            # row 0 of an image is its top: the largest stance angle offset first
            rec.log(f"basin/{gait}/{engine}", rr.Image(palette[m.outcome[::-1]]), static=True)


def _has_map(result) -> bool:
    from experiments import feasibility

    return result.sweep is not None and feasibility.applies(result.config)


def _log_map(rec: rr.RecordingStream, result) -> None:
    """The feasibility map figure (feasibility_map.png) as PNG bytes, ``map/figure``."""
    import io

    from experiments import feasibility, figures

    fig = feasibility.make_figure(result.sweep.metrics, result.sweep.keys, result.config)
    if fig is None:
        return
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=feasibility.DPI)
    figures.plt.close(fig)
    rec.log("map/figure", rr.EncodedImage(contents=buf.getvalue(), media_type="image/png"), static=True)


MULTIPLIER_VIEW_RADIUS = 2.0  # multipliers beyond it are drawn on it, labelled with their value


def _multiplier_bounds(result) -> rrb.VisualBounds2D | None:
    """With a multiplier drawn off scale, bounds that hold the circle of
    MULTIPLIER_VIEW_RADIUS and its label (in the multipliers' own units, before their
    transform); else None: the view fits the data itself."""
    zs = [np.asarray(g.multipliers) for g in (getattr(result.passive, "gait", None), result.validation)
          if g is not None and np.all(np.isfinite(g.multipliers))]
    if not any(np.any(np.abs(z) > MULTIPLIER_VIEW_RADIUS) for z in zs):
        return None
    r = MULTIPLIER_VIEW_RADIUS
    return rrb.VisualBounds2D(x_range=[-(r + 0.9), r + 0.9], y_range=[-(r + 0.2), r + 0.2])


def _log_multipliers(rec: rr.RecordingStream, source: str, z: np.ndarray, radius: float) -> None:
    """Multipliers z (m,) complex on the complex plane. One far outside the circle
    (|z| = 130 in an unstable two-step gait) would zoom the view out until the unit
    circle is a dot: it is drawn at MULTIPLIER_VIEW_RADIUS in its direction, with its
    value as a label. Off-scale multipliers in one direction (two real ones, 11.4 and
    4.01, in the 3 deg spasticity gait) share one point and one label, largest first:
    drawn apart, the last label hid the others."""
    z = np.asarray(z, complex)
    far = np.abs(z) > MULTIPLIER_VIEW_RADIUS
    shown = np.where(far, z / np.where(far, np.abs(z), 1.0) * MULTIPLIER_VIEW_RADIUS, z)

    def value(w: complex) -> str:
        return f"{w.real:.3g}" if w.imag == 0 else f"{w.real:.3g}{w.imag:+.3g}j"

    labels = [""] * len(z)
    placed: dict[tuple[float, float], int] = {}  # a drawn point -> the index carrying its label
    for i in sorted(np.flatnonzero(far), key=lambda i: -abs(z[i])):
        spot = (round(float(shown[i].real), 6), round(float(shown[i].imag), 6))
        if spot in placed:
            j = placed[spot]
            labels[j] = labels[j].removesuffix(" (off scale)") + f", {value(z[i])} (off scale)"
        else:
            placed[spot] = i
            labels[i] = f"{value(z[i])} (off scale)"
    rec.log(f"multipliers/{source}", rr.Points2D(np.c_[shown.real, shown.imag], colors=[_color(source)],
                                                 radii=radius, labels=labels if np.any(far) else None),
            static=True)


def _log_sweep_figure(rec: rr.RecordingStream, result) -> None:
    """The sweep figure (figures/sweep.png) as PNG bytes, ``sweep_figure``: static, so
    it shows under any timeline."""
    import io

    from experiments import figures

    fig = figures.sweep_figure(result, ncol=4)  # wide: the panel is wider than tall
    if fig is None:
        return
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=figures.DPI, bbox_inches="tight")
    figures.plt.close(fig)
    rec.log("sweep_figure", rr.EncodedImage(contents=buf.getvalue(), media_type="image/png"), static=True)


def _analytic_walk(result) -> tuple[Walk, np.ndarray | None] | None:
    """The analytic walker and its feedforward torques (K, 2) [N m] (None when
    passive): the optimized gait, else the passive cycle, repeated over the replays'
    steps (6 without MuJoCo); None when there is neither."""
    cfg, params, opt, passive = result.config, result.params, result.optimization, result.passive
    slope = cfg.slope_rad
    n_steps = cfg.mujoco.steps if cfg.mujoco.modes else 6
    if opt is not None and opt.solution.success:
        return (_walk_of_stride if result.two_step else _walk_of_gait)(params, slope, opt.solution, n_steps)
    gait = passive.stride if result.two_step and passive is not None else (
        passive.gait if passive is not None else None)
    if gait is None:
        return None
    from walker import simulate

    return simulation_walk(params, slope, simulate(params, slope, gait.state, n_steps,
                                                   first_stance=gait.stance[0])), None


def _series_span(result, analytic: Walk | None) -> tuple[float, float]:
    """[s] the sim_time span of the angle, rate and torque series: the analytic walk's
    and the replays'."""
    ts = [np.asarray(w.t, float) for w in ([analytic] if analytic is not None else [])]
    ts += [np.asarray(res.t, float) for res in result.replays.values()]
    ts = [t for t in ts if len(t)]
    if not ts:
        return 0.0, 1.0
    return float(min(t[0] for t in ts)), float(max(t[-1] for t in ts))


def write_recording(result, path: Path) -> Path:
    """Log the run into ``path`` (an .rrd with the blueprint inside)."""
    cfg = result.config
    slope = cfg.slope_rad
    rec = rr.RecordingStream("spacetime_gait", recording_id=f"{cfg.name}-{cfg.config_hash()[:12]}")
    only_cascade = result.cascade is not None and result.passive is None and result.optimization is None
    only_map = _has_map(result) and result.passive is None and result.optimization is None
    analytic = _analytic_walk(result)
    bp = (cascade_blueprint() if only_cascade else map_blueprint() if only_map else
          blueprint(result, _series_span(result, analytic[0] if analytic else None)))
    rec.save(str(path), default_blueprint=bp)
    if result.cascade is not None:
        _log_cascade(rec, result.cascade)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("multipliers", rr.Transform3D(scale=(100.0, -100.0, 1.0)), static=True)
    rec.log("summary", rr.TextDocument(_summary(result), media_type=rr.MediaType.MARKDOWN), static=True)
    if result.two_step:
        rec.log("asymmetry", rr.TextDocument("\n".join(_asymmetry_table(result)), media_type=rr.MediaType.MARKDOWN),
                static=True)

    passive = result.passive
    two_step = result.two_step
    walks: list[Walk] = []
    if analytic is not None:
        w, u = analytic
        _log_walk(rec, "analytic", w)
        if two_step:
            _log_leg_series(rec, "analytic", w.t, w.x, w.stance_leg, u_ff=u)
        else:
            _log_state_series(rec, "analytic", w.t, w.x, u_ff=u)
        walks.append(w)

    for mode, res in result.replays.items():
        source = f"mujoco_{mode}"
        w = _mujoco_walk(res, slope)
        _log_walk(rec, source, w, radius=0.012)
        walks.append(w)
        u_ff, u_fb = getattr(res, "u_ff", None), getattr(res, "u_fb", None)
        if two_step:
            _log_leg_series(rec, source, res.t, res.x, res.stance_leg, u_ff=u_ff, u_fb=u_fb)
        else:
            _log_state_series(rec, source, res.t, res.x, u_ff=u_ff, u_fb=u_fb)
        if _perturbed(res):
            _log_decay(rec, source, res.decay(), np.concatenate([[res.t[0]], res.strike_times]))

    # Ground under the whole walk.
    if walks:
        xs = np.concatenate([w.feet[..., 0].ravel() for w in walks])
        c = np.cos(slope)
        lo, hi = (float(xs.min()) - 1.0) / c, (float(xs.max()) + 1.0) / c
    else:
        lo, hi = -1.0, 5.0
    ground = slope_line(slope, lo, hi)
    rec.log("world/ground", rr.LineStrips3D([_xyz(ground, y) for y in (-0.25, 0.0, 0.25)],
                                            colors=[(90, 90, 90)], radii=0.004), static=True)

    # Phase portraits, with axes framed to hold them all.
    curves = _phase_curves(result)
    for c in curves:
        _log_phase(rec, c)
    if curves:
        _log_phase_axes(rec, curves)

    # Multipliers on the complex plane (the transform scales 1 -> 100 px).
    th = np.linspace(0.0, 2.0 * np.pi, 181)
    rec.log("multipliers/unit_circle", rr.LineStrips2D([np.c_[np.cos(th), np.sin(th)]], colors=[(0, 0, 0)],
                                                       radii=0.004), static=True)
    rec.log("multipliers/axes", rr.LineStrips2D([[[-1.2, 0], [1.2, 0]], [[0, -1.2], [0, 1.2]]],
                                                colors=[(170, 170, 170)], radii=0.002), static=True)
    if passive is not None and passive.gait is not None:
        _log_multipliers(rec, "passive", passive.gait.multipliers, 0.035)
    if result.validation is not None and np.all(np.isfinite(result.validation.multipliers)):
        _log_multipliers(rec, "optimized", result.validation.multipliers, 0.025)

    # The paper's 100-step convergence on the step timeline.
    if passive is not None and passive.simulation is not None:
        post = np.rad2deg(passive.simulation.post_impact_states)
        steps = np.arange(len(post))
        # Also at each strike's time on sim_time, so that the view shows data under
        # the default timeline (a sequence-only series is blank there).
        sim = passive.simulation
        at = np.concatenate([[sim.t[0]], sim.strike_times])[: len(post)]
        for i, (name, what) in enumerate((("theta_s_deg", "θs+ [deg]"), ("theta_n_deg", "θn+ [deg]"),
                                          ("rate_s_deg_s", "θs+ [deg/s]"),
                                          ("rate_n_deg_s", "θn+ [deg/s]"))):
            _send_series(rec, f"convergence/{name}", steps[: len(at)], post[: len(at), i],
                         _color("passive_sim") if i < 2 else _color("optimized"), f"passive sim {what}",
                         timeline="step", sim_time=at)

    # Sweep metrics against the swept value.
    if result.sweep is not None:
        sw = result.sweep
        idx = np.arange(len(sw.values))
        milli = np.round(sw.values[:, 0] * 1000.0).astype(np.int64)
        names = sorted({k for m in sw.metrics for k, v in m.items()
                        if isinstance(v, (int, float)) and not isinstance(v, bool) and k not in sw.keys})
        for name in names:
            vals = np.array([m.get(name) if isinstance(m.get(name), (int, float)) else np.nan for m in sw.metrics],
                            float)
            keep = np.isfinite(vals)
            if not np.any(keep):
                continue
            rec.send_columns(f"sweep/{name}",
                             indexes=[rr.TimeColumn("sweep_index", sequence=idx[keep]),
                                      rr.TimeColumn("sweep_value_x1000", sequence=milli[keep])],
                             columns=rr.Scalars.columns(scalars=vals[keep]))

    if getattr(result, "basins", None):
        _log_basins(rec, result)
    if _has_map(result):
        _log_map(rec, result)
    if result.sweep is not None:
        _log_sweep_figure(rec, result)

    # Every numeric metric, under the same names as metrics.json.
    for name, v in result.metrics.items():
        if isinstance(v, (bool, int, float)):
            rec.log(f"metrics/{name}", rr.Scalars(float(v)), static=True)
        elif isinstance(v, str):
            rec.log(f"metrics/{name}", rr.TextDocument(v), static=True)
    rec.flush()
    return path
