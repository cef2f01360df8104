//! The `.msg` definitions of every message the node uses, their `ros2msg` schema texts (for
//! rosbag2 MCAP), and a flat view of a definition's fields and of a serde struct's fields, so
//! that a test can check that the two agree field by field.
//!
//! A flat field is `path:type`, e.g. `header.stamp.sec:int32`, `detections[].feature[]:float32`,
//! `pose.covariance[36]:float64`: nested messages are expanded, a sequence is `[]`, a fixed
//! array `[N]`; constants and comments are left out.

use serde::ser::{self, Serialize};
use std::fmt;

macro_rules! std_msg {
    ($pkg:literal, $name:literal) => {
        (
            concat!($pkg, "/msg/", $name),
            include_str!(concat!("../msg/", $pkg, "/msg/", $name, ".msg")),
        )
    };
}

/// The standard `.msg` files copied into `crates/opg-ros/msg/` (ROS 2 Jazzy, Apache-2.0).
const STANDARD: [(&str, &str); 24] = [
    std_msg!("builtin_interfaces", "Time"),
    std_msg!("builtin_interfaces", "Duration"),
    std_msg!("std_msgs", "Header"),
    std_msg!("std_msgs", "String"),
    std_msg!("std_msgs", "UInt32"),
    std_msg!("std_msgs", "Empty"),
    std_msg!("std_msgs", "ColorRGBA"),
    std_msg!("geometry_msgs", "Twist"),
    std_msg!("geometry_msgs", "TwistStamped"),
    std_msg!("geometry_msgs", "Vector3"),
    std_msg!("geometry_msgs", "Point"),
    std_msg!("geometry_msgs", "Quaternion"),
    std_msg!("geometry_msgs", "Pose"),
    std_msg!("geometry_msgs", "PoseStamped"),
    std_msg!("geometry_msgs", "PoseWithCovariance"),
    std_msg!("geometry_msgs", "TwistWithCovariance"),
    std_msg!("nav_msgs", "Odometry"),
    std_msg!("nav_msgs", "Path"),
    std_msg!("visualization_msgs", "Marker"),
    std_msg!("visualization_msgs", "MarkerArray"),
    std_msg!("visualization_msgs", "MeshFile"),
    std_msg!("visualization_msgs", "UVCoordinate"),
    std_msg!("sensor_msgs", "CompressedImage"),
    std_msg!("rosgraph_msgs", "Clock"),
];

/// The `.msg` text of `type_name` (`pkg/msg/Name`): a standard message the node uses, or one
/// of `opg_msgs` (also `sensor_msgs/msg/PointCloud2` etc. that recordings use are not here).
pub fn definition(type_name: &str) -> Option<&'static str> {
    if let Some(name) = type_name.strip_prefix("opg_msgs/msg/") {
        return opg_core::recording::OPG_MSGS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t);
    }
    STANDARD
        .iter()
        .find(|(n, _)| *n == type_name)
        .map(|(_, t)| *t)
}

const PRIMITIVES: [&str; 15] = [
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "float32", "float64", "string", "wstring",
];

/// One field of a definition: its type (`float32`, `std_msgs/msg/Header`), name and array
/// kind (`None`, `Some(None)` a sequence, `Some(Some(n))` a fixed array).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    /// Primitive name, or the full `pkg/msg/Name` of a nested message.
    pub type_name: String,
    /// The field's name.
    pub name: String,
    /// Array kind.
    pub array: Option<Option<usize>>,
}

/// Why a definition could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{type_name}: {message}")]
pub struct IdlError {
    /// The message type.
    pub type_name: String,
    /// What is wrong.
    pub message: String,
}

/// The fields of `type_name`'s definition, in order (constants and comments left out).
///
/// # Errors
/// An unknown type, or a line that is not `TYPE NAME [DEFAULT]` or a constant.
pub fn fields(type_name: &str) -> Result<Vec<Field>, IdlError> {
    let err = |message: String| IdlError {
        type_name: type_name.to_string(),
        message,
    };
    let text = definition(type_name).ok_or_else(|| err("no definition".into()))?;
    let pkg = type_name.split('/').next().unwrap_or_default();
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or_default().trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(ty), Some(name)) = (parts.next(), parts.next()) else {
            return Err(err(format!("line {}: {raw:?} is not `TYPE NAME`", i + 1)));
        };
        if name.contains('=') || parts.clone().next().is_some_and(|p| p.starts_with('=')) {
            continue; // a constant
        }
        let (base, array) = match ty.find('[') {
            Some(k) => {
                let inner = ty[k + 1..].trim_end_matches(']');
                let n =
                    if inner.is_empty() {
                        None
                    } else {
                        Some(inner.parse::<usize>().map_err(|_| {
                            err(format!("line {}: bad array bound in {ty:?}", i + 1))
                        })?)
                    };
                (&ty[..k], Some(n))
            }
            None => (ty, None),
        };
        let base = base.split("<=").next().unwrap_or(base);
        let type_name = if PRIMITIVES.contains(&base) {
            base.to_string()
        } else if let Some((p, n)) = base.split_once('/') {
            format!("{p}/msg/{}", n.trim_start_matches("msg/"))
        } else {
            format!("{pkg}/msg/{base}")
        };
        out.push(Field {
            type_name,
            name: name.to_string(),
            array,
        });
    }
    Ok(out)
}

