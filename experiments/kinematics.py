"""Walker positions for drawing: hip and both feet along a multi-step walk.

The slope frame of walker.model (s along the slope in the walking direction, n
along its normal, stance foot at the origin) is rotated into a world frame with Z
up: a downhill slope (gamma > 0) descends in +X. Positions come from the model's
``points`` Function; nothing here integrates dynamics.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from walker.model import NumericFunction, model
from walker.params import LEGS, AsymmetricWalkerParams, WalkerParams


@cache
def points() -> NumericFunction:
    """walker.model's ``points``: (q (2,), p) -> hip, stance mass, swing mass, swing
    foot, each (2,) (s, n) in the slope frame from the stance foot [m]."""
    return NumericFunction(model().points)


@dataclass(frozen=True)
class Walk:
    """Positions along a walk in the world frame (X forward, Z up) [m].

    t: (K,) [s]; hip: (K, 2) (X, Z); feet: (K, 2, 2) per physical leg (X, Z);
    stance_leg: (K,) physical leg in stance; x: (K, 4) states (stance/swing roles).
    """

    t: np.ndarray
    hip: np.ndarray
    feet: np.ndarray
    stance_leg: np.ndarray
    x: np.ndarray

    def leg_angles(self) -> np.ndarray:
        """(K, 2) angle of physical legs 0 and 1 from the slope normal [rad]."""
        own = self.stance_leg == 0
        return np.stack([np.where(own, self.x[:, 0], self.x[:, 1]), np.where(own, self.x[:, 1], self.x[:, 0])], 1)

    def leg_rates(self) -> np.ndarray:
        """(K, 2) rates of physical legs 0 and 1 [rad/s]."""
        own = self.stance_leg == 0
        return np.stack([np.where(own, self.x[:, 2], self.x[:, 3]), np.where(own, self.x[:, 3], self.x[:, 2])], 1)


def to_world(slope: float, s: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(…, 2) world (X, Z) from slope-frame coordinates (s, n) [m]."""
    c, sn = np.cos(slope), np.sin(slope)
    return np.stack([s * c + n * sn, -s * sn + n * c], axis=-1)


def slope_line(slope: float, s_min: float, s_max: float) -> np.ndarray:
    """(2, 2) world end points of the ground line between slope coordinates s_min and s_max."""
    return to_world(slope, np.array([s_min, s_max]), np.zeros(2))


def walk(params: WalkerParams | AsymmetricWalkerParams, slope: float, t: np.ndarray, x: np.ndarray,
         step_index: np.ndarray, stance_leg: np.ndarray) -> Walk:
    """Positions for samples (t (K,), x (K, 4)) of consecutive steps; the stance
    foot advances by the swing foot's position at each step change. With
    AsymmetricWalkerParams, stance_leg 0 is the left leg and 1 the right one (as in
    walker.simulate), and each sample uses its stance leg's parameter vector."""
    if isinstance(params, AsymmetricWalkerParams):
        vectors = [params.vector(slope, side) for side in LEGS]
    else:
        vectors = [params.vector(slope)] * 2
    pts = points()
    K = len(t)
    hip = np.zeros((K, 2))
    feet = np.zeros((K, 2, 2))
    foot_s = 0.0  # stance foot position along the slope [m]
    last_step = int(step_index[0]) if K else 0
    prev_swing = 0.0
    for k in range(K):
        if step_index[k] != last_step:
            foot_s += prev_swing
            last_step = int(step_index[k])
        h, _, _, f = pts(x[k, :2], vectors[int(stance_leg[k])])
        prev_swing = float(f[0])
        leg = int(stance_leg[k])
        hip[k] = (foot_s + h[0], h[1])
        feet[k, leg] = (foot_s, 0.0)
        feet[k, 1 - leg] = (foot_s + f[0], f[1])
    world_hip = to_world(slope, hip[:, 0], hip[:, 1])
    world_feet = to_world(slope, feet[..., 0], feet[..., 1])
    return Walk(t=np.asarray(t, float), hip=world_hip, feet=world_feet, stance_leg=np.asarray(stance_leg), x=x)


def simulation_walk(params: WalkerParams, slope: float, sim) -> Walk:
    """Walk of a walker.SimulationResult."""
    return walk(params, slope, sim.t, sim.x, sim.step_index, sim.stance_leg)


MAX_STEP_SAMPLES = 400  # samples per step: 200 Hz up to a 2 s step, then fewer


def _samples_per_step(T: float, rate_hz: float) -> int:
    return min(max(int(np.ceil(T * rate_hz)), 8), MAX_STEP_SAMPLES)


def periodic_samples(sol, n_steps: int, rate_hz: float = 200.0) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                          np.ndarray]:
    """(t, x, u, step_index) of a one-step gait (anything with .step_period and
    .sample(t) -> (x, u), or a one-step walker.spacetime.GaitSolution, whose
    .sample(k, t) takes the step k = 0) repeated n_steps times, sampled at rate_hz;
    the last sample of each step is the pre-impact state. A step has 8 to
    MAX_STEP_SAMPLES samples, so that a walker with a huge time scale (L = 1e6 m)
    costs no more."""
    T = float(sol.step_period)
    n = _samples_per_step(T, rate_hz)
    phase = np.linspace(0.0, T, n + 1)
    one_step = (lambda tau: sol.sample(0, tau)) if hasattr(sol, "step_periods") else sol.sample
    xs, us = zip(*(one_step(tau) for tau in phase))
    xs, us = np.array(xs), np.array(us)
    t = np.concatenate([k * T + phase for k in range(n_steps)])
    x = np.tile(xs, (n_steps, 1))
    u = np.tile(us, (n_steps, 1))
    step = np.repeat(np.arange(n_steps), n + 1)
    return t, x, u, step


def stride_samples(sol, n_strides: int, rate_hz: float = 200.0) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                        np.ndarray, np.ndarray]:
    """(t, x, u, step_index, stance_leg) of an n-step gait (a walker.replay.GaitReference,
    e.g. a walker.spacetime.GaitSolution: .step_periods (n,), .stance and
    .sample(k, t)) repeated n_strides times at rate_hz (8 to MAX_STEP_SAMPLES a step); stance_leg is 0 for the
    left leg and 1 for the right one (the label of the pattern step), x is in each step's stance/swing roles."""
    ts, xs, us, steps, legs = [], [], [], [], []
    offset = 0.0
    n_pattern = len(sol.step_periods)
    for j in range(n_strides):
        for k in range(n_pattern):
            T = float(sol.step_periods[k])
            n = _samples_per_step(T, rate_hz)
            phase = np.linspace(0.0, T, n + 1)
            x, u = zip(*(sol.sample(k, tau) for tau in phase))
            ts.append(offset + phase)
            xs.append(np.array(x))
            us.append(np.array(u))
            steps.append(np.full(n + 1, n_pattern * j + k))
            legs.append(np.full(n + 1, LEGS.index(sol.stance[k])))
            offset += T
    return np.concatenate(ts), np.concatenate(xs), np.concatenate(us), np.concatenate(steps), np.concatenate(legs)


def leg_angles(x: np.ndarray, stance_leg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, 2) angles and (K, 2) rates of physical legs 0 and 1 [rad, rad/s] from
    states in stance/swing roles."""
    w = Walk(t=np.zeros(len(x)), hip=np.zeros((len(x), 2)), feet=np.zeros((len(x), 2, 2)),
             stance_leg=np.asarray(stance_leg), x=np.asarray(x))
    return w.leg_angles(), w.leg_rates()
