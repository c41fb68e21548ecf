"""The SGANVO network (paper Section II): generators, critics and their configuration."""

from sganvo_ros.model.config import PRESETS, SGANVOConfig
from sganvo_ros.model.critic import Critic, SGANVOCritics
from sganvo_ros.model.sganvo import (
    GENERATOR_PARTS,
    SGANVO,
    GeneratedFrame,
    SGANVOState,
    StepOutput,
)

__all__ = [
    "GENERATOR_PARTS",
    "PRESETS",
    "SGANVO",
    "Critic",
    "GeneratedFrame",
    "SGANVOConfig",
    "SGANVOCritics",
    "SGANVOState",
    "StepOutput",
]
