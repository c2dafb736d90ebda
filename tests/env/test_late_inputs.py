"""DriveEnv.step(action, changes): inputs that arrive within a step drive the ego from their
arrival on (zero-order hold, piecewise bicycle integration); without changes, nothing moves."""

from __future__ import annotations

import numpy as np
import pytest

from hiril.env.kinematics import bicycle_step


def _pose(env):
    u = env.unwrapped
    return u._x, u._y, u._psi, u._v


def test_changes_integrate_piecewise_from_their_fraction(make_env) -> None:
    env = make_env("1")
    env.reset(seed=3)
    env.step(np.array([0.0, 0.5], np.float32))
    x, y, psi, v = _pose(env)
    u, dt = env.unwrapped, env.unwrapped.cfg.step_length
    a0, a1 = np.array([0.2, 1.0], np.float32), np.array([-0.4, -0.6], np.float32)
    _, _, _, _, info = env.step(a0, changes=[(0.3, a1)])
    m = u.model
    s0, c0, s1, c1 = (float(a) for a in (*a0, *a1))  # the float32 values the env reads
    want = bicycle_step(x, y, psi, v, m.steer_angle(s0), m.acceleration(c0), 0.3 * dt, m)
    want = bicycle_step(*want, m.steer_angle(s1), m.acceleration(c1), 0.7 * dt, m)
    np.testing.assert_allclose(_pose(env), want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(info["applied_action"], 0.3 * a0 + 0.7 * a1, atol=1e-6)
    assert u._steer_cmd == pytest.approx(-0.4)  # the step ends on the last input (reward's steering change)


def test_no_changes_is_the_plain_step(make_env) -> None:
    env = make_env("0")
    env.reset(seed=5)
    x, y, psi, v = _pose(env)
    u = env.unwrapped
    _, _, _, _, info = env.step(np.array([0.1, 0.3], np.float32), changes=[])
    m = u.model
    want = bicycle_step(x, y, psi, v, m.steer_angle(float(np.float32(0.1))), m.acceleration(float(np.float32(0.3))),
                        u.cfg.step_length, m)
    np.testing.assert_allclose(_pose(env), want, rtol=0, atol=1e-12)
    assert "applied_action" not in info


@pytest.mark.parametrize("changes, match", [
    ([(0.0, [0.0, 0.0])], "increasing fractions"),
    ([(0.6, [0.0, 0.0]), (0.4, [0.0, 0.0])], "increasing fractions"),
    ([(1.0, [0.0, 0.0])], "increasing fractions"),
    ([(0.5, [float("nan"), 0.0])], "NaN"),
    ([(0.5, [0.0])], "shape"),
])
def test_bad_changes_say_what_to_fix(make_env, changes, match) -> None:
    env = make_env("1")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(np.zeros(2, np.float32), changes=changes)
