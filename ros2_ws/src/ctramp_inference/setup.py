# The standard ament_python setup.py. colcon runs each package's own copy in its folder, so the
# shape repeats across packages by design (duplicate-code reports list these pairs).
from glob import glob

from setuptools import find_packages, setup

package_name = "ctramp_inference"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["interface.json"]},  # tools/gen_interfaces.py; the node's --help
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
            "ctramp-inference = ctramp_inference.inference_node:main",
            "ctramp-build-dataset = ctramp_inference.data.build_dataset:main",
            "ctramp-train = ctramp_inference.training.train:main",
            "ctramp-calibrate = ctramp_inference.training.calibration:main",
            "ctramp-predict = ctramp_inference.predict_cli:main",
            "ctramp-eval-retrieval = ctramp_inference.benchmark.retrieval:main",
            "ctramp-benchmark = ctramp_inference.benchmark.cli:main",
            "ctramp-target-ceilings = ctramp_inference.benchmark.ceilings:main",
        ],
    },
)
