//! A row type's column names, read from its serde field list without a value.

use std::fmt;

use serde::de::{self, Deserialize, Deserializer, Visitor};

/// The field names of `T`, a struct deriving `Deserialize`, in declaration order (as
/// renamed by serde): the header of its file. Empty for a type that is not a struct, or
/// whose fields serde reads as a map (`#[serde(flatten)]`); a test checks every row type.
pub fn columns<'de, T: Deserialize<'de>>() -> &'static [&'static str] {
    let mut fields = None;
    let _ = T::deserialize(Fields(&mut fields));
    fields.unwrap_or(&[])
}

/// A deserializer that records the field list a struct asks for, then stops.
struct Fields<'a>(&'a mut Option<&'static [&'static str]>);

/// How [`Fields`] stops.
#[derive(Debug)]
struct Stop;

impl fmt::Display for Stop {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("only the field names were asked for")
    }
}

impl std::error::Error for Stop {}

impl de::Error for Stop {
    fn custom<M: fmt::Display>(_: M) -> Self {
        Stop
    }
}

impl<'de> Deserializer<'de> for Fields<'_> {
    type Error = Stop;

    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Stop> {
        Err(Stop)
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        fields: &'static [&'static str],
        _: V,
    ) -> Result<V::Value, Stop> {
        *self.0 = Some(fields);
        Err(Stop)
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
        option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
        ignored_any
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct Two {
        a: u8,
        #[serde(rename = "b_renamed")]
        b: Option<String>,
    }

    #[test]
    fn a_struct_gives_its_fields_in_order() {
        assert_eq!(columns::<Two>(), ["a", "b_renamed"]);
        assert!(columns::<u32>().is_empty());
    }

    #[test]
    fn every_row_type_has_its_columns() {
        use crate::*;
        for (cols, first) in [
            (columns::<ScoreRow>(), "ah"),
            (columns::<MethodRow>(), "selector"),
            (columns::<DrawRow>(), "replicate"),
            (columns::<HeatRow>(), "replicate"),
            (columns::<PairedRow>(), "method"),
            (columns::<DeployedRow>(), "replicate"),
            (columns::<AhRow>(), "ah"),
        ] {
            assert_eq!(cols.first(), Some(&first), "{cols:?}");
        }
    }
}
