"""A four-wheeled Mecanum robot following y = 0.8 sin x with wheel slip (paper §V-B).

The paper trains in simulation and deploys on a real robot on a foam mat. We have no robot: the
"real" side is the ``"real"`` configuration of this same simulator — larger gain errors, a slower
and delayed low-level loop, more slip, drift and sensor noise, all unseen in training.

Plant (richer than the controller's unicycle model, so that the sim-to-real gap is real):

* Body: 45° Mecanum kinematics, wheel radius r, k = half wheelbase + half track. The commanded
  (v, ω) go through the inverse kinematics (lateral command 0) to wheel set-points.
* Low-level loops, per wheel: gain error g_i, transport delay d, first-order lag τ, acceleration
  and speed saturation (solved in closed form within each control step: ramp at the acceleration
  limit, then exponential approach).
* Contact: longitudinal slip s_i(t) = s_i + A sin(2π t / T_s + φ_i) (a slowly varying part in
  ``"real"``); yaw slip ω_eff = ω/χ; crab drift v_y += c·v_x; centripetal side-slip v_y −= κ·v_x·ω.
* Sensing: motion-capture noise on (x, y, θ); optional latency in control steps.
* Integration: classical RK4 with h = 0.01 s, ten steps per 0.1 s control step. The body
  velocities do not depend on the pose, so the RK4 stages of all ten steps are evaluated at once.

Parameters, drawn per episode (uniform within ±spread around the centre; wheel-wise where marked):

==============================  ==========  ============  ===========  =============
parameter                       ideal       sim            real         unit
==============================  ==========  ============  ===========  =============
wheel gain g_i (per wheel)      1           0.98 ± 0.03    0.92 ± 0.08  –
lag τ                           0           0.05 ± 0.01    0.12 ± 0.02  s
transport delay d               0           0              0.05         s
wheel acceleration limit        ∞           4.0            2.0          m/s² (at rim)
wheel speed limit               ∞           1.0            1.0          m/s (at rim)
slip s_i (per wheel)            0           0.05 ± 0.02    0.15 ± 0.05  –
slowly varying slip A, T_s      0           0              0.05, 8      –, s
yaw slip χ                      1           1.15 ± 0.05    1.4 ± 0.1    –
crab drift c (random sign)      0           0.01           0.04         –
centripetal side-slip κ         0           0.02           0.08         s
position noise σ                0           0.001          0.003        m
heading noise σ                 0           0.2            0.5          degree
==============================  ==========  ============  ===========  =============

Task: the robot's controller state is (x, y, θ, v, ω) — measured pose and its own commanded
speeds. Every 0.1 s the action a ∈ [−1, 1]² sets the increments δv = 0.05 a₁ m/s and
δω = 0.25 a₂ rad/s (v clipped to ±0.6 m/s, ω to ±1.5 rad/s). Errors at the robot's current x:
e_y = y − 0.8 sin x, e_θ = wrap(θ − atan(0.8 cos x)), e_v = v − 0.35; cost
c = e_y² + e_θ² + w_v e_v² with w_v = 1, reward −c. Episodes last 200 steps (about one period of the
path). Evaluation starts at (0, +1) ("upper") or (0, −1) ("lower") with heading and speeds zero;
training starts have x ∈ U(0, 0.5), y ∈ U(−1.2, 1.2), θ ∈ U(±0.3). The episode terminates when the
robot leaves the 8 × 6 m arena (x ∈ [−1, 7], y ∈ [−3, 3]) or |e_y| > 1.5; since r ≤ 0, termination
then costs the current step's cost for every remaining step (``termination_penalty=False``
removes that, and ending early pays — the behaviour the paper saw from SAC).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

AMPLITUDE, SPEED = 0.8, 0.35
"""The path y = AMPLITUDE · sin x and the desired speed along it (m/s)."""
CONTROL_PERIOD, RK4_STEP = 0.1, 0.01
DV_MAX, DW_MAX = 0.05, 0.25
"""Largest δv (m/s) and δω (rad/s) per control step."""
V_MAX, W_MAX = 0.6, 1.5
WHEEL_RADIUS, HALF_BASE_PLUS_TRACK = 0.05, 0.20
EPISODE_STEPS = 200
SPEED_WEIGHT = 1.0
ARENA_X, ARENA_Y, MAX_TRACKING_ERROR = (-1.0, 7.0), (-3.0, 3.0), 1.5
STARTS = {"upper": (0.0, 1.0), "lower": (0.0, -1.0)}

# Mecanum inverse kinematics (wheels FL, FR, RL, RR): wheel rim speed = IK @ (v_x, v_y, ω).
_IK = np.array([[1, -1, -HALF_BASE_PLUS_TRACK], [1, 1, HALF_BASE_PLUS_TRACK],
                [1, 1, -HALF_BASE_PLUS_TRACK], [1, -1, HALF_BASE_PLUS_TRACK]])
_FK = np.linalg.pinv(_IK)  # (3, 4): the standard r/4 forward kinematics, in rim speeds


def wrap(angle):
    """Angle wrapped to [−π, π), for numpy arrays and torch tensors alike."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def reference(x):
    """Reference state (y_d, θ_d, v_d, ω_d) at abscissa x, numpy or torch (one formula for the
    simulator's cost and the controller's set point): y_d = 0.8 sin x, θ_d = atan(0.8 cos x),
    v_d = 0.35, ω_d = dθ_d/dt along the path at speed v_d."""
    xp = torch if isinstance(x, torch.Tensor) else np
    slope = AMPLITUDE * xp.cos(x)
    heading = xp.arctan(slope)
    curvature_rate = -AMPLITUDE * xp.sin(x) / (1 + slope**2)  # dθ_d/dx
    return AMPLITUDE * xp.sin(x), heading, SPEED + 0 * x, curvature_rate * SPEED * xp.cos(heading)


