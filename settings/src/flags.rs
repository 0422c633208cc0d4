//! A command line written out from the struct that parses it, so that a flag is added once:
//! each field of a `Serialize` struct becomes `--field value` under its serde name (kebab-case,
//! as clap names the flag). `true` is the bare flag and `false` none; `None` is no flag; a unit
//! variant is its name; a field whose value is a struct contributes that struct's fields (as
//! `#[command(flatten)]` reads them). Anything else is refused: the agent's command line has no
//! lists or maps. [`AgentArgs`](crate::AgentArgs)'s round-trip test holds the writer to clap.

use serde::ser::{self, Impossible, Serialize};
use std::ffi::OsString;

/// Why a value cannot be written as flags.
#[derive(Debug, thiserror::Error)]
pub enum FlagError {
    /// The top is no struct, or a field is of a kind a flag cannot carry.
    #[error("--{field}: a {kind} cannot be written as a flag")]
    Unsupported {
        /// The field (`(top)` for the value itself).
        field: &'static str,
        /// What it is.
        kind: &'static str,
    },
    /// What a value's own `Serialize` refused (a path that is not UTF-8, for one).
    #[error("{0}")]
    Custom(String),
}

impl ser::Error for FlagError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Self::Custom(msg.to_string())
    }
}

/// `value`'s fields as command-line arguments, in declaration order.
pub fn to_args<T: Serialize>(value: &T) -> Result<Vec<OsString>, FlagError> {
    let mut out = Vec::new();
    value.serialize(Field {
        name: "(top)",
        out: &mut out,
        top: true,
    })?;
    Ok(out)
}

/// One field's value (or, `top`, the struct itself).
struct Field<'a> {
    name: &'static str,
    out: &'a mut Vec<OsString>,
    top: bool,
}

impl Field<'_> {
    fn flag(self, value: Option<String>) -> Result<(), FlagError> {
        if self.top {
            return self.unsupported("value");
        }
        self.out.push(format!("--{}", self.name).into());
        self.out.extend(value.map(OsString::from));
        Ok(())
    }

    fn unsupported<T>(self, kind: &'static str) -> Result<T, FlagError> {
        Err(FlagError::Unsupported {
            field: self.name,
            kind,
        })
    }
}

/// Numbers and strings: `--field value` (`Display` of a float reads back as the same number).
macro_rules! valued {
    ($($f:ident: $t:ty),*) => {$(
        fn $f(self, v: $t) -> Result<(), FlagError> {
            self.flag(Some(v.to_string()))
        }
    )*};
}

/// Kinds a flag cannot carry.
macro_rules! refused {
    ($($f:ident($($a:ty),*) -> $r:ty: $kind:literal),*) => {$(
        fn $f(self, $(_: $a),*) -> Result<$r, FlagError> {
            self.unsupported($kind)
        }
    )*};
}

impl<'a> ser::Serializer for Field<'a> {
    type Ok = ();
    type Error = FlagError;
    type SerializeSeq = Impossible<(), FlagError>;
    type SerializeTuple = Impossible<(), FlagError>;
    type SerializeTupleStruct = Impossible<(), FlagError>;
    type SerializeTupleVariant = Impossible<(), FlagError>;
    type SerializeMap = Impossible<(), FlagError>;
    type SerializeStruct = Fields<'a>;
    type SerializeStructVariant = Impossible<(), FlagError>;

    valued!(serialize_i8: i8, serialize_i16: i16, serialize_i32: i32, serialize_i64: i64,
        serialize_u8: u8, serialize_u16: u16, serialize_u32: u32, serialize_u64: u64,
        serialize_f32: f32, serialize_f64: f64, serialize_char: char, serialize_str: &str);

    fn serialize_bool(self, v: bool) -> Result<(), FlagError> {
        if v {
            self.flag(None)
        } else {
            Ok(())
        }
    }

    fn serialize_none(self) -> Result<(), FlagError> {
        Ok(())
    }

    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<(), FlagError> {
        v.serialize(self)
    }

    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
    ) -> Result<(), FlagError> {
        self.flag(Some(variant.to_owned()))
    }

    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), FlagError> {
        v.serialize(self)
    }

    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Fields<'a>, FlagError> {
        Ok(Fields(self.out))
    }

    refused!(
        serialize_bytes(&[u8]) -> (): "byte string",
        serialize_unit() -> (): "unit",
        serialize_unit_struct(&'static str) -> (): "unit struct",
        serialize_seq(Option<usize>) -> Self::SerializeSeq: "list",
        serialize_tuple(usize) -> Self::SerializeTuple: "tuple",
        serialize_tuple_struct(&'static str, usize) -> Self::SerializeTupleStruct: "tuple struct",
        serialize_map(Option<usize>) -> Self::SerializeMap: "map"
    );

    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), FlagError> {
        self.unsupported("variant with data")
    }

    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, FlagError> {
        self.unsupported("variant with data")
    }

    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, FlagError> {
        self.unsupported("variant with data")
    }
}

/// A struct's fields, each a flag.
struct Fields<'a>(&'a mut Vec<OsString>);

impl ser::SerializeStruct for Fields<'_> {
    type Ok = ();
    type Error = FlagError;

    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        name: &'static str,
        v: &T,
    ) -> Result<(), FlagError> {
        v.serialize(Field {
            name,
            out: self.0,
            top: false,
        })
    }

    fn end(self) -> Result<(), FlagError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Serialize;

    #[derive(Serialize)]
    #[serde(rename_all = "kebab-case")]
    struct Inner {
        file_name: Option<String>,
    }

    #[derive(Serialize)]
    #[serde(rename_all = "kebab-case")]
    struct Outer {
        period_ns: u64,
        rt: bool,
        quiet: bool,
        inner: Inner,
        duration: f64,
        none: Option<u8>,
    }

    #[test]
    fn fields_become_flags_nested_structs_flatten_and_absent_ones_vanish() {
        let v = Outer {
            period_ns: 7,
            rt: true,
            quiet: false,
            inner: Inner {
                file_name: Some("a b".into()),
            },
            duration: 0.1,
            none: None,
        };
        let args: Vec<String> = to_args(&v)
            .unwrap()
            .into_iter()
            .map(|a| a.into_string().unwrap())
            .collect();
        assert_eq!(
            args,
            [
                "--period-ns",
                "7",
                "--rt",
                "--file-name",
                "a b",
                "--duration",
                "0.1"
            ]
        );
    }

    #[test]
    fn lists_and_bare_values_are_refused_by_name() {
        #[derive(Serialize)]
        struct L {
            agents: Vec<u8>,
        }
        let e = to_args(&L { agents: vec![1] }).unwrap_err();
        assert!(
            matches!(
                e,
                FlagError::Unsupported {
                    field: "agents",
                    kind: "list"
                }
            ),
            "{e}"
        );
        assert!(matches!(to_args(&3u8), Err(FlagError::Unsupported { .. })));
    }
}
