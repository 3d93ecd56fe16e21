"""Protobuf schemas of the MCAP recordings, built at run time (no ``protoc``, no ``.proto`` file).

Every message that `repro.recording` writes is a protobuf message of the package ``repro``. The
schema is declared here as plain Python data (`MESSAGE_FIELDS`), turned into a
``google.protobuf.descriptor_pb2.FileDescriptorProto`` and loaded into a private
``DescriptorPool``; `message_class` returns the generated message classes
(``google.protobuf.message_factory.GetMessageClass``).

The serialized ``FileDescriptorSet`` (`descriptor_set_bytes`) is stored in the MCAP file as the
data of every schema record (schema encoding ``"protobuf"``), which is what generic MCAP tools
(Rerun, Foxglove, ``mcap`` CLI) need to decode the messages field by field without our code.

Choices
-------
* A private descriptor pool, not the process-wide default one, so that nothing else in the
  process can clash with (or be clashed by) the ``repro`` package name.
* ``proto3`` syntax: scalars have implicit presence (a zero is simply not written), repeated
  numbers are packed. Serialization is always called with ``deterministic=True`` by the writer
  so that map fields (``RunInfo.versions``) are written in sorted key order and the same values
  always give the same bytes.
* Field numbers follow the order of `MESSAGE_FIELDS` (1, 2, 3, ...). Never renumber or reuse a
  number: add new fields at the end and bump ``FORMAT_VERSION`` in `repro.recording` if the
  meaning of an existing field changes. ``docs/RECORDING.md`` documents every field.
"""

from __future__ import annotations

import functools
from enum import IntEnum

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message

PACKAGE = "repro"
PROTO_FILE_NAME = "repro/recording.proto"


class Surface(IntEnum):
    """Which room surface a dart hit (protobuf enum ``repro.Surface``)."""

    LEFT_WALL = 0
    CEILING = 1
    RIGHT_WALL = 2
    FLOOR = 3


# message name -> list of (field name, type). A type is a protobuf scalar type name, optionally
# prefixed by "repeated ", or "Surface" (the enum above), or "map<string,string>".
MESSAGE_FIELDS: dict[str, list[tuple[str, str]]] = {
    "RunInfo": [
        ("format_version", "uint32"),
        ("config_toml", "string"),
        ("root_seed", "uint64"),
        ("task_seeds", "repeated uint64"),
        ("versions", "map<string,string>"),
        ("n_tasks", "uint32"),
        ("mjcf_sha256", "string"),
    ],
    "Task": [
        ("task_id", "uint32"),
        ("target_x", "double"),
        ("target_z", "double"),
        ("target_u", "double"),
        ("seed", "uint64"),
        ("init_rule", "string"),
        ("init_source_task", "int32"),
        ("initial_policy", "repeated double"),
        ("final_policy", "repeated double"),
        ("solved", "bool"),
        ("updates_used", "uint32"),
        ("rollouts_used", "uint32"),
        ("best_distance", "double"),
        ("first_rollout", "uint64"),
        ("last_rollout", "uint64"),
        ("selection_rule", "string"),
        ("acquisition", "double"),
    ],
    "Update": [
        ("task_id", "uint32"),
        ("update", "uint32"),
        ("theta", "repeated double"),
        ("best_distance", "double"),
        ("mean_distance", "double"),
        ("best_distance_so_far", "double"),
        ("mean_return", "double"),
        ("best_return", "double"),
        ("rollout", "uint64"),
    ],
    "Rollout": [
        ("task_id", "uint32"),
        ("update", "uint32"),
        ("index", "uint32"),
        ("rollout", "uint64"),
        ("theta", "repeated double"),
        ("episode_return", "double"),
        ("hit_x", "double"),
        ("hit_z", "double"),
        ("distance", "double"),
        ("surface", "Surface"),
        ("release_step", "uint32"),
        ("release_time", "double"),
        ("release_x", "double"),
        ("release_z", "double"),
        ("release_vx", "double"),
        ("release_vz", "double"),
        ("traj_dt", "double"),
        ("q1", "repeated float"),
        ("q2", "repeated float"),
        ("q3", "repeated float"),
    ],
}

