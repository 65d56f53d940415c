# %% [markdown]
# # Walking uphill, replayed in MuJoCo
#
# On a 2° uphill slope there is no passive gait: the walker has to put in the energy
# that each foot strike takes. The optimizer finds the step and its ankle and hip
# torques together, minimizing effort per step length (paper eq. 14, Fig. 3). The
# gait is then checked twice, independently of the optimizer:
#
# 1. by forward integration in the analytic model (`validate`), and
# 2. in MuJoCo, an engine with real foot contacts, with the optimized torques alone
#    (open loop) and with tracking feedback (feedforward torques plus PD on the
#    reference trajectory).

# %%
import math

import numpy as np

from walker import GaitOptions, ReplayOptions, WalkerParams, optimize_gait, replay, validate

walker = WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0, hip_mass=10.0, gravity=9.81)
slope = math.radians(-2.0)  # gamma < 0 is uphill

# %% [markdown]
# ## The optimized uphill step
#
# Hermite-Simpson collocation with 40 intervals, from the paper's small seed (±1°,
# ∓3°/s). A passive seed does not exist uphill.

# %%
options = GaitOptions(transcription="hermite_simpson", intervals=40, objective="effort_per_length", seed="paper_small")
gait = optimize_gait(walker, slope, options)
if not gait.success:
    raise SystemExit(f"uphill gait: {gait.status}: {gait.reason}")
rms_ankle, rms_hip = gait.torque_rms[0]
print(f"optimized: {gait.status} in {gait.iterations} iterations, {gait.solve_time:.2f} s")
print(f"  step {gait.step_lengths[0]:.3f} m in {gait.step_periods[0]:.3f} s, eq. 14 objective {gait.objective:.4f}")
print(f"  torque RMS: ankle {rms_ankle:.2f} N m, hip {rms_hip:.2f} N m")

# %% [markdown]
# ## Forward integration in the analytic model
#
# The optimized initial state and torques, integrated with CVODES: the strike must
# come at the planned step period, and the state must match the optimizer's nodes.
# The multipliers of this open-loop step map tell whether the torques alone, replayed
# as a function of the time since the strike, give a stable walk.

# %%
check = validate(gait)
if not check.ok:
    raise SystemExit(f"forward integration rejects the gait: {check.reason}")
print(f"validate: strike {check.step_period_errors[0] * 1e3:+.3f} ms from the planned period, "
      f"state error {check.state_errors[0]:.1e}")
print(f"  open-loop max |multiplier| {check.max_multiplier:.2f}: {'stable' if check.stable else 'unstable'}")

# %% [markdown]
# ## MuJoCo: open loop and tracking
#
# With an open-loop max |multiplier| above 1, the feedforward torques alone cannot keep
# the walker on the gait in MuJoCo: small differences between the engines (the
# contact, the integrator) grow every step until it falls. How many steps it lasts is
# chaotic (a 1e-15 change in the torques moves it), so it is printed, not checked.
# Tracking feedback (PD gains scaled with the walker) holds the gait.

# %%
n_steps = 30
open_loop = replay(walker, slope, "open_loop", reference=gait, options=ReplayOptions(n_steps=n_steps))
tracking = replay(walker, slope, "tracking", reference=gait, options=ReplayOptions(n_steps=n_steps))
for walk in (open_loop, tracking):
    m = walk.metrics()
    prefix = f"mujoco/{walk.mode}/"
    end = "" if walk.status == "completed" else f" ({walk.reason})"
    print(f"{walk.mode:>9}: {walk.status} after {walk.steps_completed} steps{end}")
    print(f"           step period {m[prefix + 'step_period_s']:.4f} s, "
          f"RMS angle error {m[prefix + 'rms_error_deg']:.4f} deg")
fb = tracking.metrics()["mujoco/tracking/feedback_torque_fraction"]
print(f"tracking feedback torque: {100 * fb:.1f}% of the feedforward torque (RMS)")
if tracking.status != "completed":
    raise SystemExit(f"tracking replay did not walk {n_steps} steps: {tracking.reason}")

# %% [markdown]
# The MuJoCo walk against the optimized gait: the period of every tracked step, and
# the hip's progress along the slope.

# %%
periods = np.diff(tracking.strike_times)
worst = np.max(np.abs(periods - gait.step_periods[0]))
print(f"tracked step periods {periods.min():.4f}-{periods.max():.4f} s, optimized {gait.step_periods[0]:.4f} s "
      f"(worst difference {worst * 1e3:.2f} ms)")
print(f"hip travelled {tracking.hip_pos[-1, 0] - tracking.hip_pos[0, 0]:.2f} m up the slope in {tracking.t[-1]:.1f} s")