def tracking_errors(x, y, theta, v):
    """(e_y, e_θ, e_v) measured at the robot's current x."""
    y_d, theta_d, v_d, _ = reference(x)
    return y - y_d, wrap(theta - theta_d), v - v_d


@dataclass(frozen=True)
class PlantConfig:
    """Centres and spreads of the plant parameters (the table in the module docstring)."""

    gain: tuple[float, float] = (1.0, 0.0)
    lag: tuple[float, float] = (0.0, 0.0)
    delay: float = 0.0
    accel_limit: float = math.inf
    speed_limit: float = math.inf
    slip: tuple[float, float] = (0.0, 0.0)
    slip_wave: tuple[float, float] = (0.0, 8.0)
    yaw_slip: tuple[float, float] = (1.0, 0.0)
    crab_drift: float = 0.0
    side_slip: float = 0.0
    position_noise: float = 0.0
    heading_noise_deg: float = 0.0


CONFIGS = {
    "ideal": PlantConfig(),
    "sim": PlantConfig(gain=(0.98, 0.03), lag=(0.05, 0.01), accel_limit=4.0, speed_limit=1.0, slip=(0.05, 0.02),
                       yaw_slip=(1.15, 0.05), crab_drift=0.01, side_slip=0.02, position_noise=0.001,
                       heading_noise_deg=0.2),
    "real": PlantConfig(gain=(0.92, 0.08), lag=(0.12, 0.02), delay=0.05, accel_limit=2.0, speed_limit=1.0,
                        slip=(0.15, 0.05), slip_wave=(0.05, 8.0), yaw_slip=(1.4, 0.1), crab_drift=0.04,
                        side_slip=0.08, position_noise=0.003, heading_noise_deg=0.5),
}


def _lag_response(w0, target, t, lag: float, accel: float):
    """Wheel rim speed at times t ≥ 0 after the set-point steps from w0's value to `target`: a
    first-order lag (time constant `lag`) whose acceleration is limited to `accel` ramps at the
    limit until the gap is accel·lag, then approaches exponentially. Broadcasts over wheels and times."""
    gap = target - w0
    if lag == 0.0 and math.isinf(accel):
        return np.broadcast_to(target, np.broadcast(t, target).shape).copy()
    if math.isinf(accel):
        return target - gap * np.exp(-t / lag)
    direction, size = np.sign(gap), np.abs(gap)
    remaining = np.minimum(size, accel * lag)  # the gap left when the ramp ends
    ramp_time = (size - remaining) / accel
    ramp = w0 + direction * accel * np.minimum(t, ramp_time)
    if lag == 0.0:
        return ramp
    tail = target - direction * remaining * np.exp(-np.maximum(t - ramp_time, 0.0) / lag)
    return np.where(t <= ramp_time, ramp, tail)


