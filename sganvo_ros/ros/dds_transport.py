"""Why big images go missing over DDS, and the one-line advice the node logs about it.

Fast DDS, Jazzy's default middleware, carries a sample through shared memory only when it
fits its segment (512 KiB by default), which a stereo pair's two images share while both are
in flight. A larger pair, such as 1241x376 colour (1.4 MB an image) or even gray (0.47 MB),
falls back to UDP fragments; with best-effort QoS most of them never arrive whole, and
vo_node sees left images without right ones. The fix belongs to the
transport, in every process: ``config/fastdds_large_images.xml`` (a 32 MiB segment), or
reliable QoS on both sides.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

SHM_SEGMENT_BYTES = 512 * 1024  # Fast DDS 2.x's default shared-memory segment
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
PROFILE_FILE = "config/fastdds_large_images.xml"


def large_image_advice(
    image_bytes: int, reliability: str, environ: Mapping[str, str] = os.environ
) -> str | None:
    """Return the warning for an image too big for the default transport, or None."""
    middleware = environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if 2 * image_bytes <= SHM_SEGMENT_BYTES or reliability != "best_effort":  # the pair fits
        return None
    if not middleware.startswith("rmw_fastrtps") or any(environ.get(v) for v in PROFILE_VARIABLES):
        return None
    return (
        f"stereo pairs of {image_bytes / 1e6:.1f} MB images with best-effort QoS over Fast DDS's "
        f"default {SHM_SEGMENT_BYTES // 1024} KiB shared memory are mostly lost: set "
        f"FASTRTPS_DEFAULT_PROFILES_FILE to sganvo_ros's {PROFILE_FILE} in every process "
        "(the camera's too), or qos_reliability: reliable"
    )
