# The standard ament_python setup.py. colcon runs each package's own copy in its folder, so the
# shape repeats across packages by design (duplicate-code reports list these pairs).
from glob import glob

from setuptools import find_packages, setup

package_name = "ctramp_nav_eval"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="CTrAMP-ROS developers",
    maintainer_email="dev@ctramp-ros.invalid",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "ctramp-nav-eval = ctramp_nav_eval.cli:main",
            "ctramp-select-default = ctramp_nav_eval.select_default:main",
        ],
    },
)
