"""HiRIL: human-in-the-loop risk-aware imitation-enhanced reinforcement learning on SUMO.

Paper: Zhou et al., "Human-in-the-loop reinforcement learning with risk-aware
intervention and imitation" (equation numbers in comments refer to it).
"""

__version__ = "0.1.0"

# Registers the gymnasium ids hiril/Drive-S0-v0 .. S5 and hiril/Drive-v0 (cheap: gymnasium +
# numpy only; libsumo is imported when the first env is constructed).
from hiril.env.registration import register_envs as _register_envs

_register_envs()
