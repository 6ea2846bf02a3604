"""The topic map: where a lab's bag keeps each quantity the pipeline needs.

``params.yaml`` section ``ingest.topics`` maps a *role* (``imu``, ``battery``, ``wheel_odom``,
``rtk``, ``ground_camera``, ``camera_info``) to a topic, its message type and the message fields
that hold the role's quantities, as dotted attribute paths (``twist.twist.linear.x``). A lab whose
battery driver publishes a custom message therefore edits params.yaml, not code::

    battery:
      topic: /power
      msgtype: warthog_msgs/msg/PowerStatus
      voltage: bus_voltage_v
      current: load_current_a
      current_sign: 1          # this driver reports discharge as positive

Fields a role leaves out take the standard layout of its message type (``sensor_msgs/msg/Imu``,
``nav_msgs/msg/Odometry``, ...), so a standard topic needs only ``topic`` and ``msgtype``; a custom
type must name every field. ``rtk`` holds either ``position`` (local ENU metres, as an RTK
``nav_msgs/Odometry`` reports it) or ``geodetic`` (latitude, longitude, altitude as in
``sensor_msgs/NavSatFix``), which the ingest stage converts to ENU.

>>> m = parse_topic_map({"imu": {"topic": "/imu/data", "msgtype": "sensor_msgs/Imu"}},
...                     required_roles=("imu",))
>>> m["imu"].msgtype, m["imu"].fields["gyro"][2]
('sensor_msgs/msg/Imu', 'angular_velocity.z')
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from uavterrain.ingest.errors import IngestError

ROLES = ("imu", "battery", "wheel_odom", "rtk", "ground_camera", "camera_info")
#: the stamp field that is not a field: the bag's receive time, for header-less messages
RECEIVE_STAMP = "receive"
DEFAULT_STAMP = "header.stamp"
_COMMON_KEYS = ("topic", "msgtype", "stamp", "required")

#: role -> field key -> how many paths it takes
FIELD_ARITY: dict[str, dict[str, int]] = {
    "imu": {"accel": 3, "gyro": 3, "orientation": 4},
    "battery": {"voltage": 1, "current": 1},
    "wheel_odom": {"v": 1, "omega": 1, "position": 2, "orientation": 4},
    "rtk": {"position": 3, "geodetic": 3, "covariance": 1},
    "ground_camera": {},
    "camera_info": {},
}
#: fields a role may switch off with ``null`` (its table then holds NaN or omits the columns)
OPTIONAL_FIELDS: dict[str, frozenset[str]] = {
    "imu": frozenset({"orientation"}),
    "wheel_odom": frozenset({"position", "orientation"}),
    "rtk": frozenset({"position", "geodetic", "covariance"}),
}
#: extra scalar options per role
ROLE_OPTIONS: dict[str, tuple[str, ...]] = {"battery": ("current_sign",)}


def _xyz(prefix: str, axes: str = "xyz") -> list[str]:
    return [f"{prefix}.{a}" for a in axes]


#: the standard layouts, (role, msgtype) -> fields: the message definitions, not tunables
STANDARD_FIELDS: dict[tuple[str, str], dict[str, list[str]]] = {
    ("imu", "sensor_msgs/msg/Imu"): {
        "accel": _xyz("linear_acceleration"), "gyro": _xyz("angular_velocity"),
        "orientation": _xyz("orientation", "xyzw")},
    ("battery", "sensor_msgs/msg/BatteryState"): {"voltage": ["voltage"], "current": ["current"]},
    ("wheel_odom", "nav_msgs/msg/Odometry"): {
        "v": ["twist.twist.linear.x"], "omega": ["twist.twist.angular.z"],
        "position": _xyz("pose.pose.position", "xy"),
        "orientation": _xyz("pose.pose.orientation", "xyzw")},
    ("rtk", "nav_msgs/msg/Odometry"): {
        "position": _xyz("pose.pose.position"), "covariance": ["pose.covariance"]},
    ("rtk", "sensor_msgs/msg/NavSatFix"): {
        "geodetic": ["latitude", "longitude", "altitude"], "covariance": ["position_covariance"]},
}
#: sensor_msgs/BatteryState: "Negative when discharging (A)"
STANDARD_CURRENT_SIGN = {"sensor_msgs/msg/BatteryState": -1}
IMAGE_TYPES = {"sensor_msgs/msg/CompressedImage": "compressed", "sensor_msgs/msg/Image": "raw"}
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"


class TopicMapError(IngestError, ValueError):
    """The topic map in params.yaml is malformed: unknown role or key, wrong field count."""


@dataclass(frozen=True)
class RoleMap:
    """Where one role lives: topic, message type, stamp path and field paths."""

    role: str
    topic: str
    msgtype: str                              # normalised: ``pkg/msg/Name``
    fields: Mapping[str, tuple[str, ...]]     # field key -> dotted paths; absent = switched off
    stamp: str = DEFAULT_STAMP                # dotted path to a builtin Time, or RECEIVE_STAMP
    required: bool = True
    current_sign: int | None = None           # battery only: +1 or -1, makes discharge positive

    def paths(self, *keys: str) -> tuple[str, ...]:
        """The dotted paths of ``keys`` in order, skipping keys switched off."""
        return tuple(p for k in keys for p in self.fields.get(k, ()))


class TopicMap(Mapping[str, RoleMap]):
    """Role -> :class:`RoleMap`; a read-only mapping."""

    def __init__(self, roles: Mapping[str, RoleMap]) -> None:
        self._roles = dict(roles)
        topics = [r.topic for r in self._roles.values()]
        repeated = sorted({t for t in topics if topics.count(t) > 1})
        if repeated:
            raise TopicMapError(f"ingest.topics: a topic may serve one role only: {repeated}")

    def __getitem__(self, role: str) -> RoleMap:
        return self._roles[role]

    def __iter__(self) -> Iterator[str]:
        return iter(self._roles)

    def __len__(self) -> int:
        return len(self._roles)

    def role_of_topic(self) -> dict[str, str]:
        return {r.topic: r.role for r in self._roles.values()}


def normalise_msgtype(name: str) -> str:
    """``sensor_msgs/Imu`` (ROS 1 spelling) -> ``sensor_msgs/msg/Imu``, as rosbags names types.

    >>> normalise_msgtype("sensor_msgs/Imu"), normalise_msgtype("nav_msgs/msg/Odometry")
    ('sensor_msgs/msg/Imu', 'nav_msgs/msg/Odometry')
    """
    parts = str(name).strip().split("/")
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and all(parts):
        return "/".join(parts)
    raise TopicMapError(f"message type must be 'package/msg/Name', got {name!r}")


def _paths(value: Any, where: str, count: int) -> tuple[str, ...]:
    paths = [value] if isinstance(value, str) else value
    if not (isinstance(paths, Sequence) and not isinstance(paths, str)
            and all(isinstance(p, str) and p.strip() for p in paths)):
        raise TopicMapError(f"{where}: expected a dotted field path or a list of them, "
                            f"got {value!r}")
    if len(paths) != count:
        raise TopicMapError(f"{where}: takes {count} field path(s), got {len(paths)}: {paths}")
    bad = [p for p in paths if not all(part.isidentifier() for part in p.split("."))]
    if bad:
        raise TopicMapError(f"{where}: not a dotted attribute path: {bad}")
    return tuple(p.strip() for p in paths)


def _role_fields(role: str, msgtype: str, entry: Mapping[str, Any],
                 where: str) -> dict[str, tuple[str, ...]]:
    arity = FIELD_ARITY[role]
    standard = STANDARD_FIELDS.get((role, msgtype), {})
    optional = OPTIONAL_FIELDS.get(role, frozenset())
    fields: dict[str, tuple[str, ...]] = {}
    for key, count in arity.items():
        if key in entry:
            value = entry[key]
            if value is None:
                if key not in optional:
                    raise TopicMapError(f"{where}.{key}: this field cannot be switched off")
                continue
            fields[key] = _paths(value, f"{where}.{key}", count)
        elif key in standard:
            fields[key] = tuple(standard[key])
    if role == "rtk":
        # an explicit position in the entry wins over the standard geodetic layout and back
        if "position" in entry and entry["position"] is not None and "geodetic" not in entry:
            fields.pop("geodetic", None)
        if "geodetic" in entry and entry["geodetic"] is not None and "position" not in entry:
            fields.pop("position", None)
        if ("position" in fields) == ("geodetic" in fields):
            raise TopicMapError(f"{where}: give exactly one of 'position' (ENU m) or "
                                f"'geodetic' (lat, lon, alt); got {sorted(fields)}")
    missing = [k for k in arity if k not in fields and k not in optional]
    if missing:
        raise TopicMapError(f"{where}: {msgtype} has no standard layout for {missing}; "
                            "name the field paths in params.yaml")
    return fields


def _parse_role(role: str, entry: Any, required_default: bool) -> RoleMap:
    where = f"ingest.topics.{role}"
    if not isinstance(entry, Mapping):
        raise TopicMapError(f"{where}: expected a mapping with topic and msgtype, got {entry!r}")
    known = set(_COMMON_KEYS) | set(FIELD_ARITY[role]) | set(ROLE_OPTIONS.get(role, ()))
    unknown = sorted(set(entry) - known)
    if unknown:
        raise TopicMapError(f"{where}: unknown keys {unknown}; known: {sorted(known)}")
    topic = entry.get("topic")
    if not (isinstance(topic, str) and topic.startswith("/")):
        raise TopicMapError(f"{where}.topic: expected an absolute topic name, got {topic!r}")
    if "msgtype" not in entry:
        raise TopicMapError(f"{where}.msgtype is missing")
    msgtype = normalise_msgtype(entry["msgtype"])
    if role in ("ground_camera",) and msgtype not in IMAGE_TYPES:
        raise TopicMapError(f"{where}.msgtype: one of {sorted(IMAGE_TYPES)}, got {msgtype}")
    if role == "camera_info" and msgtype != CAMERA_INFO_TYPE:
        raise TopicMapError(f"{where}.msgtype: must be {CAMERA_INFO_TYPE}, got {msgtype}")
    stamp = entry.get("stamp", DEFAULT_STAMP)
    if stamp != RECEIVE_STAMP:
        stamp = _paths(stamp, f"{where}.stamp", 1)[0]
    required = entry.get("required", required_default)
    if not isinstance(required, bool):
        raise TopicMapError(f"{where}.required: expected true or false, got {required!r}")
    sign = None
    if role == "battery":
        sign = entry.get("current_sign", STANDARD_CURRENT_SIGN.get(msgtype))
        if sign not in (1, -1):
            raise TopicMapError(f"{where}.current_sign: +1 if {msgtype} reports discharge as "
                                f"positive current, -1 if as negative; got {sign!r}")
    return RoleMap(role, topic, msgtype, _role_fields(role, msgtype, entry, where), stamp,
                   required, sign)


def parse_topic_map(topics: Mapping[str, Any],
                    required_roles: Sequence[str] = ROLES) -> TopicMap:
    """Validate ``ingest.topics`` into a :class:`TopicMap`.

    ``required_roles`` must all be present in the map; a role's own ``required: false`` then
    lets a bag lack its topic (its table is not written). A role mapped to ``null`` is absent.
    """
    if not isinstance(topics, Mapping):
        raise TopicMapError(f"ingest.topics: expected a mapping role -> topic, got {topics!r}")
    # a role set to null is not mapped: how a profile removes one of params.yaml (no battery)
    topics = {role: entry for role, entry in topics.items() if entry is not None}
    unknown = sorted(set(topics) - set(ROLES))
    if unknown:
        raise TopicMapError(f"ingest.topics: unknown roles {unknown}; known: {list(ROLES)}")
    absent = [r for r in required_roles if r not in topics]
    if absent:
        raise TopicMapError(f"ingest.topics: roles {absent} are missing")
    return TopicMap({role: _parse_role(role, topics[role], True)
                     for role in ROLES if role in topics})