class MecanumTrackEnv(gym.Env):
    """Path tracking with a slipping Mecanum robot; see the module docstring for the plant and task.

    Args:
        config: ``"ideal"``, ``"sim"`` (training) or ``"real"`` (zero-shot evaluation), or a
            :class:`PlantConfig`.
        termination_penalty: charge the remaining steps' cost on termination (default True).
        latency_steps: the observation lags the plant by this many control steps.

    ``reset(options={"start": "upper" | "lower"})`` starts at (0, ±1) with heading and speeds
    zero. ``info`` holds the tracking errors, the step cost and the true pose.
    """

    metadata = {"render_modes": []}

    def __init__(self, config: str | PlantConfig = "sim", termination_penalty: bool = True, latency_steps: int = 0):
        if isinstance(config, str):
            if config not in CONFIGS:
                raise ValueError(f"unknown Mecanum configuration {config!r}; choose from {', '.join(CONFIGS)}")
            config = CONFIGS[config]
        self.config = config
        self.termination_penalty = termination_penalty
        self.latency_steps = int(latency_steps)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        high = np.array([8.0, 4.0, math.pi, V_MAX, W_MAX], dtype=np.float32)
        self.observation_space = spaces.Box(np.array([-2.0, -4.0, -math.pi, -V_MAX, -W_MAX], dtype=np.float32), high)
        steps = round(CONTROL_PERIOD / RK4_STEP)
        self._times = np.arange(2 * steps + 1) * (RK4_STEP / 2)  # RK4 nodes and midpoints of one control step

    # -- episode -----------------------------------------------------------------------------
    def _draw(self, centre_spread, size=None):
        centre, spread = centre_spread
        return centre + spread * self.np_random.uniform(-1, 1, size)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        c = self.config
        self.gain = self._draw(c.gain, 4)
        self.lag = float(max(self._draw(c.lag), 0.0))
        self.slip = self._draw(c.slip, 4)
        self.slip_phase = self.np_random.uniform(0, 2 * math.pi, 4)
        self.yaw_slip = float(self._draw(c.yaw_slip))
        self.crab = c.crab_drift * self.np_random.choice([-1.0, 1.0])
        start = (options or {}).get("start")
        if start is None:
            x, y, theta = self.np_random.uniform(0, 0.5), self.np_random.uniform(-1.2, 1.2), self.np_random.uniform(-0.3, 0.3)
        elif start in STARTS:
            (x, y), theta = STARTS[start], 0.0
        else:
            raise ValueError(f"unknown start {start!r}; choose from {', '.join(STARTS)}")
        self.pose = np.array([x, y, theta], dtype=np.float64)
        self.command = np.zeros(2)  # (v, ω), the controller's integrator state
        self.wheels = np.zeros(4)  # rim speeds
        self.setpoint = np.zeros(4)  # the set-point the wheels currently follow (after the delay)
        self.time, self.steps = 0.0, 0
        self._history = [self._observe()] * (self.latency_steps + 1)
        return self._history[0].copy(), self._info(0.0)

    def _observe(self) -> np.ndarray:
        c = self.config
        noise = self.np_random.standard_normal(3) * [c.position_noise, c.position_noise, math.radians(c.heading_noise_deg)]
        x, y, theta = self.pose + noise
        return np.array([x, y, wrap(theta), *self.command], dtype=np.float32)

    def _info(self, cost: float) -> dict:
        e_y, e_theta, e_v = tracking_errors(self.pose[0], self.pose[1], self.pose[2], self.command[0])
        return {"e_y": float(e_y), "e_theta": float(e_theta), "e_v": float(e_v), "cost": cost, "pose": self.pose.copy()}

    # -- dynamics ----------------------------------------------------------------------------
    def _wheel_speeds(self, target: np.ndarray) -> np.ndarray:
        """Rim speeds (len(times), 4) over the control step for the new set-point `target`."""
        c, t = self.config, self._times[:, None]
        target = np.clip(target, -c.speed_limit, c.speed_limit)
        if c.delay <= 0:
            speeds = _lag_response(self.wheels, target, t, self.lag, c.accel_limit)
        else:
            before = _lag_response(self.wheels, self.setpoint, np.minimum(t, c.delay), self.lag, c.accel_limit)
            at_delay = _lag_response(self.wheels, self.setpoint, np.array([[c.delay]]), self.lag, c.accel_limit)[0]
            after = _lag_response(at_delay, target, np.maximum(t - c.delay, 0.0), self.lag, c.accel_limit)
            speeds = np.where(t < c.delay, before, after)
        self.setpoint = target
        return speeds

    def _body_velocity(self, rims: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        amplitude, period = self.config.slip_wave
        slip = self.slip + amplitude * np.sin(2 * math.pi * (self.time + self._times[:, None]) / period + self.slip_phase)
        v_x, v_y, omega = ((rims * (1 - slip)) @ _FK.T).T
        omega = omega / self.yaw_slip
        v_y = v_y + self.crab * v_x - self.config.side_slip * v_x * omega
        return v_x, v_y, omega

    def _integrate(self, v_x, v_y, omega) -> None:
        """Ten RK4 steps of (ẋ, ẏ, θ̇) = (R(θ)(v_x, v_y), ω), all stages at once."""
        h = RK4_STEP
        node, mid, end = slice(0, -1, 2), slice(1, None, 2), slice(2, None, 2)
        theta0 = self.pose[2] + np.concatenate([[0.0], np.cumsum(h / 6 * (omega[node] + 4 * omega[mid] + omega[end]))])
        theta_n = theta0[:-1]
        stages = [(node, theta_n), (mid, theta_n + h / 2 * omega[node]), (mid, theta_n + h / 2 * omega[mid]),
                  (end, theta_n + h * omega[mid])]
        dx = dy = 0.0
        for weight, (at, theta) in zip((1, 2, 2, 1), stages):
            cos, sin = np.cos(theta), np.sin(theta)
            dx = dx + weight * (v_x[at] * cos - v_y[at] * sin)
            dy = dy + weight * (v_x[at] * sin + v_y[at] * cos)
        self.pose = np.array([self.pose[0] + h / 6 * dx.sum(), self.pose[1] + h / 6 * dy.sum(), theta0[-1]])

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,) or not np.isfinite(action).all():
            raise ValueError(f"MecanumTrack-v0 expects a finite action of shape (2,), got {action!r}")
        a = np.clip(action, -1.0, 1.0)
        self.command = np.clip(self.command + [DV_MAX * a[0], DW_MAX * a[1]], [-V_MAX, -W_MAX], [V_MAX, W_MAX])
        target = self.gain * (_IK @ np.array([self.command[0], 0.0, self.command[1]]))
        rims = self._wheel_speeds(target)
        self._integrate(*self._body_velocity(rims))
        self.wheels = rims[-1]
        self.time += CONTROL_PERIOD
        self.steps += 1
        info = self._info(0.0)
        cost = info["e_y"] ** 2 + info["e_theta"] ** 2 + SPEED_WEIGHT * info["e_v"] ** 2
        x, y = self.pose[:2]
        terminated = bool(not (ARENA_X[0] <= x <= ARENA_X[1] and ARENA_Y[0] <= y <= ARENA_Y[1])
                          or abs(info["e_y"]) > MAX_TRACKING_ERROR)
        penalty = cost * max(EPISODE_STEPS - self.steps, 0) if terminated and self.termination_penalty else 0.0
        info.update(cost=cost, penalty=penalty)
        self._history = self._history[1:] + [self._observe()]
        return self._history[0].copy(), -(cost + penalty), terminated, False, info
