from setuptools import find_packages, setup

package_name = "lfd_learner"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        # The graph's parameter file and the stored condition sets it names (parameter_file.py),
        # and the nodes' Fast DDS profile (nodes.py).
        (f"share/{package_name}/config", ["../../config/lfd.yaml", "../../config/initial_conditions.csv",
                                          "../../config/fastdds.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lfd maintainers",
    maintainer_email="lfd@example.com",
    description="1-NN learner with teacher critique (Argall, Browning, Veloso, HRI 2007)",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"learner = {package_name}.learner_node:main"]},
)
