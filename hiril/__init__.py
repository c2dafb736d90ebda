"""HiRIL: human-in-the-loop risk-aware imitation-enhanced reinforcement learning on SUMO.

Paper: Zhou et al., "Human-in-the-loop reinforcement learning with risk-aware
intervention and imitation" (equation numbers in comments refer to it).
"""

__version__ = "0.1.0"
