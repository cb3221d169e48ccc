//! A `serde::Deserializer` over the span-carrying node tree of [`super::yaml`]. Each error
//! is stamped with the span and field path of the innermost node it arose in, so a wrong
//! type points at the value, an unknown field at its key, and a missing field at the
//! mapping that lacks it.

use std::cell::RefCell;
use std::fmt;

use serde::de::{self, DeserializeSeed, IntoDeserializer, Visitor};

use super::yaml::{Kind, Node, Scalar, Span, is_null};

/// A deserialisation error, located once it has passed through a node.
#[derive(Debug)]
pub struct Error {
    pub msg: String,
    pub at: Option<(String, Span)>,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.msg)
    }
}

impl std::error::Error for Error {}

impl de::Error for Error {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        Error {
            msg: msg.to_string(),
            at: None,
        }
    }
}

/// Field path of a child: `parent.key` or `parent[i]`.
pub fn join(parent: &str, key: &str) -> String {
    if parent.is_empty() {
        key.to_string()
    } else {
        format!("{parent}.{key}")
    }
}

/// What a plain scalar means under YAML 1.2's core schema.
enum Plain<'a> {
    Null,
    Bool(bool),
    U64(u64),
    I64(i64),
    F64(f64),
    Str(&'a str),
}

fn is_digits(s: &str, radix: u32) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_digit(radix))
}

/// `[-+]? ( \. [0-9]+ | [0-9]+ ( \. [0-9]* )? ) ( [eE] [-+]? [0-9]+ )?`
fn is_float(s: &str) -> bool {
    let s = s.strip_prefix(['-', '+']).unwrap_or(s);
    let (mantissa, exp) = match s.find(['e', 'E']) {
        Some(i) => (&s[..i], Some(&s[i + 1..])),
        None => (s, None),
    };
    let mantissa_ok = match mantissa.split_once('.') {
        Some((a, b)) => {
            (a.is_empty() && is_digits(b, 10))
                || (is_digits(a, 10) && (b.is_empty() || is_digits(b, 10)))
        }
        None => is_digits(mantissa, 10),
    };
    let exp_ok = exp.is_none_or(|e| is_digits(e.strip_prefix(['-', '+']).unwrap_or(e), 10));
    mantissa_ok && exp_ok
}

fn resolve(s: &Scalar) -> Result<Plain<'_>, Error> {
    let t = s.text.as_str();
    if !s.plain {
        return Ok(Plain::Str(t));
    }
    if is_null(t) {
        return Ok(Plain::Null);
    }
    match t {
        "true" | "True" | "TRUE" => return Ok(Plain::Bool(true)),
        "false" | "False" | "FALSE" => return Ok(Plain::Bool(false)),
        // JSON, and so every parameter and key, has no infinity or NaN: refused here,
        // where the value is still located, rather than read as null further on.
        ".inf" | ".Inf" | ".INF" | "+.inf" | "+.Inf" | "+.INF" | "-.inf" | "-.Inf" | "-.INF" => {
            return Err(de::Error::custom(format!(
                "`{t}` is infinite; numbers must be finite"
            )));
        }
        ".nan" | ".NaN" | ".NAN" => {
            return Err(de::Error::custom(format!(
                "`{t}` is not a number (NaN); numbers must be finite"
            )));
        }
        _ => {}
    }
    let out_of_range = || de::Error::custom(format!("integer `{t}` is out of range"));
    let unsigned = t.strip_prefix('+').unwrap_or(t);
    if is_digits(unsigned, 10) {
        return unsigned.parse().map(Plain::U64).map_err(|_| out_of_range());
    }
    if let Some(d) = t.strip_prefix('-')
        && is_digits(d, 10)
    {
        return t.parse().map(Plain::I64).map_err(|_| out_of_range());
    }
    for (prefix, radix) in [("0x", 16), ("0o", 8)] {
        if let Some(d) = t.strip_prefix(prefix)
            && is_digits(d, radix)
        {
            return u64::from_str_radix(d, radix)
                .map(Plain::U64)
                .map_err(|_| out_of_range());
        }
    }
    if is_float(t)
        && let Ok(f) = t.parse::<f64>()
    {
        if !f.is_finite() {
            return Err(de::Error::custom(format!(
                "`{t}` is out of range: a number must be finite, at most {:e} in size",
                f64::MAX
            )));
        }
        let mantissa = t.split(['e', 'E']).next().unwrap_or(t);
        if f == 0.0 && mantissa.bytes().any(|b| matches!(b, b'1'..=b'9')) {
            return Err(de::Error::custom(format!(
                "`{t}` is out of range: too small to tell from 0 (the smallest number is \
                 about {:e})",
                f64::from_bits(1)
            )));
        }
        return Ok(Plain::F64(f));
    }
    Ok(Plain::Str(t))
}

/// Deserialises one node; `path` names it in errors.
pub struct De<'a> {
    pub node: &'a Node,
    pub path: String,
}

