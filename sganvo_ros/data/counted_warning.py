"""A warning about something that may repeat every frame: counted, and logged only now and then.

A bag with one bad frame in a thousand should say so; a bag where every frame is bad should not
drown the training log. So the first occurrence is logged, then every ``every``-th, each time
with the running count.
"""

from __future__ import annotations

import logging


class CountedWarning:
    """Count occurrences of one kind of problem; log the 1st and every ``every``-th."""

    def __init__(self, logger: logging.Logger, every: int = 100) -> None:
        if every < 1:
            raise ValueError(f"every must be >= 1, got {every}")
        self.logger = logger
        self.every = every
        self.count = 0

    def __call__(self, message: str) -> None:
        """Count one occurrence of ``message`` and log it if its turn has come."""
        self.count += 1
        if self.count == 1 or self.count % self.every == 0:
            self.logger.warning("%s (%d so far)", message, self.count)
