from glob import glob

from setuptools import find_packages, setup

package_name = "ctramp_viewer"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["static/*", "interface.json"]},  # interface.json: --help
    include_package_data=True,
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/static", glob("ctramp_viewer/static/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="CTrAMP-ROS developers",
    maintainer_email="dev@ctramp-ros.invalid",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "ctramp-viewer = ctramp_viewer.cli:main",
            "ctramp-viewer-pool = ctramp_viewer.pool_builder:main",
        ],
    },
)
