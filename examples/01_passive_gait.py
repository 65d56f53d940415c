# %% [markdown]
# # The passive gait and its stability
#
# A compass-gait walker on a shallow downhill slope walks with no motor at all: each
# step, the slope gives back the energy that the foot strike takes. This example
# finds that periodic gait (the *limit cycle*: a fixed point of the step-to-step
# map), reads its stability from the Floquet multipliers, checks the energy balance
# of one step, and watches a perturbation die out in a forward simulation.
#
# The walker is the paper's reference: leg mass over hip mass μ = 0.5, leg mass at
# β = 0.5 of the leg from the hip, L = 1 m, M_H = 10 kg, on a 3° downhill slope.
# Inside `walker` everything is SI and radians; degrees appear only in the prints.

# %%
import math

import numpy as np

from walker import NoLimitCycleError, WalkerParams, find_limit_cycle, simulate

# Why walker.model: the energy Functions are not exported from `walker` (the one
# CasADi model, written once; see walker/model.py).
from walker.model import model

walker = WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0, hip_mass=10.0, gravity=9.81)
slope = math.radians(3.0)  # gamma > 0 is downhill

# %% [markdown]
# ## The long-period gait
#
# `find_limit_cycle` searches from the linearized dynamics (no hand-picked guess)
# and returns the long-period gait, the stable one the paper studies. Its state is
# the post-impact state (θ_S, θ_N, θ̇_S, θ̇_N) at the start of a step.

# %%
cycle = find_limit_cycle(walker, slope)
th_s, th_n, rate_s, rate_n = cycle.state
print(f"step period {cycle.step_period:.4f} s (the paper's 'stride period')")
print(f"step length {cycle.step_length:.4f} m = 2 L sin(theta_S+) (paper eq. 15), speed {cycle.speed:.3f} m/s")
print(f"post-impact state: theta_S {math.degrees(th_s):+.2f} deg, theta_N {math.degrees(th_n):+.2f} deg, "
      f"rates {math.degrees(rate_s):+.1f} / {math.degrees(rate_n):+.1f} deg/s")

# %% [markdown]
# ## Stability: the multipliers
#
# The multipliers are the eigenvalues of the Jacobian of the step-to-step map at the
# fixed point. A deviation from the cycle is multiplied by about the largest of them
# at every step, so the gait is stable when every |λ| < 1. One multiplier is the
# structural zero of the post-impact section (the state after a strike has one
# constraint: both feet on the ground).

# %%
for k, lam in enumerate(cycle.multipliers):
    print(f"  lambda_{k} = {lam.real:+.4f} {lam.imag:+.4f}j   |lambda| = {abs(lam):.4f}")
print(f"max |multiplier| {cycle.max_multiplier:.4f}: {'stable' if cycle.stable else 'unstable'}")
if not cycle.stable:
    raise SystemExit("the long-period gait at 3 deg should be stable")

# %% [markdown]
# A passive compass gait usually has a second period-one cycle, the short-period
# gait, which is unstable. For this walker its orbit is not a valid step: the swing
# foot emerges from the ground ahead of the stance foot before the strike (the strike
# rule of DESIGN.md), so `find_limit_cycle` says there is none, and names what it found.

# %%
try:
    short = find_limit_cycle(walker, slope, gait="short")
    print(f"short-period gait: step period {short.step_period:.4f} s, max |multiplier| {short.max_multiplier:.3f}")
except NoLimitCycleError as err:
    print(f"short-period gait: {err}")

# %% [markdown]
# ## Energy balance of one step
#
# During the swing, kinetic plus potential energy is conserved. At the strike the
# angular-momentum impact map takes kinetic energy away. On the cycle the loss must
# equal the potential energy released by one step down the slope,
# (M_H + 2 m_L) g d sin γ with d the step length. The three numbers below come from
# three different pieces of the model: the impact map, the swing-phase energy, and
# plain geometry.

# %%
m = model()
p = walker.vector(slope)
x_minus = cycle.pre_impact_states[0]  # just before the strike
x_plus = cycle.state  # just after it (legs swapped)
ke_loss = float(m.kinetic_energy(x_minus, p)) - float(m.kinetic_energy(x_plus, p))
# V is measured from the stance foot; the new stance foot is d further down the slope.
swing_gain = float(m.potential_energy(x_plus, p)) - float(m.potential_energy(x_minus, p))
released = walker.total_mass * walker.gravity * cycle.step_length * math.sin(slope)
print(f"kinetic energy lost at the strike        {ke_loss:.6f} J")
print(f"energy gained over the swing             {swing_gain:.6f} J")
print(f"(M_H + 2 m_L) g d sin(gamma)             {released:.6f} J")
print(f"fraction of kinetic energy lost per step {ke_loss / float(m.kinetic_energy(x_minus, p)):.3f}")
if not math.isclose(ke_loss, released, rel_tol=1e-6) or not math.isclose(swing_gain, released, rel_tol=1e-6):
    raise SystemExit("energy balance of the passive cycle does not close")

# %% [markdown]
# ## A perturbation dies out
#
# Start 1° off the cycle (stance angle, with the swing leg moved so that both feet
# stay on the slope) and simulate 20 steps. The deviation of each post-impact state
# from the fixed point first grows for two steps (the step map's Jacobian is far from
# normal, so |λ| < 1 bounds the decay over many steps, not the growth over one), then
# shrinks by about max |λ| per step.

# %%
x0 = cycle.state + np.array([math.radians(1.0), -math.radians(1.0), 0.0, 0.0])
walk = simulate(walker, slope, x0, n_steps=20)
if not walk.ok:
    raise SystemExit(f"the perturbed walk did not complete: {walk.status}: {walk.reason}")
deviation = np.max(np.abs(walk.post_impact_states - cycle.state), axis=1)
for k in (0, 1, 2, 5, 10, 20):
    print(f"  after {k:2d} steps: max |x - x*| = {deviation[k]:.2e}")
ratio = (deviation[20] / deviation[10]) ** (1 / 10)
print(f"observed decay per step (steps 10-20) {ratio:.3f}, max |multiplier| {cycle.max_multiplier:.3f}")
if not deviation[20] < 0.1 * deviation[0]:
    raise SystemExit("the perturbation did not decay on a stable cycle")