/// The flat fields (`path:type`, module docs) of `type_name`'s definition, nested messages
/// expanded.
///
/// # Errors
/// As [`fields`], for it or any message it contains.
pub fn flat_fields(type_name: &str) -> Result<Vec<String>, IdlError> {
    let mut out = Vec::new();
    flatten_into(type_name, "", &mut out, 0)?;
    Ok(out)
}

fn flatten_into(
    type_name: &str,
    prefix: &str,
    out: &mut Vec<String>,
    depth: usize,
) -> Result<(), IdlError> {
    if depth > 16 {
        return Err(IdlError {
            type_name: type_name.into(),
            message: "nested too deep".into(),
        });
    }
    let fields = fields(type_name)?;
    if fields.is_empty() {
        // rosidl gives an empty message one placeholder byte.
        out.push(format!("{prefix}structure_needs_at_least_one_member:uint8"));
    }
    for f in fields {
        let suffix = match f.array {
            None => String::new(),
            Some(None) => "[]".into(),
            Some(Some(n)) => format!("[{n}]"),
        };
        let path = format!("{prefix}{}{suffix}", f.name);
        if PRIMITIVES.contains(&f.type_name.as_str()) {
            out.push(format!("{path}:{}", f.type_name));
        } else {
            flatten_into(&f.type_name, &format!("{path}."), out, depth + 1)?;
        }
    }
    Ok(())
}

/// Every message `type_name` depends on, depth first, each once, itself left out.
///
/// # Errors
/// As [`fields`].
pub fn dependencies(type_name: &str) -> Result<Vec<String>, IdlError> {
    let mut seen = vec![type_name.to_string()];
    let mut out = Vec::new();
    collect_deps(type_name, &mut seen, &mut out)?;
    Ok(out)
}

fn collect_deps(
    type_name: &str,
    seen: &mut Vec<String>,
    out: &mut Vec<String>,
) -> Result<(), IdlError> {
    for f in fields(type_name)? {
        if PRIMITIVES.contains(&f.type_name.as_str()) || seen.contains(&f.type_name) {
            continue;
        }
        seen.push(f.type_name.clone());
        out.push(f.type_name.clone());
        collect_deps(&f.type_name, seen, out)?;
    }
    Ok(())
}

/// The `ros2msg` schema text of `type_name` for an MCAP channel (rosbag2's form: the
/// definition, then each dependency after a separator and `MSG: pkg/Name`).
///
/// # Errors
/// As [`fields`].
pub fn ros2msg_schema(type_name: &str) -> Result<String, IdlError> {
    let main = definition(type_name).ok_or_else(|| IdlError {
        type_name: type_name.into(),
        message: "no definition".into(),
    })?;
    let deps = dependencies(type_name)?;
    let named: Vec<(String, &str)> = deps
        .iter()
        .map(|d| {
            (
                d.replacen("/msg/", "/", 1),
                definition(d).unwrap_or_default(),
            )
        })
        .collect();
    let refs: Vec<(&str, &str)> = named.iter().map(|(n, t)| (n.as_str(), *t)).collect();
    Ok(opg_core::recording::ros2msg_schema(
        (type_name, main),
        &refs,
    ))
}

/// The flat fields (module docs) of a serde value as ros2-client serialises it: struct fields
/// in order, sequences by their first element (an empty one is `[]:?`), tuples (fixed arrays)
/// as `[N]`.
pub fn serde_fields<T: Serialize>(value: &T) -> Vec<String> {
    let mut c = Collector::default();
    // The collector accepts every serde shape the messages use.
    let _ = value.serialize(&mut c);
    c.out
}

#[derive(Default)]
struct Collector {
    path: Vec<String>,
    out: Vec<String>,
}

impl Collector {
    fn leaf(&mut self, ty: &str) {
        let path = self.joined();
        self.out.push(format!("{path}:{ty}"));
    }

    fn joined(&self) -> String {
        let mut s = String::new();
        for p in &self.path {
            if !s.is_empty() && !p.starts_with('[') {
                s.push('.');
            }
            s.push_str(p);
        }
        s
    }
}

/// The collector's error (never produced for the message types).
#[derive(Debug)]
pub struct CollectError(String);

impl fmt::Display for CollectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CollectError {}

impl ser::Error for CollectError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        CollectError(msg.to_string())
    }
}

macro_rules! leaf {
    ($fn:ident, $t:ty, $name:literal) => {
        fn $fn(self, _v: $t) -> Result<(), CollectError> {
            self.leaf($name);
            Ok(())
        }
    };
}

