"""A unicycle robot (the paper's Clearpath Jackal, skid-steered, moves like one) with actuation noise."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

JACKAL_HALF_WIDTH_M = 0.215  # the Jackal is 0.43 m wide
JACKAL_MAX_SPEED_M_S = 2.0  # Clearpath's figure: a faster command is no robot's


@dataclass(frozen=True)
class State:
    x: float
    y: float
    yaw: float  # counter-clockwise from +x; a positive w_z turns left


def step(state: State, v_x: float, w_z: float, dt: float, rng: np.random.Generator, speed_noise: float,
         turn_noise: float) -> State:
    """Integrate the commands over `dt` (exact arc of a unicycle), with multiplicative speed noise and additive
    turn-rate noise standing in for wheel slip on uneven ground."""
    v = v_x * (1.0 + speed_noise * rng.standard_normal())
    w = w_z + turn_noise * rng.standard_normal()
    if abs(w) < 1e-9:
        return State(state.x + v * dt * math.cos(state.yaw), state.y + v * dt * math.sin(state.yaw), state.yaw)
    yaw = state.yaw + w * dt
    radius = v / w
    return State(state.x + radius * (math.sin(yaw) - math.sin(state.yaw)),
                 state.y - radius * (math.cos(yaw) - math.cos(state.yaw)), yaw)
