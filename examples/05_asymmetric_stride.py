# %% [markdown]
# # An asymmetric stride: a leg-length discrepancy
#
# With one leg shorter than the other, the step on the left leg differs from the step
# on the right one, so the gait repeats after a *stride* of two steps, not after
# one step. Every entry point takes `steps=2` for that; the machinery is the same as
# for one step (each step a phase, linked by the impact map, the last linked back to
# the first).
#
# Naming, as in gait analysis: the *left step* is the step on which the left leg
# swings and strikes (the right leg stands). Symmetry index SI = 2 (L − R) / (L + R).

# %%
import math

from walker import (
    AsymmetricWalkerParams,
    GaitOptions,
    LegParams,
    NoLimitCycleError,
    ReplayOptions,
    find_gait,
    optimize_gait,
    replay,
    validate,
)


def walker_with_right_leg(length: float) -> AsymmetricWalkerParams:
    """The reference walker (mu = beta = 0.5, M_H = 10 kg), left leg 1 m, right leg ``length`` [m]."""
    return AsymmetricWalkerParams(
        left=LegParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0),
        right=LegParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=length),
        hip_mass=10.0,
        gravity=9.81,
    )


# %% [markdown]
# ## The passive stride downhill, and where it is lost
#
# `find_gait(..., steps=2)` follows the stride from the mean walker (both legs the
# mean) along a homotopy in the legs. At 3° downhill a 1% shorter right leg still
# has a passive stride, with a quick step onto the short leg and a slow one over the
# long leg, but it is unstable: at 3° the stride is flip-unstable from about 0.1%
# discrepancy on (README, "Asymmetric walkers"). At 3% the passive stride no longer
# exists (it is lost in a fold near 1.4%), and the error says how far along the
# homotopy it got.

# %%
downhill = math.radians(3.0)
mild = walker_with_right_leg(0.99)
stride = find_gait(mild, downhill, steps=2)


def swing_step(gait, side: str) -> int:
    """Index of the step on which leg ``side`` swings (the other leg stands)."""
    return gait.stance.index("right" if side == "left" else "left")


def symmetry_index(left: float, right: float) -> float:
    return 2.0 * (left - right) / (left + right)


length = {side: float(stride.step_lengths[swing_step(stride, side)]) for side in ("left", "right")}
period = {side: float(stride.step_periods[swing_step(stride, side)]) for side in ("left", "right")}
print(f"passive stride, 1% shorter right leg, 3 deg: left step {length['left']:.4f} m in {period['left']:.4f} s, "
      f"right step {length['right']:.4f} m in {period['right']:.4f} s")
print(f"  SI: step length {symmetry_index(length['left'], length['right']):+.4f}, "
      f"step period {symmetry_index(period['left'], period['right']):+.4f}; "
      f"max |multiplier| of the stride map {stride.max_multiplier:.3f} ({'stable' if stride.stable else 'unstable'})")
try:
    find_gait(walker_with_right_leg(0.97), downhill, steps=2)
    raise SystemExit("a passive stride at 3% was not expected (it is lost near 1.4% at 3 deg)")
except NoLimitCycleError as err:
    print(f"3% shorter right leg: {err}")

# %% [markdown]
# ## A powered stride on level ground
#
# On level ground the walker needs torques. The optimizer finds both steps and their
# torques together: eq. 14 (effort per stride length) from the paper's small seed,
# at a target mean speed of 0.7 m/s (as `configs/leg_length_discrepancy.yaml`).

# %%
lld = walker_with_right_leg(0.97)
print(f"leg-length discrepancy {100 * lld.leg_length_discrepancy:.2f}% of the mean leg")
options = GaitOptions(objective="effort_per_length", seed="paper_small", speed=0.7)
gait = optimize_gait(lld, 0.0, options, steps=2)
if not gait.success:
    raise SystemExit(f"level stride: {gait.status}: {gait.reason}")
check = validate(gait)
if not check.ok:
    raise SystemExit(f"level stride rejected by forward integration: {check.reason}")
a = gait.asymmetry()
print(f"optimized stride: {gait.stride_length:.3f} m in {gait.stride_period:.3f} s ({gait.speed:.3f} m/s), "
      f"eq. 14 = {gait.objective:.3f}")
for side in ("left", "right"):
    print(f"  {side:>5} step: {a[f'step_length_{side}_m']:.3f} m in {a[f'step_period_{side}_s']:.3f} s; "
          f"{side} ankle RMS {a[f'torque_rms_ankle_{side}_Nm']:.2f} N m, hip on the {side} leg "
          f"{a[f'torque_rms_hip_{side}_Nm']:.2f} N m")
print(f"  SI: step length {a['step_length_symmetry_index']:+.3f}, step period {a['step_period_symmetry_index']:+.3f}")
print(f"  open-loop max |multiplier| of the stride map {check.max_multiplier:.1f} "
      f"({'stable' if check.stable else 'unstable'} without feedback)")
if not math.isclose(gait.speed, 0.7, rel_tol=1e-6):
    raise SystemExit(f"the stride misses its target speed: {gait.speed} m/s")

# %% [markdown]
# ## The stride in MuJoCo, with tracking
#
# MuJoCo's walker has the same two legs (leg_0 is the left leg); the replay starts on
# step 0's stance leg, and the pattern alternates from there. The feedforward-only
# stride is violently unstable, so only the tracking replay is run here.

# %%
walk = replay(lld, 0.0, "tracking", reference=gait, options=ReplayOptions(n_steps=20))
m = walk.metrics()
print(f"MuJoCo tracking: {walk.status} after {walk.steps_completed} steps, RMS angle error "
      f"{m['mujoco/tracking/rms_error_deg']:.4f} deg")
print(f"  step periods: left {m['mujoco/tracking/step_period_left_s']:.3f} s, "
      f"right {m['mujoco/tracking/step_period_right_s']:.3f} s")
if walk.status != "completed":
    raise SystemExit(f"tracking replay of the stride: {walk.reason}")
