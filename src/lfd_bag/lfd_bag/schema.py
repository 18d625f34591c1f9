"""What a rosbag2 (Jazzy) bag stores about a topic besides its messages.

Three things, each in the exact form rosbag2 writes it:

- the message definition (MCAP schema, encoding ``ros2msg``), assembled from the installed
  ``.msg`` files the way rosbag2_cpp's ``LocalMessageDefinitionSource`` does it;
- the type hash (``RIHS01_...``), read from the ``.json`` type description installed next to
  the ``.msg`` file;
- the publishers' QoS profiles (``offered_qos_profiles``), in the metadata version 9 layout of
  rosbag2_storage's ``qos.cpp``: policies as the strings of rmw's ``qos_string_conversions``,
  durations as ``{sec, nsec}``.

The installed files are found through the ament index, as rosbag2 finds them.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any, TypeVar

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

from lfd_bag.errors import LfdBagError

# rosbag2_cpp's PACKAGE_TYPENAME_REGEX: `pkg/Type` or `pkg/msg/Type`.
_TYPE_NAME = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/)?([a-zA-Z0-9_]+)$")
# rosbag2_cpp's MSG_FIELD_TYPE_REGEX: the type at the start of a line of a .msg file. It also
# matches constants (`uint8 START=0`), whose types are primitive.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVE_TYPES = frozenset(
    {"bool", "byte", "char", "float32", "float64", "string"}
    | {f"{sign}int{bits}" for sign in ("", "u") for bits in (8, 16, 32, 64)}
)
_DELIMITER = "=" * 80 + "\n"
_Policy = TypeVar("_Policy", bound=Enum)

INFINITE_NS = 2**63 - 1
"""RMW_DURATION_INFINITE, the duration of a policy without limit, in nanoseconds."""


class SchemaError(LfdBagError, LookupError):
    """A type's definition or hash is not installed, or a QoS profile cannot be understood."""


def split_type_name(type_name: str) -> tuple[str, str]:
    """The package and the type of `pkg/msg/Type` (or `pkg/Type`).

    Raises:
        SchemaError: the name has neither form.
    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise SchemaError(f"{type_name!r} is not a message type name of the form pkg/msg/Type")
    return match[1], match[2]


def _interface_file(type_name: str, suffix: str) -> Path:
    package, name = split_type_name(type_name)
    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise SchemaError(
            f"package {package!r} of {type_name} is not in the ament index (AMENT_PREFIX_PATH)"
        ) from None
    path = share / "msg" / f"{name}{suffix}"
    if not path.is_file():
        raise SchemaError(f"{type_name} has no {suffix} file: {path} does not exist")
    return path


def msg_text(type_name: str) -> str:
    """The installed .msg file of a type, byte for byte.

    Raises:
        SchemaError: the type is not installed.
    """
    # Bytes, not read_text(): newline translation would change the definition.
    return _interface_file(type_name, ".msg").read_bytes().decode("utf-8")


def msg_dependencies(text: str, package: str) -> list[str]:
    """The non-primitive field types of a .msg text, sorted, as rosbag2 names them.

    A type without a package (`Header` in a .msg of std_msgs) belongs to `package`.
    """
    dependencies = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match[1]
        if field_type in _PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(dependencies)


def message_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition of a type, exactly as rosbag2 (Jazzy) stores it.

    The type's .msg text, then depth first for each dependency not yet included (in sorted order
    at each level): a newline, 80 ``=``, a newline, ``MSG: pkg/Type``, a newline and that type's
    .msg text, followed by the definitions of its own dependencies.

    Raises:
        SchemaError: the type or one of its dependencies is not installed.
    """
    included: set[str] = set()

    def with_dependencies(name: str) -> str:
        text = msg_text(name)
        parts = [text]
        for dependency in msg_dependencies(text, split_type_name(name)[0]):
            if dependency not in included:
                included.add(dependency)
                parts += ["\n", _DELIMITER, f"MSG: {dependency}\n", with_dependencies(dependency)]
        return "".join(parts)

    return with_dependencies(type_name)


def type_hash(type_name: str) -> str:
    """The RIHS01 type hash of an installed type, as in its ``msg/<Type>.json``.

    Raises:
        SchemaError: the type is not installed or its description lists no hash for it.
    """
    package, name = split_type_name(type_name)
    path = _interface_file(type_name, ".json")
    full_name = f"{package}/msg/{name}"
    hashes = json.loads(path.read_text(encoding="utf-8")).get("type_hashes", [])
    for entry in hashes:
        if entry.get("type_name") == full_name:
            return entry["hash_string"]
    raise SchemaError(f"{path} lists no type hash for {full_name}")


