from setuptools import find_packages, setup

package_name = "lfd_sim"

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
    description="Simulated ball-interception world and rule-based teacher (HRI 2007, section 5)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"simulator = {package_name}.sim_node:main",
            f"teacher = {package_name}.teacher_node:main",
        ]
    },
)
