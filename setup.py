from glob import glob

from setuptools import find_packages, setup

package_name = "sganvo_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench", "bench.*"]),
    package_data={package_name: ["models/*.pt", "models/*.md"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="sganvo_ros developers",
    maintainer_email="sganvo-ros@example.com",
    description="SGANVO stereo visual odometry and depth for ROS 2 Jazzy",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "vo_node = sganvo_ros.ros.node:main",
            "sganvo-play = sganvo_ros.ros.play:main",
            "sganvo-synth = sganvo_ros.data.synth:main",
            "sganvo-kitti2bag = sganvo_ros.data.kitti2bag:main",
            "sganvo-eval = sganvo_ros.evaluate.cli:main",
            "sganvo-train = sganvo_ros.train.cli:main",
        ],
    },
)
