"""The episode metric definitions (paper §6.1, §6.4) shared by all training paths."""

from __future__ import annotations

import math

import pytest

from hiril.metrics import EpisodeRecorder, RollingSummary, summarize


def _episode(pattern: str, episode: int = 0, collision: bool = False):
    """pattern: one char per step, 'h' = human drove, 'r' = RL drove."""
    rec = EpisodeRecorder(episode)
    for i, c in enumerate(pattern):
        human = c == "h"
        onset = human and (i == 0 or pattern[i - 1] != "h")
        rec.step(reward=1.0, shaping=-5.0 if onset else 0.0, human=human,
                 info={"distance_travelled": float(i + 1), "collision": collision})
    return rec.finish()


def test_takeovers_count_onsets_not_steps():
    m = _episode("rrhhhrrhrh")
    assert m.takeovers == 3
    assert m.human_steps == 5
    assert m.step_intervention_rate == pytest.approx(0.5)
    assert m.intervened


def test_reward_excludes_onset_shaping():
    m = _episode("rrhhhrrhrh")
    assert m.reward == pytest.approx(10.0)
    assert m.shaped_reward == pytest.approx(10.0 - 3 * 5.0)


def test_distance_and_outcome_come_from_last_info():
    m = _episode("rrr", collision=True)
    assert m.distance_m == pytest.approx(3.0)
    assert m.collision and not m.success


def test_red_lights_run_on_a_city_route_are_kept_with_the_episode():
    rec = EpisodeRecorder(0)
    rec.step(reward=1.0, shaping=0.0, human=False, info={"red_lights_run": 0})
    rec.step(reward=1.0, shaping=0.0, human=False, info={"red_lights_run": 2, "success": True})
    m = rec.finish(seed=7)
    assert m.extra == {"red_lights_run": 2, "seed": 7} and m.success  # success does not look at the lights
    assert "red_lights_run" not in _episode("rr").extra  # a road scenario counts none


def test_summary_pools_steps_for_step_rate_and_counts_episodes_for_episode_rate():
    a = _episode("hhhh")          # 4 human of 4
    b = _episode("rrrrrrrrrrrr")  # 0 of 12
    s = summarize([a, b])
    assert s.episode_intervention_rate == pytest.approx(0.5)
    assert s.step_intervention_rate == pytest.approx(4 / 16)


def test_rolling_summary_forgets_old_episodes():
    roll = RollingSummary(window=2)
    roll.add(_episode("rr", collision=True))
    roll.add(_episode("rr"))
    s = roll.add(_episode("rr"))
    assert s.episodes == 2 and s.collision_rate == 0.0


def test_non_finite_reward_is_rejected_with_step_index():
    rec = EpisodeRecorder(0)
    with pytest.raises(ValueError, match="non-finite reward"):
        rec.step(math.nan, 0.0, False, {})
