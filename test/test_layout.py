"""The built workspace has what `ros2 run` and the nodes rely on, found the way ROS finds it.

For every ament_python package under src/ (found from the package.xml files, not listed here):
its marker in the ament index, its package.xml in its share directory, the setup.cfg script
directories, and every console script its setup.py declares as an executable in
<prefix>/lib/<package>/, loadable through the installed distribution's metadata (as the
generated script loads it). The interface package's interfaces are registered and importable.
config/lfd.yaml is a Jazzy parameter file whose every setting is a parameter the node declares,
and gets the value the file gives it: checked on the running nodes, through their parameter
services, because rcl's own reading of the file is what counts.
"""

from __future__ import annotations

import configparser
import contextlib
import functools
import importlib
import importlib.metadata
import inspect
import os
import runpy
import xml.etree.ElementTree as ElementTree
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from unittest import mock

import pytest
import yaml
from ament_index_python import get_resource
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from lfd_experiment.graph import executable_path, node_process, ros_arguments
from lfd_learner.parameter_file import node_parameters
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from ros_helpers import call_service, spinning_node

REPO = Path(__file__).resolve().parents[1]
CONFIG_FILE = REPO / "config" / "lfd.yaml"
TIMEOUT = 60.0  # s: generous, for a machine shared with other test sessions


def package_dirs(build_type: str) -> dict[str, Path]:
    """Package name -> source directory, for the packages under src/ of this build type."""
    packages = {}
    for manifest in sorted(REPO.glob("src/*/package.xml")):
        root = ElementTree.parse(manifest).getroot()
        if root.findtext("export/build_type") == build_type:
            packages[root.findtext("name")] = manifest.parent
    return packages


PYTHON_PACKAGES = package_dirs("ament_python")


def declared_console_scripts(package_dir: Path) -> dict[str, str]:
    """Executable name -> entry point, as setup.py (run with setup() captured) and setup.cfg
    declare them."""
    captured: dict[str, Any] = {}
    capture = mock.patch("setuptools.setup", lambda **kwargs: captured.update(kwargs))
    with contextlib.chdir(package_dir), capture:
        runpy.run_path(str(package_dir / "setup.py"), run_name="__main__")
    entries = list((captured.get("entry_points") or {}).get("console_scripts", []))
    config = configparser.ConfigParser()
    config.read(package_dir / "setup.cfg")
    entries += config.get("options.entry_points", "console_scripts", fallback="").splitlines()
    scripts = {}
    for entry in filter(None, (entry.strip() for entry in entries)):
        name, _, target = entry.partition("=")
        scripts[name.strip()] = target.strip()
    return scripts


def test_the_expected_packages_are_found() -> None:
    assert {"lfd_learner", "lfd_sim", "lfd_experiment"} <= set(PYTHON_PACKAGES)
    assert "lfd_msgs" in package_dirs("ament_cmake")


@pytest.mark.parametrize("package", sorted(PYTHON_PACKAGES))
def test_package_is_in_the_ament_index(package: str) -> None:
    prefix = Path(get_package_prefix(package))
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).is_file()
    manifest = Path(get_package_share_directory(package)) / "package.xml"
    assert ElementTree.parse(manifest).getroot().findtext("name") == package


@pytest.mark.parametrize("package", sorted(PYTHON_PACKAGES))
def test_scripts_go_where_ros2_run_looks(package: str) -> None:
    config = configparser.ConfigParser()
    config.read(PYTHON_PACKAGES[package] / "setup.cfg")
    assert config.get("develop", "script_dir") == f"$base/lib/{package}"
    assert config.get("install", "install_scripts") == f"$base/lib/{package}"


@pytest.mark.parametrize("package", sorted(PYTHON_PACKAGES))
def test_every_console_script_is_an_executable_ros2_run_finds(package: str) -> None:
    declared = declared_console_scripts(PYTHON_PACKAGES[package])
    prefix = Path(get_package_prefix(package))
    for name in declared:
        path = prefix / "lib" / package / name
        assert path.is_file() and os.access(path, os.X_OK), f"{path} is not an executable"
        assert executable_path(package, name) == path
    # The generated script loads its entry point through the installed distribution's
    # metadata: a stale build (a script added to setup.py, not rebuilt) shows here.
    installed = {entry.name: entry for entry in importlib.metadata.distribution(package).entry_points
                 if entry.group == "console_scripts"}
    assert {name: entry.value for name, entry in installed.items()} == declared
    for entry in installed.values():
        assert callable(entry.load())


def test_interfaces_are_registered_and_importable() -> None:
    source = package_dirs("ament_cmake")["lfd_msgs"]
    definitions = sorted(f"{path.parent.name}/{path.name}" for kind in ("msg", "srv")
                         for path in (source / kind).glob(f"*.{kind}"))
    registered, _ = get_resource("rosidl_interfaces", "lfd_msgs")
    assert set(definitions) <= set(registered.splitlines())
    share = Path(get_package_share_directory("lfd_msgs"))
    for definition in definitions:
        assert (share / definition).read_text() == (source / definition).read_text()
        kind, name = definition.removesuffix(".msg").removesuffix(".srv").split("/")
        interface = getattr(importlib.import_module(f"lfd_msgs.{kind}"), name)
        if kind == "srv":
            interface.Request(), interface.Response()
        else:
            interface()


