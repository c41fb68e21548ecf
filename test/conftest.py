"""Test-wide settings: one torch thread, so parallel test processes do not fight for cores."""

import torch

torch.set_num_threads(1)
