"""Reward of paper §6.1: dense lane-keeping / lateral-stability and progress terms, a goal
bonus, and collision / departure penalties.  Each term is reported in
``info["reward_terms"]`` and the reward is exactly their sum:

    r_t = progress + lane_keeping + lateral_stability + goal + collision + off_road

    progress          = w_progress * (s_t - s_{t-1})                       (m along the route)
    lane_keeping      = -dt * (w_lane * (e_lat / (w_l / 2))^2 + w_heading * e_psi^2)
    lateral_stability = -w_steer_rate * (a_steer,t - a_steer,t-1)^2
    goal              = +goal_bonus        on the step the goal line is crossed (no failure)
    collision         = -collision_penalty on a collision
    off_road          = -off_road_penalty  when the ego's centre leaves the road

with e_lat the offset from the current lane's centre, w_l the lane width and e_psi
the heading error to the road tangent (rad).  With the defaults a clean 100 m run
returns about 40 + 20 - (a few) ~ 55-60; a crash half-way about 20 - 30 = -10.
"""

from __future__ import annotations

from dataclasses import dataclass

TERMS = ("progress", "lane_keeping", "lateral_stability", "goal", "collision", "off_road")
"""Keys of info["reward_terms"], always all present."""


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward terms (see the module docstring for the formula)."""

    w_progress: float = 0.4
    """Reward per metre of progress along the route."""
    w_lane: float = 1.0
    """Weight of the squared normalised lane-centre offset, per second."""
    w_heading: float = 2.0
    """Weight of the squared heading error (rad^2), per second."""
    w_steer_rate: float = 0.5
    """Weight of the squared change of the normalised steering command, per step."""
    goal_bonus: float = 20.0
    """Terminal bonus for reaching the goal line."""
    collision_penalty: float = 30.0
    """Terminal penalty for a collision (positive number; the term is its negative)."""
    off_road_penalty: float = 30.0
    """Terminal penalty for leaving the road (positive number; the term is its negative)."""

    def __post_init__(self) -> None:
        for name in ("w_progress", "w_lane", "w_heading", "w_steer_rate", "goal_bonus",
                     "collision_penalty", "off_road_penalty"):
            value = getattr(self, name)
            if not (value >= 0.0):
                raise ValueError(f"RewardConfig.{name} must be >= 0 (penalties are given as positive numbers), "
                                 f"got {value}")


def reward_terms(
    cfg: RewardConfig,
    progress_m: float,
    lane_offset_m: float,
    lane_width_m: float,
    heading_error: float,
    steer_change: float,
    dt: float,
    goal: bool,
    collision: bool,
    off_road: bool,
) -> dict[str, float]:
    """The per-term reward of one step (module docstring); the reward is the sum of the values."""
    e_lat = lane_offset_m / (0.5 * lane_width_m)
    return {
        "progress": cfg.w_progress * progress_m,
        "lane_keeping": -dt * (cfg.w_lane * e_lat * e_lat + cfg.w_heading * heading_error * heading_error),
        "lateral_stability": -cfg.w_steer_rate * steer_change * steer_change,
        "goal": cfg.goal_bonus if (goal and not (collision or off_road)) else 0.0,
        "collision": -cfg.collision_penalty if collision else 0.0,
        "off_road": -cfg.off_road_penalty if off_road else 0.0,
    }