def _is_parameter_value(value: object) -> bool:
    """A value a ROS 2 parameter can hold: a scalar, or a list of scalars of one type."""
    scalar = (bool, int, float, str)
    if isinstance(value, list):
        return len({type(item) for item in value}) <= 1 and all(isinstance(item, scalar) for item in value)
    return isinstance(value, scalar)


def test_parameter_file_is_in_the_jazzy_format() -> None:
    document = yaml.safe_load(CONFIG_FILE.read_text())
    assert isinstance(document, dict) and "/**" in document
    for node_name, section in document.items():
        assert isinstance(section, dict) and list(section) == ["ros__parameters"], node_name
        assert isinstance(section["ros__parameters"], dict), node_name
        for name, value in node_parameters(CONFIG_FILE, node_name).items():
            assert _is_parameter_value(value), f"{node_name}: {name}: {value!r}"


@functools.cache
def executables() -> dict[str, str]:
    """Executable name -> its package, over every package's console scripts."""
    return {name: package for package, directory in PYTHON_PACKAGES.items()
            for name in declared_console_scripts(directory)}


def sections() -> list[str]:
    return [name for name in yaml.safe_load(CONFIG_FILE.read_text()) if name != "/**"]


def test_every_section_is_a_node_or_read_by_name() -> None:
    """A section names a node of the graph, run by the executable of that name, or a settings
    section read headless by name (node_parameters(path, "<name>") in src/): anything else is
    a misspelt section that no one reads."""
    sources = [path.read_text() for path in REPO.glob("src/*/*/*.py")]
    for name in sections():
        read = any('node_parameters(' in line and f'"{name}"' in line
                   for source in sources for line in source.splitlines())
        assert name in executables() or read, f"no node and no code reads the section {name!r}"


@pytest.fixture(scope="module")
def declared(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, dict[str, Any]]]:
    """node name -> {parameter: value} the running node declares, for every node with a section
    in config/lfd.yaml; each node started with the file alone, as the graph starts it, from the
    workspace root, with a home directory of the test's own for the files nodes keep in ~."""
    directory = tmp_path_factory.mktemp("layout")
    names = [name for name in sections() if name in executables()]
    env = {**os.environ, "HOME": str(directory)}
    processes = []
    try:
        with contextlib.chdir(REPO):
            for name in names:
                process = node_process(executables()[name], name, arguments=ros_arguments([CONFIG_FILE]),
                                       env=env, log_dir=directory)
                processes.append(process.start())
        with spinning_node("layout_test") as node:
            yield {name: parameters_of(node, name) for name in names}
    finally:
        for process in processes:
            process.stop()


def parameters_of(node: Node, name: str) -> dict[str, Any]:
    listing = call_service(node.create_client(ListParameters, f"/{name}/list_parameters"),
                           ListParameters.Request(), TIMEOUT)
    names = list(listing.result.names)
    values = call_service(node.create_client(GetParameters, f"/{name}/get_parameters"),
                          GetParameters.Request(names=names), TIMEOUT).values
    parameters = dict(zip(names, values, strict=True))
    for parameter, value in parameters.items():
        assert value.type != ParameterType.PARAMETER_NOT_SET, f"{name} declares {parameter} without a value"
    return {parameter: parameter_value_to_python(value) for parameter, value in parameters.items()}


def test_every_setting_in_the_file_is_a_declared_parameter_with_the_files_value(
        declared: dict[str, dict[str, Any]]) -> None:
    """A node section's keys are parameters of that node; a `/**` key is a parameter of at least
    one node. Values are the file's, merged as lfd_learner.parameter_file merges them for headless
    runs (the node's section over `/**`)."""
    document = yaml.safe_load(CONFIG_FILE.read_text())
    for name, parameters in declared.items():
        own = set(document[name]["ros__parameters"])
        assert own <= set(parameters), f"{name} does not declare {sorted(own - set(parameters))}"
        for key, value in node_parameters(CONFIG_FILE, name).items():
            if key in parameters:
                assert parameters[key] == value, f"{name}: {key} is {parameters[key]!r}; the file: {value!r}"
    shared = set(document["/**"]["ros__parameters"])
    undeclared = {key for key in shared if not any(key in parameters for parameters in declared.values())}
    assert not undeclared, f"no node declares the shared parameters {sorted(undeclared)}"


ERROR_BASES = {"lfd_learner": "LfdLearnerError", "lfd_sim": "LfdSimError", "lfd_critic": "LfdCriticError",
               "lfd_bag": "LfdBagError", "lfd_experiment": "LfdExperimentError"}


@pytest.mark.parametrize("package", sorted(ERROR_BASES))
def test_every_error_of_a_package_derives_from_its_base(package: str) -> None:
    base = getattr(importlib.import_module(f"{package}.errors"), ERROR_BASES[package])
    modules = sorted(p.stem for p in (REPO / "src" / package / package).glob("*.py") if p.stem != "__init__")
    errors = [value for name in modules
              for value in vars(importlib.import_module(f"{package}.{name}")).values()
              if inspect.isclass(value) and issubclass(value, BaseException)
              and value.__module__ == f"{package}.{name}"]
    assert errors, package
    assert [e.__name__ for e in errors if not issubclass(e, base)] == []