class History(Enum):
    """rmw_qos_history_policy_t."""

    SYSTEM_DEFAULT = 0
    KEEP_LAST = 1
    KEEP_ALL = 2
    UNKNOWN = 3


class Reliability(Enum):
    """rmw_qos_reliability_policy_t."""

    SYSTEM_DEFAULT = 0
    RELIABLE = 1
    BEST_EFFORT = 2
    UNKNOWN = 3
    BEST_AVAILABLE = 4


class Durability(Enum):
    """rmw_qos_durability_policy_t."""

    SYSTEM_DEFAULT = 0
    TRANSIENT_LOCAL = 1
    VOLATILE = 2
    UNKNOWN = 3
    BEST_AVAILABLE = 4


class Liveliness(Enum):
    """rmw_qos_liveliness_policy_t (without the deprecated MANUAL_BY_NODE)."""

    SYSTEM_DEFAULT = 0
    AUTOMATIC = 1
    MANUAL_BY_TOPIC = 3
    UNKNOWN = 4
    BEST_AVAILABLE = 5


@dataclass(frozen=True)
class QosProfile:
    """A QoS profile as rosbag2 records it; the defaults are rmw_qos_profile_default.

    Durations are in nanoseconds; 0 means unspecified, `INFINITE_NS` no limit.
    """

    history: History = History.KEEP_LAST
    depth: int = 10
    reliability: Reliability = Reliability.RELIABLE
    durability: Durability = Durability.VOLATILE
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: Liveliness = Liveliness.SYSTEM_DEFAULT
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The profile in the metadata version 9 layout, keys in rosbag2's order."""
        return {
            "history": self.history.name.lower(),
            "depth": self.depth,
            "reliability": self.reliability.name.lower(),
            "durability": self.durability.name.lower(),
            "deadline": _duration_to_dict(self.deadline_ns),
            "lifespan": _duration_to_dict(self.lifespan_ns),
            "liveliness": self.liveliness.name.lower(),
            "liveliness_lease_duration": _duration_to_dict(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_dict(cls, profile: dict[str, Any]) -> QosProfile:
        """A profile from either layout rosbag2 reads: policy names (version 9) or numbers (<= 8).

        Raises:
            SchemaError: a key is missing or a value is not a known policy.
        """
        try:
            return cls(
                history=_policy(History, profile["history"]),
                depth=int(profile["depth"]),
                reliability=_policy(Reliability, profile["reliability"]),
                durability=_policy(Durability, profile["durability"]),
                deadline_ns=_duration_from_dict(profile["deadline"]),
                lifespan_ns=_duration_from_dict(profile["lifespan"]),
                liveliness=_policy(Liveliness, profile["liveliness"]),
                liveliness_lease_duration_ns=_duration_from_dict(
                    profile["liveliness_lease_duration"]
                ),
                avoid_ros_namespace_conventions=bool(profile["avoid_ros_namespace_conventions"]),
            )
        except KeyError as error:
            raise SchemaError(f"QoS profile {profile!r} has no {error.args[0]!r}") from None
        except (TypeError, ValueError) as error:
            raise SchemaError(f"QoS profile {profile!r} is not understood: {error}") from None


def _duration_to_dict(nanoseconds: int) -> dict[str, int]:
    return {"sec": nanoseconds // 1_000_000_000, "nsec": nanoseconds % 1_000_000_000}


def _duration_from_dict(duration: dict[str, int]) -> int:
    return int(duration["sec"]) * 1_000_000_000 + int(duration["nsec"])


def _policy(policy: type[_Policy], value: str | int) -> _Policy:
    if isinstance(value, int):
        return policy(value)
    try:
        return policy[value.upper()]
    except KeyError:
        raise ValueError(f"{value!r} is not a {policy.__name__} policy") from None


def qos_profiles_to_yaml(profiles: list[QosProfile]) -> str:
    """The MCAP channel metadata value ``offered_qos_profiles``: a YAML sequence, as yaml-cpp
    dumps it (block style, no final newline)."""
    return yaml.safe_dump(
        [profile.to_dict() for profile in profiles], sort_keys=False, default_flow_style=False
    ).rstrip("\n")


def qos_profiles_from_yaml(text: str) -> list[QosProfile]:
    """The profiles of an ``offered_qos_profiles`` value; an empty text holds none.

    Raises:
        SchemaError: the text is not a YAML sequence of profiles.
    """
    if not text:
        return []
    try:
        profiles = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise SchemaError(f"offered_qos_profiles is not YAML: {error}") from None
    if not isinstance(profiles, list):
        raise SchemaError(f"offered_qos_profiles is not a YAML sequence: {text!r}")
    return [QosProfile.from_dict(profile) for profile in profiles]
