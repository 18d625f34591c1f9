from pathlib import Path

from setuptools import find_packages, setup

package_name = "lfd_critic"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/web", sorted(str(p) for p in Path("web").iterdir())),
        (f"share/{package_name}/config", ["../../config/foxglove_layout.json"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lfd maintainers",
    maintainer_email="lfd@example.com",
    description="Teacher critique of learner executions by time ranges (HRI 2007, sections 4.2 and 6.2-6.4)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"critic = {package_name}.critic_node:main",
            f"teach = {package_name}.cli:main",
            f"page = {package_name}.page_node:main",
            f"scene = {package_name}.scene_node:main",
        ]
    },
)
