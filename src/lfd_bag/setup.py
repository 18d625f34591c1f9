from setuptools import find_packages, setup

package_name = "lfd_bag"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lfd maintainers",
    maintainer_email="lfd@example.com",
    description="rosbag2-compatible recording, offline reading and replay of the graph's topics.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder = lfd_bag.recorder_node:main",
            "player = lfd_bag.player_node:main",
            "offline = lfd_bag.offline_cli:main",
        ],
    },
)