# topic -> fully qualified message name (the MCAP schema name of the topic's channel)
TOPIC_SCHEMAS: dict[str, str] = {
    "/run/info": "repro.RunInfo",
    "/task": "repro.Task",
    "/update": "repro.Update",
    "/rollout": "repro.Rollout",
}

_F = descriptor_pb2.FieldDescriptorProto
_SCALARS = {
    "double": _F.TYPE_DOUBLE,
    "float": _F.TYPE_FLOAT,
    "int32": _F.TYPE_INT32,
    "uint32": _F.TYPE_UINT32,
    "uint64": _F.TYPE_UINT64,
    "bool": _F.TYPE_BOOL,
    "string": _F.TYPE_STRING,
}


def _map_entry_name(field_name: str) -> str:
    """Protobuf's naming rule for the synthetic message of a map field (``versions`` ->
    ``VersionsEntry``)."""
    return "".join(part.capitalize() for part in field_name.split("_")) + "Entry"


def add_message(
    fdp: descriptor_pb2.FileDescriptorProto, msg_name: str, fields: list[tuple[str, str]]
) -> None:
    """Adds message ``msg_name`` with ``fields`` (the `MESSAGE_FIELDS` notation) to ``fdp``;
    ``Surface`` names the enum of ``repro/recording.proto``."""
    msg = fdp.message_type.add(name=msg_name)
    for number, (name, type_spec) in enumerate(fields, start=1):
        field = msg.field.add(name=name, number=number)
        if type_spec == "map<string,string>":
            entry_name = _map_entry_name(name)
            entry = msg.nested_type.add(name=entry_name)
            entry.options.map_entry = True
            entry.field.add(name="key", number=1, type=_F.TYPE_STRING, label=_F.LABEL_OPTIONAL)
            entry.field.add(name="value", number=2, type=_F.TYPE_STRING, label=_F.LABEL_OPTIONAL)
            field.label = _F.LABEL_REPEATED
            field.type = _F.TYPE_MESSAGE
            field.type_name = f".{PACKAGE}.{msg_name}.{entry_name}"
        elif type_spec == "Surface":
            field.label = _F.LABEL_OPTIONAL
            field.type = _F.TYPE_ENUM
            field.type_name = f".{PACKAGE}.Surface"
        else:
            repeated = type_spec.startswith("repeated ")
            scalar = type_spec.removeprefix("repeated ")
            field.label = _F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL
            field.type = _SCALARS[scalar]


@functools.cache
def file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    """The ``FileDescriptorProto`` of package ``repro`` (all messages and the Surface enum)."""
    fdp = descriptor_pb2.FileDescriptorProto(name=PROTO_FILE_NAME, package=PACKAGE, syntax="proto3")
    enum = fdp.enum_type.add(name="Surface")
    for member in Surface:
        enum.value.add(name=member.name, number=int(member))
    for msg_name, fields in MESSAGE_FIELDS.items():
        add_message(fdp, msg_name, fields)
    return fdp


@functools.cache
def descriptor_set_bytes() -> bytes:
    """The serialized ``FileDescriptorSet`` stored as MCAP schema data (encoding "protobuf")."""
    fds = descriptor_pb2.FileDescriptorSet(file=[file_descriptor()])
    return fds.SerializeToString(deterministic=True)


@functools.cache
def _pool() -> descriptor_pool.DescriptorPool:
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file_descriptor())
    return pool


@functools.cache
def message_class(full_name: str) -> type[Message]:
    """The generated message class for ``full_name`` (e.g. ``"repro.Rollout"``)."""
    return message_factory.GetMessageClass(_pool().FindMessageTypeByName(full_name))
