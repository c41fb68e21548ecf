"""The synthetic camera's sensor: a slowly drifting exposure, a little noise, 8-bit output.

``pixel_samples`` averages that many rays along each side of a pixel, as a real pixel
integrates the light over its area (:meth:`~sganvo_ros.data.synth_world.SynthWorld.render`).

``exposure_step`` adds sudden gain changes on top of the drift, as when a car drives into
and out of a tunnel: every ``exposure_step_period_s`` the gain steps through 1, 1 + step,
1, 1 - step and again. Both cameras of a frame share its exposure (a stereo rig triggers
them together); the noise is drawn per image from the seed and the frame number, so a drive
is the same every run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sganvo_ros.data.synth_world import check_pixel_samples
from sganvo_ros.plain_dict import from_plain_dict, to_plain_dict


@dataclass(frozen=True)
class SensorModel:
    """The sensor's settings; ``pixel_samples`` must be odd (1: the centre ray alone).

    The default of one ray is what every shipped drive and figure was rendered with.
    """

    noise_sigma: float = 0.003
    exposure_variation: float = 0.04
    exposure_step: float = 0.0  # relative, e.g. 0.3 for the +-30 % of a tunnel exit
    exposure_step_period_s: float = 5.0
    pixel_samples: int = 1

    def __post_init__(self) -> None:
        check_pixel_samples(self.pixel_samples)

    def to_dict(self) -> dict[str, Any]:
        return to_plain_dict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SensorModel:
        return from_plain_dict(cls, values)

    def exposures(self, times: np.ndarray, seed: int) -> np.ndarray:
        """Return the gain per frame: 1 +- ``exposure_variation``, periods of 5 to 30 s.

        With an ``exposure_step``, that drift is multiplied by the stepped gain.
        """
        rng = np.random.default_rng([seed, 3])
        drift = np.zeros_like(times, dtype=np.float64)
        for _ in range(3):
            period = rng.uniform(5.0, 30.0)
            drift += np.sin(2 * np.pi * times / period + rng.uniform(0, 2 * np.pi))
        gains = 1.0 + self.exposure_variation * drift / 3.0
        if self.exposure_step:
            phase = (np.asarray(times) // self.exposure_step_period_s).astype(int) % 4
            levels = np.array([1.0, 1.0 + self.exposure_step, 1.0, 1.0 - self.exposure_step])
            gains = gains * levels[phase]
        return gains

    def capture(
        self, radiance: np.ndarray, gain: float, seed: int, frame: int, camera: int
    ) -> np.ndarray:
        """Turn linear radiance into an 8-bit RGB image."""
        rng = np.random.default_rng([seed, 4, frame, camera])
        signal = radiance * gain
        if self.noise_sigma > 0:
            signal = signal + rng.normal(0.0, self.noise_sigma, radiance.shape)
        return np.clip(np.round(signal * 255.0), 0, 255).astype(np.uint8)
