"""The folders are the layers: only ``sganvo_ros/ros`` may import rclpy or ROS messages.

Checked on the source's import statements (``ast``), so a ROS import that slips into the
core, the model or the tools fails here rather than on a machine without ROS.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "sganvo_ros"
ROS_PACKAGES = {
    "rclpy",
    "builtin_interfaces",
    "diagnostic_msgs",
    "geometry_msgs",
    "nav_msgs",
    "rcl_interfaces",
    "rosgraph_msgs",
    "sensor_msgs",
    "std_msgs",
    "std_srvs",
    "tf2_ros",
    "cv_bridge",
    "message_filters",
}


def imported_packages(path: Path) -> set[str]:
    """Top-level package names a module imports, anywhere in it (lazy imports included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_only_the_ros_adapters_import_ros():
    offenders = {
        str(path.relative_to(PACKAGE)): sorted(imported_packages(path) & ROS_PACKAGES)
        for path in PACKAGE.rglob("*.py")
        if path.relative_to(PACKAGE).parts[0] != "ros"
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_the_ros_adapters_do_import_ros():
    # The check above means something only if it sees the imports it forbids elsewhere.
    assert "rclpy" in imported_packages(PACKAGE / "ros" / "node.py")


def test_the_vo_core_depends_on_no_tool():
    tools = {"sganvo_ros.train", "sganvo_ros.evaluate", "sganvo_ros.ros", "sganvo_ros.data"}
    for path in (PACKAGE / "vo").glob("*.py"):
        tree = ast.parse(path.read_text())
        modules = {
            n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
        }
        assert not {m for m in modules if m.startswith(tuple(tools))}, path.name
