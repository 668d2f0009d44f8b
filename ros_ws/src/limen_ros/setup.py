from glob import glob

from setuptools import setup

package_name = "limen_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/launch", sorted(glob("launch/*.launch.py"))),
        (f"share/{package_name}/config", sorted(glob("config/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="LIMEN maintainers",
    maintainer_email="maintainers@limen-project.org",
    description="ROS 2 nodes for LIMEN (evolve, sim, phi, replay); all logic lives in the limen package",
    license="MIT",
    entry_points={
        "console_scripts": [
            "evolve = limen_ros.evolve_node:main",
            "sim = limen_ros.sim_node:main",
            "phi = limen_ros.phi_node:main",
            "replay = limen_ros.replay_node:main",
        ],
    },
)
