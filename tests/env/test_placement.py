"""The ego's placement in SUMO (EnvConfig.ego_placement): "auto", the default, puts it by lane and
distance (moveTo) on single-edge routes and by pose (moveToXY) on city routes; stepped side by side
with moveToXY on S0-S5, moveTo changes no termination, collision, lane departure or ego feature on
any step, and the traffic's features by less than 1e-2 (SUMO's IDM reacting to the same lane and
front bumper to 1e-4 m)."""

from __future__ import annotations

import numpy as np
import pytest

from hiril.env import DriveEnv, EnvConfig
from hiril.env.observation import EGO_FEATURES
from hiril.operators.models import make_operator


def test_auto_is_moveto_on_one_edge_and_moveto_xy_on_a_city_route() -> None:
    assert EnvConfig().ego_placement == "auto"
    env = DriveEnv("s0")
    try:
        assert env.ego_placement == "moveTo"
    finally:
        env.close()
    pytest.importorskip("sumolib")
    env = DriveEnv("c3")
    try:
        assert env.ego_placement == "moveToXY"
    finally:
        env.close()
    with pytest.raises(ValueError, match="single-edge route.*'auto'"):
        DriveEnv("c3", config=EnvConfig(ego_placement="moveTo"))


@pytest.mark.parametrize("scenario", ["s0", "s1", "s2", "s3", "s4", "s5"])
def test_moveto_steps_as_moveto_xy_does(scenario: str) -> None:
    """The expert's actions plus noise (lane changes, swerves, some collisions), two episodes."""
    flags_seen = set()
    for episode in range(2):
        envs = [DriveEnv(scenario, config=EnvConfig(ego_placement=p, backend="traci" if i else "libsumo"))
                for i, p in enumerate(("moveToXY", "moveTo"))]
        try:
            op, noise = make_operator("expert"), np.random.default_rng(episode)
            (o_xy, _), (o_mt, _) = (e.reset(seed=100 + episode) for e in envs)
            np.testing.assert_array_equal(o_xy, o_mt)
            for t in range(1000):
                a = np.clip(op.act(envs[0].scene()) + noise.normal(0.0, 0.3, 2), -1, 1).astype(np.float32)
                (o_xy, r_xy, te_xy, tr_xy, i_xy), (o_mt, r_mt, te_mt, tr_mt, i_mt) = (e.step(a) for e in envs)
                where = f"{scenario} episode {episode} step {t}"
                assert (te_xy, tr_xy, i_xy["collision"], i_xy["off_road"], i_xy["success"]) == (
                    te_mt, tr_mt, i_mt["collision"], i_mt["off_road"], i_mt["success"]), where
                np.testing.assert_allclose(o_mt[:EGO_FEATURES], o_xy[:EGO_FEATURES], atol=1e-6, err_msg=where)
                np.testing.assert_allclose(o_mt, o_xy, atol=1e-2, err_msg=where)
                assert r_mt == pytest.approx(r_xy, abs=1e-3), where
                if te_xy or tr_xy:
                    flags_seen.add("collision" if i_xy["collision"] else "success" if i_xy["success"] else "other")
                    break
            else:
                pytest.fail(f"{scenario} episode {episode} did not end in 1000 steps")
        finally:
            for e in envs:
                e.close()
    assert flags_seen  # the episodes ended (how, the assertions above compare step by step)
