"""The BIQN critic keeps learning in S0 training: its last hidden layer does not die and Z, DU
differ between states. With the former kl_weight 1e-2 the output layer's weights went to the
prior and the last hidden ReLUs died within ~4,000 steps (Z the same for every state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hiril.train.loop import TrainConfig, Trainer


def _last_hidden(critic, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    h = torch.cat([critic.encoder(obs), act], dim=-1)
    for layer in critic.fc[:-1]:
        h = torch.relu(layer(h))
    return h  # [B, hidden[-1]], before the merge with the tau embedding


@pytest.mark.slow
def test_biqn_critic_stays_alive_and_state_dependent_in_s0_training(tmp_path: Path) -> None:
    cfg = TrainConfig(algo="hiril", seed=0, episodes=40, max_steps=3000, eval_every=0, threads=1, progress=False,
                      run_dir=tmp_path / "r")
    assert cfg.agent_config().biqn.kl_weight == pytest.approx(1 / 38_400)
    tr = Trainer(cfg)
    try:
        while tr.total_steps < 3000:
            tr.run_episode()
        critic = tr.agent.critic
        idx = np.random.default_rng(0).integers(0, len(tr.replay), 256)
        obs = torch.from_numpy(tr.replay._data["obs"][idx])
        act = torch.from_numpy(tr.replay._data["action"][idx])
        with torch.no_grad():
            active = (_last_hidden(critic, obs, act) > 0).float().mean().item()
            taus = critic.sample_taus(256, 8, None)
            z = critic(obs, act, taus, 8, None)  # [B, M, N]; taus and weight draws shared by the batch
        assert active > 0.15, f"only {active:.3f} of the last hidden layer's activations are non-zero"
        q = z.mean(dim=(1, 2))
        assert q.std() > 0.05 * q.abs().mean(), "Z(s, a) is (nearly) the same for every state"
        du = tr.agent.risk(obs[:32].numpy(), act[:32].numpy())  # the gate's path: one draw for the batch
        assert du.std() > 0.05 * du.mean(), "DU(s, a) is (nearly) the same for every state"
    finally:
        tr.close()