impl<'a> De<'a> {
    fn locate<T>(span: Span, path: &str, r: Result<T, Error>) -> Result<T, Error> {
        r.map_err(|mut e| {
            if e.at.is_none() {
                e.at = Some((path.to_string(), span));
            }
            e
        })
    }

    fn any<'de, V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error>
    where
        'a: 'de,
    {
        let (span, path) = (self.node.span, self.path.clone());
        let r = match &self.node.kind {
            Kind::Scalar(s) => match resolve(s) {
                Ok(Plain::Null) => visitor.visit_unit(),
                Ok(Plain::Bool(b)) => visitor.visit_bool(b),
                Ok(Plain::U64(n)) => visitor.visit_u64(n),
                Ok(Plain::I64(n)) => visitor.visit_i64(n),
                Ok(Plain::F64(f)) => visitor.visit_f64(f),
                Ok(Plain::Str(t)) => visitor.visit_borrowed_str(t),
                Err(e) => Err(e),
            },
            Kind::Seq(items) => visitor.visit_seq(SeqAccess {
                items: items.iter().enumerate(),
                path: self.path,
            }),
            Kind::Map(entries) => {
                let last_key = RefCell::new(None);
                let r = visitor.visit_map(MapAccess {
                    entries: entries.iter(),
                    value: None,
                    path: self.path,
                    last_key: &last_key,
                });
                // A hand-written visitor (e.g. `Truth`'s) that rejects a key it has read
                // raises the error here, not in the key: point at that key anyway.
                match (r, last_key.into_inner()) {
                    (Err(mut e), Some((key_path, key_span)))
                        if e.at.is_none() && e.msg.starts_with("unknown field") =>
                    {
                        e.at = Some((key_path, key_span));
                        Err(e)
                    }
                    (r, _) => r,
                }
            }
        };
        Self::locate(span, &path, r)
    }
}

macro_rules! forward_to_any {
    ($($method:ident)*) => {$(
        fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
            self.any(visitor)
        }
    )*};
}

impl<'de, 'a: 'de> de::Deserializer<'de> for De<'a> {
    type Error = Error;

    forward_to_any! {
        deserialize_any deserialize_bool deserialize_i8 deserialize_i16 deserialize_i32
        deserialize_i64 deserialize_i128 deserialize_u8 deserialize_u16 deserialize_u32
        deserialize_u64 deserialize_u128 deserialize_f32 deserialize_f64 deserialize_bytes
        deserialize_byte_buf deserialize_seq deserialize_map
    }

    /// Any scalar reads as its text (`name: 2024` is the string "2024"), as in serde_yaml.
    fn deserialize_str<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        match &self.node.kind {
            Kind::Scalar(s) => {
                let r = visitor.visit_borrowed_str(s.text.as_str());
                Self::locate(self.node.span, &self.path, r)
            }
            _ => self.any(visitor),
        }
    }

    fn deserialize_string<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        self.deserialize_str(visitor)
    }

    fn deserialize_char<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        self.deserialize_str(visitor)
    }

    fn deserialize_identifier<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        self.deserialize_str(visitor)
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        if self.node.is_null() {
            Self::locate(self.node.span, &self.path, visitor.visit_none())
        } else {
            let (span, path) = (self.node.span, self.path.clone());
            Self::locate(span, &path, visitor.visit_some(self))
        }
    }

    fn deserialize_unit<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        self.any(visitor)
    }

    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Error> {
        self.any(visitor)
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Error> {
        let (span, path) = (self.node.span, self.path.clone());
        Self::locate(span, &path, visitor.visit_newtype_struct(self))
    }

    fn deserialize_tuple<V: Visitor<'de>>(
        self,
        _len: usize,
        visitor: V,
    ) -> Result<V::Value, Error> {
        self.any(visitor)
    }

    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _len: usize,
        visitor: V,
    ) -> Result<V::Value, Error> {
        self.any(visitor)
    }

    /// Only from a mapping: serde's derived structs also accept a sequence of fields in
    /// order, which would turn a top-level list into a baffling "expected a string".
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        if let Kind::Seq(_) = self.node.kind {
            let e = de::Error::invalid_type(de::Unexpected::Seq, &visitor);
            return Self::locate(self.node.span, &self.path, Err(e));
        }
        self.any(visitor)
    }

    /// `variant` or `{variant: content}`.
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        let (span, path) = (self.node.span, self.path.clone());
        let r = match &self.node.kind {
            Kind::Scalar(s) => visitor.visit_enum(s.text.as_str().into_deserializer()),
            Kind::Map(entries) if entries.len() == 1 => {
                let (k, v) = &entries[0];
                visitor.visit_enum(Enum {
                    key: k,
                    value: v,
                    path: self.path,
                })
            }
            _ => Err(de::Error::custom(
                "expected a name, or a mapping with a single key",
            )),
        };
        Self::locate(span, &path, r)
    }

    fn deserialize_ignored_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        visitor.visit_unit()
    }
}

struct SeqAccess<I> {
    items: I,
    path: String,
}

