"""ament_python package exo_core: the ROS-free core shared by every package of the stack."""

from setuptools import find_packages, setup

package_name = "exo_core"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="exo-stack maintainers",
    maintainer_email="maintainers@exo-stack.invalid",
    description="ROS-free core: errors, joints, interfaces, robot model, safety primitives.",
    license="Apache-2.0",
)
