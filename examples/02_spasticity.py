# %% [markdown]
# # A spasticity study: a swing-rate limit and the gait that compensates
#
# Hamstring spasticity resists fast knee and hip extension; the paper models it as a
# limit on the swing leg's angular rate. Here the swing leg of the walker may not
# rotate faster than 50°/s on a 3° downhill slope. The passive gait swings at up to
# about 116°/s, so it is no longer allowed: the optimizer finds the trajectory and the
# ankle and hip torques together (the space-time formulation) that walk within the
# limit with the least effort (paper eq. 13), and we compare that gait with the
# unconstrained one.

# %%
import math

import numpy as np

from walker import GaitOptions, WalkerParams, optimize_gait, validate

walker = WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0, hip_mass=10.0, gravity=9.81)
slope = math.radians(3.0)
limit = math.radians(50.0)  # rad/s: GaitOptions refuses 50 (it would read it as 50 rad/s)


def require(sol, what: str) -> None:
    """Stop with a non-zero exit when a solve or its forward check failed."""
    if not sol.success:
        raise SystemExit(f"{what}: {sol.status}: {sol.reason}")
    check = validate(sol)
    if not check.ok:
        raise SystemExit(f"{what}: rejected by forward integration: {check.reason}")


def max_swing_rate(sol) -> float:
    """Largest |theta_dot_N| over the nodes and midpoints of every step [rad/s]."""
    return float(max(np.abs(sol.x[..., 3]).max(), np.abs(sol.x_mid[..., 3]).max(initial=0.0)))


# %% [markdown]
# ## The unconstrained gait
#
# Without a limit, the least-effort gait on a downhill slope is the passive gait
# itself: its effort is zero to round-off. The `passive` seed starts the solve there.

# %%
free = optimize_gait(walker, slope, GaitOptions(objective="effort", seed="passive"))
require(free, "unconstrained gait")
print(f"unconstrained: effort {free.objective:.2e}, step {free.step_lengths[0]:.3f} m in "
      f"{free.step_periods[0]:.3f} s, peak swing rate {math.degrees(max_swing_rate(free)):.1f} deg/s")

# %% [markdown]
# ## The spastic gait
#
# The default `strategy="auto"` does not stop at the first local solution: with a
# pathologic limit it also tightens the limit step by step from the unconstrained gait
# (continuation) and tries the other seeds, and keeps the forward-checked success with
# the least objective. `strategy` says which route won.

# %%
spastic = optimize_gait(walker, slope, GaitOptions(objective="effort", seed="passive", swing_rate_limit=limit))
require(spastic, "spastic gait")
print(f"spastic (<= 50 deg/s): effort {spastic.objective:.3f} (eq. 13, normalized torque^2 summed)")
print(f"  found by: {spastic.strategy}")
print(f"  step {spastic.step_lengths[0]:.3f} m in {spastic.step_periods[0]:.3f} s "
      f"(unconstrained {free.step_lengths[0]:.3f} m in {free.step_periods[0]:.3f} s)")
print(f"  peak swing rate {math.degrees(max_swing_rate(spastic)):.2f} deg/s; the limit is active: "
      f"{spastic.active['swing_rate']}")
rms_ankle, rms_hip = spastic.torque_rms[0]
print(f"  torque RMS: ankle {rms_ankle:.2f} N m, hip {rms_hip:.2f} N m")
if max_swing_rate(spastic) > limit * (1 + 1e-6):
    raise SystemExit("the spastic gait breaks its swing-rate limit")
if not spastic.objective > free.objective:
    raise SystemExit("a binding limit must cost effort")

# %% [markdown]
# ## Is it stable without feedback?
#
# `validate` forward-integrates the optimized step with its torques as a function of
# time since the strike, and gives the multipliers of that open-loop step map. The
# compensating gait pays for the limit in stability as well as in effort.

# %%
check = validate(spastic)
print(f"open-loop max |multiplier|: spastic {check.max_multiplier:.2f}, "
      f"unconstrained {validate(free).max_multiplier:.2f}")

# %% [markdown]
# ## How effort grows as the limit tightens
#
# A small continuation, from a loose limit to a tight one: each is a single IPOPT
# solve (`strategy="single"`) warm-started from the previous gait (`initial=`), about
# 0.15 s each.

# %%
previous = free
print(" limit [deg/s]   effort   step length [m]   step period [s]")
for limit_deg in (80.0, 65.0, 50.0, 40.0):
    step_options = GaitOptions(objective="effort", swing_rate_limit=math.radians(limit_deg), strategy="single")
    sol = optimize_gait(walker, slope, step_options, initial=previous)
    require(sol, f"limit {limit_deg} deg/s")
    print(f"   {limit_deg:6.1f}      {sol.objective:8.3f}      {sol.step_lengths[0]:.3f}            "
          f"{sol.step_periods[0]:.3f}")
    previous = sol
