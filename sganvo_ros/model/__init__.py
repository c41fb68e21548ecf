"""The SGANVO network (paper Section II): generators, critics and their configuration."""

from sganvo_ros.model.config import PRESETS, SGANVOConfig
from sganvo_ros.model.critic import Critic, SGANVOCritics
from sganvo_ros.model.sganvo import SGANVO, SGANVOState, StepOutput

__all__ = [
    "PRESETS",
    "SGANVO",
    "Critic",
    "SGANVOConfig",
    "SGANVOCritics",
    "SGANVOState",
    "StepOutput",
]
