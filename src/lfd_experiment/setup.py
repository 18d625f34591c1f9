from setuptools import find_packages, setup

package_name = "lfd_experiment"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/launch", ["launch/lfd.launch.py"]),
        (f"share/{package_name}/config", ["../../config/methods.yaml", "../../config/teachers.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lfd maintainers",
    maintainer_email="lfd@example.com",
    description="The HRI 2007 learning-by-demonstration-with-critique experiment, end to end",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"experiment = {package_name}.cli:main",
                                      f"composed = {package_name}.composed:main"]},
)