/// A sequence or tuple being collected: only the first element is walked.
pub struct SeqCollector<'a> {
    c: &'a mut Collector,
    first: bool,
    empty_marker: bool,
}

impl<'a> ser::Serializer for &'a mut Collector {
    type Ok = ();
    type Error = CollectError;
    type SerializeSeq = SeqCollector<'a>;
    type SerializeTuple = SeqCollector<'a>;
    type SerializeTupleStruct = ser::Impossible<(), CollectError>;
    type SerializeTupleVariant = ser::Impossible<(), CollectError>;
    type SerializeMap = ser::Impossible<(), CollectError>;
    type SerializeStruct = Self;
    type SerializeStructVariant = ser::Impossible<(), CollectError>;

    leaf!(serialize_bool, bool, "bool");
    leaf!(serialize_i8, i8, "int8");
    leaf!(serialize_i16, i16, "int16");
    leaf!(serialize_i32, i32, "int32");
    leaf!(serialize_i64, i64, "int64");
    leaf!(serialize_u8, u8, "uint8");
    leaf!(serialize_u16, u16, "uint16");
    leaf!(serialize_u32, u32, "uint32");
    leaf!(serialize_u64, u64, "uint64");
    leaf!(serialize_f32, f32, "float32");
    leaf!(serialize_f64, f64, "float64");
    leaf!(serialize_char, char, "char");
    leaf!(serialize_str, &str, "string");
    leaf!(serialize_bytes, &[u8], "uint8[]");

    fn serialize_none(self) -> Result<(), CollectError> {
        Err(ser::Error::custom("Option is not a ROS type"))
    }
    fn serialize_some<T: ?Sized + Serialize>(self, _v: &T) -> Result<(), CollectError> {
        Err(ser::Error::custom("Option is not a ROS type"))
    }
    fn serialize_unit(self) -> Result<(), CollectError> {
        Err(ser::Error::custom("() is not a ROS type"))
    }
    fn serialize_unit_struct(self, _n: &'static str) -> Result<(), CollectError> {
        Err(ser::Error::custom("unit struct is not a ROS type"))
    }
    fn serialize_unit_variant(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
    ) -> Result<(), CollectError> {
        Err(ser::Error::custom("enum is not a ROS type"))
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _n: &'static str,
        v: &T,
    ) -> Result<(), CollectError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
        _value: &T,
    ) -> Result<(), CollectError> {
        Err(ser::Error::custom("enum is not a ROS type"))
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<SeqCollector<'a>, CollectError> {
        self.path.push("[]".into());
        Ok(SeqCollector {
            c: self,
            first: true,
            empty_marker: len == Some(0),
        })
    }
    fn serialize_tuple(self, len: usize) -> Result<SeqCollector<'a>, CollectError> {
        self.path.push(format!("[{len}]"));
        Ok(SeqCollector {
            c: self,
            first: true,
            empty_marker: len == 0,
        })
    }
    fn serialize_tuple_struct(
        self,
        _n: &'static str,
        _l: usize,
    ) -> Result<Self::SerializeTupleStruct, CollectError> {
        Err(ser::Error::custom("tuple struct is not a ROS type"))
    }
    fn serialize_tuple_variant(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
        _l: usize,
    ) -> Result<Self::SerializeTupleVariant, CollectError> {
        Err(ser::Error::custom("enum is not a ROS type"))
    }
    fn serialize_map(self, _l: Option<usize>) -> Result<Self::SerializeMap, CollectError> {
        Err(ser::Error::custom("map is not a ROS type"))
    }
    fn serialize_struct(self, _n: &'static str, _l: usize) -> Result<Self, CollectError> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
        _l: usize,
    ) -> Result<Self::SerializeStructVariant, CollectError> {
        Err(ser::Error::custom("enum is not a ROS type"))
    }
}

impl ser::SerializeStruct for &mut Collector {
    type Ok = ();
    type Error = CollectError;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), CollectError> {
        self.path.push(key.to_string());
        let r = value.serialize(&mut **self);
        self.path.pop();
        r
    }
    fn end(self) -> Result<(), CollectError> {
        Ok(())
    }
}

impl SeqCollector<'_> {
    fn element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), CollectError> {
        if std::mem::take(&mut self.first) {
            value.serialize(&mut *self.c)?;
        }
        Ok(())
    }
    fn finish(self) -> Result<(), CollectError> {
        if self.first && self.empty_marker {
            self.c.leaf("?");
        }
        self.c.path.pop();
        Ok(())
    }
}

impl ser::SerializeSeq for SeqCollector<'_> {
    type Ok = ();
    type Error = CollectError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), CollectError> {
        self.element(v)
    }
    fn end(self) -> Result<(), CollectError> {
        self.finish()
    }
}

impl ser::SerializeTuple for SeqCollector<'_> {
    type Ok = ();
    type Error = CollectError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), CollectError> {
        self.element(v)
    }
    fn end(self) -> Result<(), CollectError> {
        self.finish()
    }
}
