"""Ego dynamics: a kinematic bicycle model driven by the normalised action (steer, accel).

The action a = (a_steer, a_accel) in [-1, 1]^2 maps to a front-wheel angle
delta = a_steer * max_steer and a longitudinal acceleration a_accel * max_accel
(a_accel >= 0) or a_accel * max_brake (a_accel < 0).  State at the vehicle centre
(x, y, heading psi, speed v); with slip angle beta = atan(l_r / L * tan delta):

    x'   = v cos(psi + beta)
    y'   = v sin(psi + beta)
    psi' = v / l_r * sin(beta)
    v'   = accel,  v clamped to [0, max_speed]

integrated with one explicit Euler step of dt (speed first, i.e. semi-implicit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class VehicleModel:
    """Ego vehicle parameters (a mid-size sedan)."""

    length: float = 4.5
    """Body length (m); must match the 'ego' vType."""
    width: float = 1.8
    """Body width (m); must match the 'ego' vType."""
    wheelbase: float = 2.7
    """Axle distance L (m)."""
    rear_to_cg: float = 1.35
    """Rear axle to centre distance l_r (m); the model state is at the body centre."""
    max_steer: float = 0.5
    """Front-wheel angle at |a_steer| = 1 (rad, about 29 deg)."""
    max_accel: float = 2.5
    """Acceleration at a_accel = +1 (m/s^2)."""
    max_brake: float = 5.0
    """Deceleration at a_accel = -1 (m/s^2)."""
    max_speed: float = 10.0
    """Speed cap (m/s)."""

    def __post_init__(self) -> None:
        for name in ("length", "width", "wheelbase", "rear_to_cg", "max_steer", "max_accel", "max_brake", "max_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"VehicleModel.{name} must be > 0, got {getattr(self, name)}")
        if self.rear_to_cg >= self.wheelbase:
            raise ValueError("VehicleModel.rear_to_cg must be smaller than wheelbase")

    def steer_angle(self, a_steer: float) -> float:
        """Front-wheel angle (rad) for a normalised steer command."""
        return a_steer * self.max_steer

    def acceleration(self, a_accel: float) -> float:
        """Longitudinal acceleration (m/s^2) for a normalised accel command."""
        return a_accel * (self.max_accel if a_accel >= 0.0 else self.max_brake)

    def accel_command(self, accel: float) -> float:
        """Inverse of :meth:`acceleration`, clipped to [-1, 1]."""
        cmd = accel / self.max_accel if accel >= 0.0 else accel / self.max_brake
        return min(max(cmd, -1.0), 1.0)


def bicycle_step(
    x: float, y: float, psi: float, v: float, delta: float, accel: float, dt: float, model: VehicleModel
) -> tuple[float, float, float, float]:
    """One step of the kinematic bicycle model; returns the new (x, y, psi, v)."""
    v_new = min(max(v + accel * dt, 0.0), model.max_speed)
    beta = math.atan(model.rear_to_cg / model.wheelbase * math.tan(delta))
    x_new = x + v_new * math.cos(psi + beta) * dt
    y_new = y + v_new * math.sin(psi + beta) * dt
    psi_new = psi + v_new / model.rear_to_cg * math.sin(beta) * dt
    psi_new = (psi_new + math.pi) % (2.0 * math.pi) - math.pi
    return x_new, y_new, psi_new, v_new
