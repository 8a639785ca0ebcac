from glob import glob

from setuptools import setup

package_name = "dr_robot"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "onnxruntime", "cryptography"],
    zip_safe=True,
    maintainer="difference-rewards maintainers",
    maintainer_email="maintainers@difference-rewards.invalid",
    description="Runs a difference-rewards rover policy bundle on a ROS 2 robot",
    license="MIT",
    entry_points={
        "console_scripts": [
            "policy_node = dr_robot.policy_node:main",
            "hub_node = dr_robot.hub_node:main",
        ],
    },
)
