from glob import glob

from setuptools import find_packages, setup

package_name = "rov_description"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["vehicles/*.yaml", "urdf/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/vehicles", glob(package_name + "/vehicles/*.yaml")),
        ("share/" + package_name + "/urdf", glob(package_name + "/urdf/*.urdf")),
    ],
    install_requires=["setuptools", "numpy", "numba", "scipy", "PyYAML"],
    zip_safe=False,
    maintainer="ROV toolkit developers",
    maintainer_email="dev@rov-ptsmc.example",
    description="ROV vehicle files and model math (Fossen form, eqs. 1-7 of Yu et al. 2022)",
    license="Apache-2.0",
)
