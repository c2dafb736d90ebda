"""--obs-noise: the agent trains on noisy observations of the given std; the operator and
the periodic evaluation see the clean ones; a bad value is refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hiril.train import TrainConfig, Trainer


def _replay_obs(tmp_path: Path, name: str, noise: float) -> tuple[np.ndarray, Trainer]:
    cfg = TrainConfig(algo="hiril", seed=1, episodes=1, max_steps=40, learning_starts=10**6, obs_noise=noise,
                      eval_every=0, eval_episodes=1, threads=1, progress=False, run_dir=tmp_path / name)
    tr = Trainer(cfg)
    tr._run_episode()
    return tr.replay._data["obs"][: len(tr.replay)].copy(), tr


def test_obs_noise_perturbs_what_the_agent_sees_by_the_given_std(tmp_path: Path) -> None:
    clean, tr = _replay_obs(tmp_path, "clean", 0.0)
    clean_eval = tr.periodic_eval()
    tr.close()
    noisy, tr = _replay_obs(tmp_path, "noisy", 0.1)
    try:
        # The same reset seed gives the same first state: the stored s_0 differs by the noise only.
        d = noisy[0] - clean[0]
        inside = np.abs(clean[0]) < 4.5  # away from the clip at +-5
        assert 0.07 < d[inside].std() < 0.13 and abs(d[inside].mean()) < 0.05
        # No update ran, so both agents have the seed's initial weights: on clean observations their
        # greedy validation episodes are the same.
        row = tr.periodic_eval()
        assert {k: v for k, v in row.items()} == {k: v for k, v in clean_eval.items()}
    finally:
        tr.close()


def test_negative_obs_noise_is_refused() -> None:
    with pytest.raises(ValueError, match="obs_noise must be >= 0"):
        TrainConfig(obs_noise=-0.1)
