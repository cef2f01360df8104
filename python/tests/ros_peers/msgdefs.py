"""ROS 2 `.msg` files as Cyclone DDS Python types (`IdlStruct`), made at run time.

The peers in `test_ros_peers.py` need the opg_msgs types (and, for the all-Cyclone peer, the
standard ones) on the wire without generated code: each `.msg` file the repository carries is
parsed here and turned into an `IdlStruct` whose DDS type name follows the ROS 2 mapping
(`pkg::msg::dds_::Name_`), field by field in file order, so its CDR matches rclcpp's, rclpy's and
the opg node's. Only what `.msg` files need is handled: primitives, strings (bounded or not),
nested types, fixed arrays, unbounded and bounded sequences; constants and default values are
left out of the struct (they are not on the wire); a scalar's default value becomes the
field's default (geometry_msgs/Quaternion's `w 1`).
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any, Callable

from cyclonedds.idl import IdlMeta, IdlStruct
from cyclonedds.idl import types as t

# ROS 2 primitive → (Cyclone DDS annotation, default). `char` and `byte` are uint8/octet in
# ROS 2 (rosidl's IDL mapping), both one byte on the wire.
PRIMITIVES: dict[str, tuple[Any, Any]] = {
    "bool": (bool, False),
    "byte": (t.uint8, 0),
    "char": (t.uint8, 0),
    "int8": (t.int8, 0),
    "uint8": (t.uint8, 0),
    "int16": (t.int16, 0),
    "uint16": (t.uint16, 0),
    "int32": (t.int32, 0),
    "uint32": (t.uint32, 0),
    "int64": (t.int64, 0),
    "uint64": (t.uint64, 0),
    "float32": (t.float32, 0.0),
    "float64": (t.float64, 0.0),
    "string": (str, ""),
}

_FIELD = re.compile(
    r"^(?P<type>[A-Za-z][A-Za-z0-9_/]*)(?:<=(?P<strbound>\d+))?"
    r"(?:\[(?P<arr>(?:<=)?\d*)\])?\s+(?P<name>[a-z][a-z0-9_]*)(?:\s+(?P<default>.+))?$"
)
_CONSTANT = re.compile(r"^[A-Za-z][A-Za-z0-9_/]*(?:<=\d+)?\s+[A-Z][A-Z0-9_]*\s*=")


@dataclasses.dataclass(frozen=True)
class MsgField:
    """One field of a `.msg` file."""

    name: str
    #: A primitive name, or a full `pkg/Name`.
    base: str
    #: None: a single value; -1: an unbounded sequence; ("fixed", N) or ("bounded", N).
    array: tuple[str, int] | int | None
    string_bound: int | None = None
    #: The default value's text (scalar primitives only), e.g. Quaternion's `w 1`.
    default: str | None = None


def parse_msg(text: str, package: str) -> list[MsgField]:
    """The fields of a `.msg` file's `text` in order, nested types qualified with `package`
    when they name none (`Detection[]` in opg_msgs means `opg_msgs/Detection`).

    Raises ValueError on a line that is neither a field, a constant, a comment nor blank."""
    fields: list[MsgField] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or _CONSTANT.match(line):
            continue
        m = _FIELD.match(line)
        if m is None:
            raise ValueError(f"not a .msg field: {raw!r}")
        base = m["type"]
        if base not in PRIMITIVES:
            if base == "Header":  # ROS 1 spelling, still accepted by rosidl
                base = "std_msgs/Header"
            elif "/" not in base:
                base = f"{package}/{base}"
        arr = m["arr"]
        array: tuple[str, int] | int | None
        if arr is None:
            array = None
        elif arr == "":
            array = -1
        elif arr.startswith("<="):
            array = ("bounded", int(arr[2:]))
        else:
            array = ("fixed", int(arr))
        bound = int(m["strbound"]) if m["strbound"] else None
        fields.append(MsgField(m["name"], base, array, bound, m["default"]))
    return fields


def _scalar(base: str, text: str) -> Any:
    """A `.msg` default value of primitive `base`."""
    text = text.strip()
    if base == "bool":
        return text.lower() in ("true", "1")
    if base == "string":
        return text.strip("'\"")
    if base.startswith("float"):
        return float(text)
    return int(text, 0)


class MsgTypes:
    """The `.msg` files under `roots` (each `pkg/msg/Name.msg`) as `IdlStruct` types, made on
    first use: `types["std_msgs/String"]`, and `types.new("std_msgs/String", data="x")` for an
    instance with every other field at its default."""

    def __init__(self, *roots: Path) -> None:
        self._files: dict[str, Path] = {}
        for root in roots:
            for f in sorted(Path(root).glob("*/msg/*.msg")):
                self._files[f"{f.parent.parent.name}/{f.stem}"] = f
        self._types: dict[str, type[IdlStruct]] = {}
        self._fields: dict[str, list[MsgField]] = {}

    def names(self) -> list[str]:
        """Every message type found, `pkg/Name`."""
        return sorted(self._files)

    def fields(self, name: str) -> list[MsgField]:
        """The parsed fields of `name` (`pkg/Name`)."""
        if name not in self._fields:
            if name not in self._files:
                raise KeyError(f"no .msg file for {name!r} (have {', '.join(self.names())})")
            package = name.split("/", 1)[0]
            self._fields[name] = parse_msg(self._files[name].read_text(), package)
        return self._fields[name]

    @staticmethod
    def dds_type_name(name: str) -> str:
        """The DDS type name ROS 2 gives `pkg/Name`: `pkg::msg::dds_::Name_`."""
        package, short = name.split("/", 1)
        return f"{package}::msg::dds_::{short}_"

    def __getitem__(self, name: str) -> type[IdlStruct]:
        if name not in self._types:
            self._types[name] = self._make(name)
        return self._types[name]

    def _element(self, f: MsgField) -> tuple[Any, Callable[[], Any]]:
        if f.base in PRIMITIVES:
            ann, default = PRIMITIVES[f.base]
            if f.base == "string" and f.string_bound is not None:
                ann = t.bounded_str[f.string_bound]
            if f.default is not None and f.array is None:
                default = _scalar(f.base, f.default)
            return ann, (lambda d=default: d)
        cls = self[f.base]
        return cls, (lambda n=f.base: self.new(n))

    def _make(self, name: str) -> type[IdlStruct]:
        short = name.split("/", 1)[1]
        fields = self.fields(name)
        namespace = IdlMeta.__prepare__(short, (IdlStruct,), typename=self.dds_type_name(name))
        annotations = namespace["__annotations__"]
        if not fields:
            # rosidl gives an empty message one uint8 member (IDL has no empty structs).
            annotations["structure_needs_at_least_one_member"] = t.uint8
            namespace["structure_needs_at_least_one_member"] = 0
        for f in fields:
            ann, make = self._element(f)
            if f.array is None:
                annotations[f.name] = ann
                namespace[f.name] = dataclasses.field(default_factory=make)
            elif f.array == -1:
                annotations[f.name] = t.sequence[ann]
                namespace[f.name] = dataclasses.field(default_factory=list)
            else:
                kind, n = f.array  # type: ignore[misc]
                if kind == "fixed":
                    annotations[f.name] = t.array[ann, n]
                    namespace[f.name] = dataclasses.field(
                        default_factory=lambda make=make, n=n: [make() for _ in range(n)]
                    )
                else:
                    annotations[f.name] = t.sequence[ann, n]
                    namespace[f.name] = dataclasses.field(default_factory=list)
        cls = IdlMeta(short, (IdlStruct,), namespace)
        return dataclasses.dataclass(cls)

    def new(self, name: str, **values: Any) -> Any:
        """An instance of `name` with `values` and every other field at its default."""
        return self[name](**values)
