"""Test-wide settings and fixtures.

One torch thread, so parallel test processes do not fight for cores; the tiny checkpoint
and the in-process vo_node rig that many node tests share.
"""

import pytest
import torch
from vo_testkit import NodeRig, make_checkpoint

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """Write a tiny checkpoint (a few thousand weights) once per test module."""
    return make_checkpoint(tmp_path_factory.mktemp("model") / "tiny.pt")


@pytest.fixture
def node_rig(checkpoint):
    """Start an in-process vo_node with a publisher and a recorder (``vo_testkit.NodeRig``)."""
    rig = NodeRig(checkpoint)
    yield rig
    rig.close()