impl<'de, 'a: 'de, I: Iterator<Item = (usize, &'a Node)>> de::SeqAccess<'de> for SeqAccess<I> {
    type Error = Error;

    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Error> {
        match self.items.next() {
            None => Ok(None),
            Some((i, node)) => seed
                .deserialize(De {
                    node,
                    path: format!("{}[{i}]", self.path),
                })
                .map(Some),
        }
    }
}

struct MapAccess<'a, 'k, I> {
    entries: I,
    value: Option<(&'a Node, String)>,
    path: String,
    last_key: &'k RefCell<Option<(String, Span)>>,
}

fn key_text(key: &Node) -> &str {
    match &key.kind {
        Kind::Scalar(s) => &s.text,
        _ => "?",
    }
}

impl<'de, 'a: 'de, I: Iterator<Item = &'a (Node, Node)>> de::MapAccess<'de>
    for MapAccess<'a, '_, I>
{
    type Error = Error;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, Error> {
        match self.entries.next() {
            None => Ok(None),
            Some((k, v)) => {
                let path = join(&self.path, key_text(k));
                self.value = Some((v, path.clone()));
                *self.last_key.borrow_mut() = Some((path.clone(), k.span));
                seed.deserialize(De { node: k, path }).map(Some)
            }
        }
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, Error> {
        match self.value.take() {
            Some((node, path)) => seed.deserialize(De { node, path }),
            None => Err(de::Error::custom("value requested before its key")),
        }
    }
}

struct Enum<'a> {
    key: &'a Node,
    value: &'a Node,
    path: String,
}

impl<'de, 'a: 'de> de::EnumAccess<'de> for Enum<'a> {
    type Error = Error;
    type Variant = De<'a>;

    fn variant_seed<V: DeserializeSeed<'de>>(self, seed: V) -> Result<(V::Value, De<'a>), Error> {
        let path = join(&self.path, key_text(self.key));
        let v = seed.deserialize(De {
            node: self.key,
            path: path.clone(),
        })?;
        Ok((
            v,
            De {
                node: self.value,
                path,
            },
        ))
    }
}

impl<'de, 'a: 'de> de::VariantAccess<'de> for De<'a> {
    type Error = Error;

    fn unit_variant(self) -> Result<(), Error> {
        de::Deserialize::deserialize(self)
    }

    fn newtype_variant_seed<T: DeserializeSeed<'de>>(self, seed: T) -> Result<T::Value, Error> {
        seed.deserialize(self)
    }

    fn tuple_variant<V: Visitor<'de>>(self, _len: usize, visitor: V) -> Result<V::Value, Error> {
        de::Deserializer::deserialize_seq(self, visitor)
    }

    fn struct_variant<V: Visitor<'de>>(
        self,
        _fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        de::Deserializer::deserialize_map(self, visitor)
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Doc {
        lr: Option<f64>,
        grid: Option<serde_json::Value>,
    }

    fn err(text: &str) -> crate::spec::SpecError {
        match crate::spec::parse_yaml::<Doc>(Path::new("p.yaml"), text.to_string()) {
            Ok((d, _)) => panic!("accepted {text:?}: {d:?}"),
            Err(e) => e,
        }
    }

    #[test]
    fn non_finite_numbers_are_refused_where_they_stand() {
        for (text, col, field, needle) in [
            ("lr: 1e400\n", 5, "lr", "`1e400` is out of range"),
            ("lr: -1e400\n", 5, "lr", "`-1e400` is out of range"),
            ("lr: 1e-400\n", 5, "lr", "too small to tell from 0"),
            ("lr: .inf\n", 5, "lr", "`.inf` is infinite"),
            ("lr: -.Inf\n", 5, "lr", "`-.Inf` is infinite"),
            ("lr: .nan\n", 5, "lr", "`.nan` is not a number"),
            // Free-form values (algorithm parameters, grids) were read as null.
            (
                "grid: {lr: [0.1, .inf]}\n",
                18,
                "grid.lr[1]",
                "`.inf` is infinite",
            ),
            (
                "grid: {timeout: .nan}\n",
                17,
                "grid.timeout",
                "not a number (NaN)",
            ),
            ("grid: {lr: 1e400}\n", 12, "grid.lr", "out of range"),
        ] {
            let e = err(text);
            assert_eq!(
                (e.line, e.column, e.field.as_str()),
                (1, col, field),
                "{text}: {e}"
            );
            assert!(e.msg.contains(needle), "{text}: {e}");
            assert!(!e.msg.contains("null"), "{text}: {e}");
        }
    }

    #[test]
    fn finite_numbers_and_strings_that_look_infinite_still_read() {
        let (d, _) = crate::spec::parse_yaml::<Doc>(
            Path::new("p.yaml"),
            "lr: 1e308\ngrid: {a: 0e9, b: '.inf', c: -0.0}\n".into(),
        )
        .unwrap();
        assert_eq!(d.lr, Some(1e308));
        let g = d.grid.unwrap();
        assert_eq!(g["a"], serde_json::json!(0.0));
        assert_eq!(g["b"], serde_json::json!(".inf"));
    }
}
