"""package.xml and the requirements files declare what the code imports, and no more.

The imports are read from the source (``ast``, lazy imports included), so an import that
package.xml lacks fails here rather than in ``rosdep install`` or on a robot at run time.
"""

import re
import sys
import xml.etree.ElementTree as ET
from importlib.metadata import packages_distributions
from pathlib import Path

from test_layers import imported_packages

ROOT = Path(__file__).resolve().parents[1]
RUNTIME = ("depend", "exec_depend")
ROS_SUFFIXES = ("_msgs", "_srvs", "_interfaces")
ROS_LIBRARIES = {"rclpy", "tf2_ros", "cv_bridge", "message_filters", "ament_index_python"}
# The rosdep key of each Python import, each one checked in rosdistro's rosdep/python.yaml
# or in the rosdistro pull request that added it (docs/install.md, "rosdep keys").
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "cv2": "python3-opencv",
    "torch": "python3-torch",
    "rosbags": "python3-rosbags-pip",
    "yaml": "python3-yaml",
    "tqdm": "python3-tqdm",
    "matplotlib": "python3-matplotlib",
    "pytest": "python3-pytest",
    "ruamel": "python3-ruamel.yaml",
}
# Imported by the tests, yet without a key in package.xml, and why.
WITHOUT_KEY = {"tensorboard": "no python3 key could be checked; requirements.txt has it"}
# What a machine with /opt/ros/jazzy already has from Ubuntu; a PyPI copy beside it would
# shadow the numpy that ROS's compiled message modules are built against (docs/install.md).
PROVIDED_BESIDE_ROS = {"numpy", "opencv-python", "opencv-python-headless"}


def is_ros(name: str) -> bool:
    return name.endswith(ROS_SUFFIXES) or name in ROS_LIBRARIES


def third_party_imports(paths) -> set[str]:
    names = set().union(*(imported_packages(path) for path in paths))
    return {n for n in names if n not in sys.stdlib_module_names and n != "sganvo_ros"}


def code_imports() -> set[str]:
    return third_party_imports((ROOT / "sganvo_ros").rglob("*.py"))


def imports_of_the_tests() -> set[str]:
    """Third-party imports of the tests; their own helpers and the benches they test are not."""
    modules = sorted((ROOT / "test").glob("*.py"))
    local = {path.stem for path in [*modules, *(ROOT / "bench").glob("*.py")]}
    return third_party_imports(modules) - local


def declared(*tags: str) -> set[str]:
    root = ET.parse(ROOT / "package.xml").getroot()
    return {element.text.strip() for tag in tags for element in root.iter(tag)}


def requirement_names(name: str) -> set[str]:
    specs = (line.split("#")[0].strip() for line in (ROOT / name).read_text().splitlines())
    return {canonical(re.split(r"[\[=<>!~; ]", s)[0]) for s in specs if s and s[0] != "-"}


def canonical(distribution: str) -> str:
    return re.sub(r"[-_.]+", "-", distribution).lower()


def test_every_imported_ros_package_is_declared_and_every_declared_one_imported():
    imported = {n for n in code_imports() if is_ros(n)}
    assert imported == {n for n in declared(*RUNTIME) if is_ros(n)}


def test_the_ros_packages_only_the_tests_import_are_the_test_depends():
    only_tests = {n for n in imports_of_the_tests() if is_ros(n)} - declared(*RUNTIME)
    assert only_tests == {n for n in declared("test_depend") if is_ros(n)}


def test_every_python_import_has_its_rosdep_key_declared():
    runtime = declared(*RUNTIME)
    python = {n for n in code_imports() if not is_ros(n)}
    assert {n for n in python if ROSDEP_KEYS.get(n) not in runtime} == set()
    with_tests = runtime | declared("test_depend")
    tests_python = {n for n in imports_of_the_tests() if not is_ros(n)} - WITHOUT_KEY.keys()
    assert {n for n in tests_python if ROSDEP_KEYS.get(n) not in with_tests} == set()


def test_every_declared_python_key_is_a_checked_python3_one():
    keys = declared(*RUNTIME, "test_depend")
    python_keys = {k for k in keys if not is_ros(k.replace("-", "_"))}
    assert python_keys <= set(ROSDEP_KEYS.values())
    # rosdistro is retiring the python- (Python 2) keys, python-pytorch-pip among them
    assert all(k.startswith("python3-") for k in python_keys)


def test_the_requirements_files_pin_every_python_import_of_the_code():
    pinned = set().union(*(requirement_names(p.name) for p in ROOT.glob("requirements*.txt")))
    owners = packages_distributions()
    python = {n for n in code_imports() if not is_ros(n)}
    assert {n for n in python if not {canonical(d) for d in owners[n]} & pinned} == set()


def test_requirements_txt_adds_nothing_that_ros_provides():
    names = requirement_names("requirements.txt")
    assert {n for n in names if n.startswith("ros-") or is_ros(n.replace("-", "_"))} == set()
    assert names & PROVIDED_BESIDE_ROS == set()
    assert PROVIDED_BESIDE_ROS & requirement_names("requirements-ros-pypi.txt")


def test_make_installs_every_requirements_file_and_reinstalls_when_one_changes():
    files = {path.name for path in ROOT.glob("requirements*.txt")}
    makefile = (ROOT / "Makefile").read_text()
    prerequisites = re.search(r"^\$\(STAMP\):(.*)$", makefile, re.MULTILINE).group(1).split()
    assert files <= set(prerequisites)
    included = "".join((ROOT / f).read_text() for f in files) + makefile
    assert {f for f in files if f"-r {f}" in included} == files
