"""``vo_node``'s ROS parameters: declared from :class:`NodeSettings`, checked on every change.

Each settings field becomes one parameter, typed by its default and described by its doc,
range and read-only flag. A start-up value and a run-time change go through the same checks,
so ``ros2 param set`` refuses exactly what a ``--params-file`` would.
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import Field, fields
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from sganvo_ros.ros.node_settings import NodeSettings, parameter_descriptor, typed_like


def _default(setting: Field) -> Any:
    if setting.default_factory is dataclasses.MISSING:
        return setting.default
    return setting.default_factory()


def declare_settings(node: Node) -> NodeSettings:
    """Declare every parameter (typed by its default), check the values, then describe them.

    Declared plain at first: rclpy refuses a value outside a declared range with an
    exception of its own, where :class:`NodeSettings` names every bad value in one line.
    The ranges and read-only flags go on once the values are known to be good.
    """
    values = {}
    for f in fields(NodeSettings):
        plain = ParameterDescriptor(description=f.metadata["doc"], dynamic_typing=True)
        value = node.declare_parameter(f.name, _default(f), plain).value
        values[f.name] = typed_like(f.name, _default(f), value)
    _warn_unknown_parameters(node)
    settings = NodeSettings.from_dict(values)
    for f in fields(NodeSettings):
        node.set_descriptor(f.name, parameter_descriptor(f))
    return settings


def settings_with(settings: NodeSettings, parameters: list[Parameter]) -> NodeSettings:
    """Return ``settings`` with ``parameters`` set; ValueError naming a bad value."""
    defaults = NodeSettings()
    names = {f.name for f in fields(NodeSettings)}
    changes = {
        p.name: typed_like(p.name, getattr(defaults, p.name), p.value)
        for p in parameters
        if p.name in names  # rclpy's own, such as use_sim_time, are not ours to judge
    }
    changed = dataclasses.replace(settings, **changes)
    changed.odometer_config()  # OdometerConfig's own checks
    return changed


def check_change(settings: NodeSettings, parameters: list[Parameter]) -> SetParametersResult:
    """Refuse a run-time change that the start-up checks would refuse, with their reason.

    rclpy has refused read-only parameters and values out of a declared range by now.
    """
    try:
        settings_with(settings, parameters)
    except ValueError as err:
        return SetParametersResult(successful=False, reason=str(err))
    return SetParametersResult(successful=True)


def _warn_unknown_parameters(node: Node) -> None:
    """Warn about each given parameter nobody declared: a misspelt name is otherwise lost.

    rclpy keeps a node's ``--params-file`` and ``-p`` values in the Node's
    ``_parameter_overrides`` (there is no public accessor); rclpy's own parameters, such
    as ``use_sim_time``, are declared by now, so what is undeclared is unknown.
    """
    known = [f.name for f in fields(NodeSettings)]
    for name in sorted(node._parameter_overrides):
        if node.has_parameter(name):
            continue
        close = difflib.get_close_matches(name, known, n=1)
        hint = f"; did you mean {close[0]}?" if close else ""
        node.get_logger().warning(f"unknown parameter {name} is ignored{hint}")
