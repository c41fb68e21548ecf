"""``python -m sganvo_ros.train``: the same program as ``sganvo-train``, for ``torchrun -m``."""

import sys

from sganvo_ros.train.cli import main

sys.exit(main())
