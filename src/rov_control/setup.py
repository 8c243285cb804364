from glob import glob

from setuptools import find_packages, setup

package_name = "rov_control"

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
    install_requires=["setuptools", "numpy", "PyYAML", "rov_description"],
    zip_safe=False,
    maintainer="ROV toolkit developers",
    maintainer_email="dev@rov-ptsmc.example",
    description="Sliding-mode controller plugins, references, controller and trajectory nodes",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller_node = rov_control.controller_node:main",
            "trajectory_node = rov_control.trajectory_node:main",
            "allocator_node = rov_control.allocator_node:main",
        ],
        # Controller plugins, found by name (see rov_control.controllers.load_controller).
        # Another package adds one by declaring an entry point in this group.
        "rov_control.controllers": [
            "ptnftsmc = rov_control.controllers.ptnftsmc:PTNFTSMC",
            "nftsmc = rov_control.controllers.nftsmc:NFTSMC",
            "ftsmc = rov_control.controllers.ftsmc:FTSMC",
            "ptsmc = rov_control.controllers.ptsmc:PTSMC",
            "robust_ptnftsmc = rov_control.controllers.robust_ptnftsmc:RobustPTNFTSMC",
        ],
    },
)
