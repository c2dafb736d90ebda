"""Networks: Bayesian layers, IQN embedding, trunks, BIQN critic, actor, TD3 twin-Q, losses."""

from hiril.nets.actor import Actor
from hiril.nets.bayes import BayesLinear
from hiril.nets.critic import BIQNConfig, BIQNCritic
from hiril.nets.embedding import CosineEmbedding
from hiril.nets.losses import biqn_critic_loss, hiril_actor_loss, quantile_huber_loss
from hiril.nets.twin_q import TwinQ

__all__ = [
    "Actor",
    "BIQNConfig",
    "BIQNCritic",
    "BayesLinear",
    "CosineEmbedding",
    "TwinQ",
    "biqn_critic_loss",
    "hiril_actor_loss",
    "quantile_huber_loss",
]
