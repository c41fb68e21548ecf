"""The node's advice on big images over Fast DDS: given exactly when frames would be lost."""

import pytest

from sganvo_ros.ros.dds_transport import SHM_SEGMENT_BYTES, large_image_advice

FULL_SIZE_RGB = 1241 * 376 * 3


def test_a_full_size_pair_over_default_fast_dds_gets_the_profile_advice():
    advice = large_image_advice(FULL_SIZE_RGB, "best_effort", {})
    assert "fastdds_large_images.xml" in advice and "qos_reliability: reliable" in advice
    assert "1.4 MB" in advice and "\n" not in advice
    # gray too: two 0.47 MB images do not fit the segment together (44 of 100 pairs came)
    assert large_image_advice(1241 * 376, "best_effort", {}) is not None


@pytest.mark.parametrize(
    ("image_bytes", "reliability", "environ"),
    [
        (SHM_SEGMENT_BYTES // 2, "best_effort", {}),  # a pair fits shared memory
        (416 * 128 * 3, "best_effort", {}),  # the network's own size, colour
        (FULL_SIZE_RGB, "reliable", {}),  # retransmitted
        (FULL_SIZE_RGB, "best_effort", {"FASTRTPS_DEFAULT_PROFILES_FILE": "/x.xml"}),
        (FULL_SIZE_RGB, "best_effort", {"FASTDDS_DEFAULT_PROFILES_FILE": "/x.xml"}),
        (FULL_SIZE_RGB, "best_effort", {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}),
    ],
)
def test_no_advice_where_the_images_get_through(image_bytes, reliability, environ):
    assert large_image_advice(image_bytes, reliability, environ) is None
