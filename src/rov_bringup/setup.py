from glob import glob

from setuptools import find_packages, setup

package_name = "rov_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["experiments/*.yaml", "bag/msg_defs/*", "foxglove/*.json",
                                "config/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/experiments", glob(package_name + "/experiments/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "PyYAML", "pydantic", "mcap", "matplotlib",
                      "foxglove-sdk", "dask[distributed]", "psutil", "setproctitle",
                      "rov_description", "rov_sim", "rov_control"],
    zip_safe=False,
    maintainer="ROV toolkit developers",
    maintainer_email="dev@rov-ptsmc.example",
    description="Experiment bring-up, MCAP recording, batch sweeps and analysis",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "rov-bringup = rov_bringup.commands.main:script",
            "rov-analyze = rov_bringup.analysis.cli:main",
        ],
    },
)
