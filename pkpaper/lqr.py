"""Classical LQR baselines and the evaluation helper (paper §V-A, "Comparisons with LQR").

:class:`LQRPolicy` is the controller a control engineer would design from a partial model at
fixed parameter values: linearise at the set point, discretise, and take the gain from
python-control's :func:`control.dlqr`; actions are clipped to the environment's box (or squashed
by tanh, as a PK actor applies its prior).
"""

from __future__ import annotations

from collections.abc import Callable

import control
import gymnasium as gym
import numpy as np
import pandas as pd
import torch

from pkpaper.pk import PKController


class LQRPolicy:
    """u = sat((−K(x − x_d) + u_d) / action_scale) with K from :func:`control.dlqr`.

    Args:
        controller: a :class:`PKController` whose model holds the parameter values to design with
            (it supplies the model, Q, R, set point, τ, observation map and action scale).
        low, high: the environment's action bounds.
        saturation: ``"clip"`` (default: the classical LQR, actions clipped to the box) or
            ``"tanh"``: c + h·tanh((u − c)/h) with c, h the box's centre and half-width, the
            squashing through which the PK actors apply their prior (slope 1 at the centre; with
            δu = 0 a PK actor acts exactly so, up to K from :mod:`pkpaper.dlqr` instead of
            python-control). The two differ once |u − c| nears h: tanh gives 0.76 h where clip gives h.
    """

    def __init__(self, controller: PKController, low, high, saturation: str = "clip"):
        if saturation not in ("clip", "tanh"):
            raise ValueError(f"saturation must be 'clip' or 'tanh', got {saturation!r}")
        with torch.no_grad():
            A, B = controller.linear_model()
        Q, R = controller.Q.numpy(), controller.R.numpy()
        # one design per linearisation point (a gain-scheduled tracking controller has several)
        gains = [control.dlqr(a, b, Q, R)[0] for a, b in zip(A.reshape(-1, *A.shape[-2:]).numpy(),
                                                             B.reshape(-1, *B.shape[-2:]).numpy())]
        self.K = np.stack(gains).reshape(*A.shape[:-2], *gains[0].shape)
        self.controller = controller
        self.low, self.high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        self.saturation = saturation

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            u = self.controller.apply(torch.as_tensor(obs, dtype=torch.float64), torch.as_tensor(self.K)).numpy()
        if self.saturation == "tanh":
            centre, half = (self.high + self.low) / 2, (self.high - self.low) / 2
            return (centre + half * np.tanh((u - centre) / half)).astype(np.float32)
        return np.clip(u, self.low, self.high).astype(np.float32)


def evaluate(policy: Callable[[np.ndarray], np.ndarray], env_id: str, episodes: int, seed: int = 0,
             env_kwargs: dict | None = None, reset_options: dict | None = None) -> pd.DataFrame:
    """Run `policy` for `episodes` episodes, reset with seeds seed, seed + 1, …

    Returns one row per episode: ``episode``, ``seed``, ``return``, ``length`` and, where the
    environment reports them, ``rail_hits`` (steps against the rail) and ``fell`` (ever fell).
    """
    env = gym.make(env_id, **(env_kwargs or {}))
    rows = []
    try:
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode, options=reset_options)
            total, length, rail_hits, fell, done = 0.0, 0, 0, False, False
            while not done:
                obs, reward, terminated, truncated, info = env.step(policy(obs))
                total += float(reward)
                length += 1
                rail_hits += int(info.get("rail_hit", False))
                fell |= bool(info.get("fallen", False))
                done = terminated or truncated
            row = {"episode": episode, "seed": seed + episode, "return": total, "length": length}
            if "rail_hit" in info:
                row.update(rail_hits=rail_hits, fell=fell)
            rows.append(row)
    finally:
        env.close()
    return pd.DataFrame(rows)


def closed_loop_radius(design: PKController, plant: PKController) -> float:
    """The spectral radius of A − B K: the discrete closed loop (paper eq. 13) of `plant`'s linearisation at its
    set point under the gain K that `design` computes (:meth:`~pkpaper.pk.PKController.gain`, e.g. a PK actor's
    prior at its ψ), with `plant` the same task's controller at the true ψ. Below 1, the gain stabilises the true
    set point to first order; at or above 1 it does not, however well it stabilises its own model."""
    with torch.no_grad():
        K = design.gain()
        A, B = plant.linear_model()
    if A.dim() != 2:
        raise ValueError("closed_loop_radius takes a regulator (one set point), not a reference trajectory")
    return float(np.abs(np.linalg.eigvals((A - B @ K).numpy())).max())
