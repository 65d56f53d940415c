"""Figures drawn from small hand-made inputs: impact jumps, sweep ticks, round-off."""

from __future__ import annotations

from types import SimpleNamespace as Ns

import numpy as np

from experiments import figures


def test_phase_cycle_draws_both_impact_jumps():
    """A closed two-step cycle of one leg (stance, then swing) has two impacts: the one
    between the samples and the one from the last sample back to the first."""
    t = np.linspace(0.0, 1.0, 40)
    ang = np.r_[np.linspace(15, -15, 20), np.linspace(-15, 15, 20)]
    rate = np.r_[np.full(20, -60.0), np.full(20, 90.0)] + 5 * np.sin(6 * t)  # jumps at the stance changes
    stance = np.r_[np.zeros(20, int), np.ones(20, int)]
    fig, ax = figures.plt.subplots()
    figures._plot_cycle(ax, ang, rate, stance, "C0", "cycle")
    dotted = [ln for ln in ax.lines if ln.get_linestyle() == ":"]
    figures.plt.close(fig)
    assert len(dotted) == 2
    ends = sorted(tuple(np.round(ln.get_xydata()[:, 0], 9)) for ln in dotted)
    assert ends == [(-15.0, -15.0), (15.0, 15.0)]  # each jump at a constant angle


def _sweep_result(torque_scale: float):
    x = np.linspace(1.0, 5.0, 5)
    metrics = [{"passive/theta_s_deg": 10 + v, "opt/theta_s_deg": 10 + v, "passive/step_period_s": 0.7 + 0.01 * v,
                "passive/speed_m_s": 0.5 + 0.1 * v, "passive/max_multiplier": 0.6,
                "passive/rate_s_deg_s": -50 - v, "passive/rate_n_deg_s": -30 + v,
                "opt/torque_rms_ankle": torque_scale * (1 + v), "opt/torque_rms_hip": torque_scale * (2 + v ** 2)}
               for v in x]
    return Ns(sweep=Ns(values=x[:, None], keys=["slope_deg"], metrics=metrics),
              config=Ns(sweep=Ns(grid=False)), metrics={})


def _torque_axis(fig):
    return next(ax for ax in fig.axes if ax.get_visible() and "torque" in ax.get_ylabel())


def test_sweep_figure_right_column_has_x_tick_labels():
    fig = figures.sweep_figure(_sweep_result(0.1))
    fig.canvas.draw()
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) % 2 == 1  # an odd panel count leaves the right column one short
    right = [ax for ax in visible if ax.get_position().x0 > 0.5]
    lowest = min(right, key=lambda ax: ax.get_position().y0)
    assert [t.get_text() for t in lowest.get_xticklabels() if t.get_visible() and t.get_text()]
    assert lowest.get_xlabel() == "slope [deg]"
    figures.plt.close(fig)


def test_sweep_torque_round_off_is_drawn_flat_and_a_real_trend_is_not():
    fig = figures.sweep_figure(_sweep_result(1e-11))
    ax = _torque_axis(fig)
    for line in ax.lines:
        assert np.ptp(line.get_ydata()) == 0.0
    lo, hi = ax.get_ylim()
    assert hi - lo >= figures.TORQUE_NOISE_FLOOR  # no axis magnifies round-off into a trend
    assert any("round-off" in t.get_text() for t in ax.texts)
    figures.plt.close(fig)
    fig = figures.sweep_figure(_sweep_result(0.1))
    ax = _torque_axis(fig)
    assert all(np.ptp(line.get_ydata()) > 0.1 for line in ax.lines)
    assert not ax.texts
    figures.plt.close(fig)
