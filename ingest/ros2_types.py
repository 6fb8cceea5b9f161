"""ROS 2 type identity: names as the middleware spells them, and RIHS01 type hashes.

A ROS 2 Jazzy (or later) graph only matches a publisher to a subscription
when both name the same type hash. The hash is REP 2011's: SHA-256 of the
type's description (its fields, and those of every type it uses) written as
JSON the way rosidl_generator_type_description writes it. It is computed here
from the same message definitions the toolkit writes into MCAP files
(``ingest.ros2.DEFINITIONS``), never typed in.
"""

from __future__ import annotations

import functools
import hashlib
import json
import re
from typing import TypedDict

from ingest import ros2

# rosidl's field type ids (type_description_interfaces/msg/FieldType); .msg 'char' is uint8, 'byte'
# is octet
_PRIMITIVES = {
    "int8": 2,
    "uint8": 3,
    "char": 3,
    "int16": 4,
    "uint16": 5,
    "int32": 6,
    "uint32": 7,
    "int64": 8,
    "uint64": 9,
    "float32": 10,
    "float64": 11,
    "bool": 15,
    "byte": 16,
    "string": 17,
    "wstring": 18,
}
_NESTED, _BOUNDED_STRING, _BOUNDED_WSTRING = 1, 21, 22
_ARRAY, _BOUNDED_SEQUENCE, _SEQUENCE = 48, 96, 144  # added to the element's id
_FIELD = re.compile(
    r"^(?P<base>[A-Za-z_][\w/]*)(?:<=(?P<string_bound>\d+))?"
    r"(?P<array>\[(?P<bounded><=)?(?P<size>\d*)\])?$"
)


def dds_name(type_name: str) -> str:
    """The name rmw implementations give a type.

    ``sensor_msgs/msg/JointState`` -> ``sensor_msgs::msg::dds_::JointState_``."""
    package, kind, name = _split(type_name)
    return f"{package}::{kind}::dds_::{name}_"


def ros_name(dds: str) -> str:
    """The inverse of :func:`dds_name`."""
    parts = dds.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        raise ValueError(
            f"{dds!r} is not a DDS type name such as sensor_msgs::msg::dds_::JointState_"
        )
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


def _split(type_name: str) -> tuple[str, str, str]:
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv", "action") or not all(parts):
        raise ValueError(
            f"{type_name!r} is not a ROS 2 type name such as sensor_msgs/msg/JointState"
        )
    return parts[0], parts[1], parts[2]


class FieldType(TypedDict):
    """A field's type as REP 2011 describes it (its key order is the hash's)."""

    type_id: int
    capacity: int
    string_capacity: int
    nested_type_name: str


class Field(TypedDict):
    name: str
    type: FieldType


class IndividualTypeDescription(TypedDict):
    type_name: str
    fields: list[Field]


class TypeDescription(TypedDict):
    """REP 2011's TypeDescription: a message's own fields and those of every type it refers to."""

    type_description: IndividualTypeDescription
    referenced_type_descriptions: list[IndividualTypeDescription]


def _field_type(spec: str, package: str) -> FieldType:
    """A .msg field type (``float64[]``, ``string<=8``, ``Point``, ``std_msgs/Header[3]``) as rosidl
    describes it."""
    m = _FIELD.match(spec)
    if m is None:
        raise ValueError(f"field type {spec!r} is not one a .msg file may hold")
    base, nested = m["base"], ""
    if base in _PRIMITIVES:
        type_id = _PRIMITIVES[base]
        if m["string_bound"] is not None:
            type_id = _BOUNDED_STRING if base == "string" else _BOUNDED_WSTRING
    else:
        type_id = _NESTED
        owner, _, name = base.rpartition("/")
        nested = f"{owner or package}/msg/{name}" if base != "Header" else "std_msgs/msg/Header"
    capacity = 0
    if m["array"]:
        if not m["size"]:
            type_id += _SEQUENCE
        else:
            capacity = int(m["size"])
            type_id += _BOUNDED_SEQUENCE if m["bounded"] else _ARRAY
    return {
        "type_id": type_id,
        "capacity": capacity,
        "string_capacity": int(m["string_bound"] or 0),
        "nested_type_name": nested,
    }


def _fields(text: str, package: str) -> list[Field]:
    """A .msg text's fields in order; constants, defaults and comments are not part of the hash."""
    fields: list[Field] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        spec, name, *rest = line.split()
        if "=" in name or (rest and rest[0].startswith("=")):
            continue  # a constant: TYPE NAME=VALUE
        fields.append({"name": name, "type": _field_type(spec, package)})
    if not fields:  # rosidl gives an empty message one placeholder field
        fields.append(
            {"name": "structure_needs_at_least_one_member", "type": _field_type("uint8", package)}
        )
    return fields


def _blocks(type_name: str, definition: str) -> dict[str, str]:
    """A definition as MCAP's ros2msg encoding holds it: the type's text, then ``MSG: pkg/Name``
    blocks."""
    texts = {}
    pieces = re.split(r"^=+\s*$", definition, flags=re.M)
    texts[type_name] = pieces[0]
    for piece in pieces[1:]:
        head, _, body = piece.strip("\n").partition("\n")
        m = re.fullmatch(r"MSG: (\w+)/(?:msg/)?(\w+)", head.strip())
        if m is None:
            raise ValueError(
                f"{type_name}: definition block {head!r} does not start with 'MSG: pkg/Name'"
            )
        texts[f"{m[1]}/msg/{m[2]}"] = body
    return texts


def type_description(type_name: str, definition: str) -> TypeDescription:
    """REP 2011's TypeDescription of a message: its fields and those of every type it refers to."""
    texts = _blocks(type_name, definition)

    def individual(name: str) -> IndividualTypeDescription:
        if name not in texts:
            raise ValueError(f"{type_name}: its definition does not hold {name}")
        return {"type_name": name, "fields": _fields(texts[name], name.split("/")[0])}

    top = individual(type_name)
    referenced: dict[str, IndividualTypeDescription] = {}
    queue = [f["type"]["nested_type_name"] for f in top["fields"]]
    while queue:
        name = queue.pop()
        if not name or name in referenced:
            continue
        referenced[name] = individual(name)
        queue.extend(f["type"]["nested_type_name"] for f in referenced[name]["fields"])
    return {
        "type_description": top,
        "referenced_type_descriptions": [referenced[n] for n in sorted(referenced)],
    }


def rihs01(description: TypeDescription) -> str:
    """``RIHS01_`` and the SHA-256 of a type description, serialised as rosidl does (its key order,
    ``', '`` and ``': '`` separators)."""
    text = json.dumps(description, separators=(", ", ": "))
    return "RIHS01_" + hashlib.sha256(text.encode()).hexdigest()


@functools.cache
def type_hash(type_name: str) -> str:
    """The RIHS01 hash of one of the messages in ``ingest.ros2.DEFINITIONS``."""
    if type_name not in ros2.DEFINITIONS:
        raise ValueError(
            f"no definition of {type_name} (known: {', '.join(sorted(ros2.DEFINITIONS))})"
        )
    return rihs01(type_description(type_name, ros2.DEFINITIONS[type_name]))
