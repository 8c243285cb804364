from glob import glob

from setuptools import find_packages, setup

package_name = "rov_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["config/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob(package_name + "/config/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "pydantic", "rov_description"],
    zip_safe=False,
    maintainer="ROV toolkit developers",
    maintainer_email="dev@rov-ptsmc.example",
    description="6-DOF ROV simulator node (RK4, lockstep and real-time)",
    license="Apache-2.0",
    entry_points={"console_scripts": ["sim_node = rov_sim.sim_node:main"]},
)
