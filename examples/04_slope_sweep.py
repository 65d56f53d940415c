# %% [markdown]
# # The passive gait along the slope, and the cost of walking up
#
# The paper's Fig. 2 trends: as the slope steepens, the passive walker takes longer
# and faster steps, and at some slope its period-one gait loses stability to a
# period-two gait (a multiplier passes through −1: period doubling). Below the
# level, where no passive gait exists, the optimized gait (eq. 14, effort per step
# length) says what walking costs.
#
# The figure is written to `examples/output/slope_sweep.png`, or to the directory
# given by `--output-dir DIR` or the environment variable `WALKER_EXAMPLES_OUTPUT`.

# %%
import argparse
import math
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display needed
import matplotlib.pyplot as plt
import numpy as np

from walker import GaitOptions, WalkerParams, continue_slope, optimize_gait, validate

parser = argparse.ArgumentParser(description="passive slope sweep and the eq. 14 cost uphill")
parser.add_argument("--output-dir", type=Path, default=None, help="where to write slope_sweep.png")
args, _ = parser.parse_known_args()  # known only: Jupyter passes its own arguments
here = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
output_dir = args.output_dir or Path(os.environ.get("WALKER_EXAMPLES_OUTPUT", here / "output"))

walker = WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0, hip_mass=10.0, gravity=9.81)

# %% [markdown]
# ## Passive gaits by slope continuation
#
# `continue_slope` solves the gait at each slope warm-started from its neighbour, and
# locates the period-doubling slope between the last flip-stable and the first
# flip-unstable point.

# %%
slopes = np.radians(np.linspace(0.25, 8.0, 32))
sweep = continue_slope(walker, slopes)
if not sweep.found.all():
    raise SystemExit(f"passive gait missing at {len(sweep.failures)} slopes: {sweep.failures[:3]}")
pd_deg = math.degrees(sweep.period_doubling_slope)
lo_deg, hi_deg = math.degrees(slopes[0]), math.degrees(slopes[-1])
print(f"passive gait found at all {len(slopes)} slopes, {lo_deg:.2f}-{hi_deg:.2f} deg")
for i in (0, 11, 31):
    print(f"  {math.degrees(slopes[i]):4.2f} deg: step {sweep.step_length[i]:.3f} m in {sweep.step_period[i]:.3f} s, "
          f"{sweep.speed[i]:.3f} m/s, max |multiplier| {sweep.max_multiplier[i]:.3f}")
print(f"period doubling at {pd_deg:.3f} deg: the period-one gait is unstable beyond it")
stable = sweep.max_multiplier < 1
if not (stable[0] and not stable[-1]):
    raise SystemExit("expected a stable gait at 0.25 deg and an unstable one at 8 deg")

# %% [markdown]
# ## The optimized gait from uphill to level
#
# Eq. 14 at slopes from 3° to 0.5° uphill, each solve warm-started from the previous
# one (`initial=`), starting from the paper's small seed; each gait is checked by
# forward integration. (On level ground eq. 14 alone runs to the degenerate
# shuffle at the least step length allowed, 0.01 L: give `GaitOptions(speed=...)`
# there, as `configs/level.yaml` does.) The paper's eq. 14 sums the torque samples,
# so its value grows with the number of intervals: compare at the same N.

# %%
opt_slopes = np.radians(np.linspace(-3.0, -0.5, 6))
options = GaitOptions(objective="effort_per_length", seed="paper_small", intervals=20)
costs, previous = [], None
for s in opt_slopes:
    sol = optimize_gait(walker, float(s), options, initial=previous)
    if not sol.success or not validate(sol).ok:
        raise SystemExit(f"eq. 14 gait at {math.degrees(s):.1f} deg: {sol.status}: {sol.reason}")
    costs.append(sol.objective)
    previous = sol
    print(f"  {math.degrees(s):+5.2f} deg: eq. 14 = {sol.objective:8.3f}, step {sol.step_lengths[0]:.3f} m "
          f"in {sol.step_periods[0]:.3f} s")
if not np.all(np.diff(costs) < 0):
    raise SystemExit("walking should get cheaper as the slope flattens")

# %% [markdown]
# ## The figure

# %%
deg = np.degrees(slopes)
fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=False, constrained_layout=True)
ax = axes[0, 0]
ax.plot(deg, sweep.step_period, "o-", ms=3)
ax.set(xlabel="slope [deg]", ylabel="step period [s]", title="passive: step period (paper: stride period)")
ax = axes[0, 1]
ax.plot(deg, sweep.step_length, "o-", ms=3, label="step length [m]")
ax.plot(deg, sweep.speed, "s-", ms=3, label="speed [m/s]")
ax.set(xlabel="slope [deg]", title="passive: step length and speed")
ax.legend(loc="upper left")
ax = axes[1, 0]
ax.plot(deg, sweep.max_multiplier, "o-", ms=3)
ax.axhline(1.0, color="k", lw=0.8, ls=":")
ax.axvline(pd_deg, color="tab:red", lw=1, ls="--", label=f"period doubling {pd_deg:.2f} deg")
ax.set(xlabel="slope [deg]", ylabel="max |multiplier|", title="passive: stability")
ax.legend(loc="upper left")
ax = axes[1, 1]
ax.plot(np.degrees(opt_slopes), costs, "o-", ms=4)
ax.set(xlabel="slope [deg] (< 0 uphill)", ylabel="eq. 14 objective", title="optimized: effort per step length (N = 20)")
for a in axes.flat:
    a.grid(alpha=0.3)

output_dir.mkdir(parents=True, exist_ok=True)
png = output_dir / "slope_sweep.png"
fig.savefig(png, dpi=100)
plt.close(fig)
print(f"figure: {png}")
