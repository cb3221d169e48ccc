//! A task's parameters straight to their canonical bytes and compact text, without the
//! `serde_json::Value` tree between.
//!
//! [`crate::TaskKind::template`] needs both: the canonical encoding ([`crate::canon`]) for
//! the key and the sorted compact JSON for [`crate::params::Params`]. Through the tree, the
//! paper grid's score table (one parameter object listing all 15,660 trainings) cost about
//! a third of planning it: building the tree, writing it twice and freeing it. This
//! serializer writes both encodings in one pass, sorting each map's entries at its end.
//!
//! It must give exactly the bytes and text `canon::encode(&to_value(v))` and
//! `to_string(&to_value(v))` give, or keys change. So it takes on only what it can write
//! exactly as the tree would (integers up to 64 bits, `f64`, strings, options, sequences,
//! maps keyed by strings or integers, structs and enums) and answers `None` for anything
//! else (`f32`, 128-bit integers, bytes, serde_json's private types), which the caller
//! then writes through the tree. Debug builds check every template against the tree.

use serde::ser::{self, Serialize};

/// Both encodings of one value.
pub(crate) struct Encoded {
    /// [`crate::canon::encode`]'s bytes.
    pub canon: Vec<u8>,
    /// `serde_json::to_string` of the value's tree: compact, maps sorted.
    pub text: String,
}

/// Both encodings of `v`, or `None` for a value this writer leaves to the tree.
pub(crate) fn encode<T: Serialize + ?Sized>(v: &T) -> Option<Encoded> {
    let mut w = Writer::default();
    v.serialize(&mut w).ok()?;
    Some(Encoded {
        canon: w.canon,
        text: String::from_utf8(w.text).ok()?,
    })
}

/// A construct the writer leaves to the tree, or the value's own serialisation error
/// (which the tree then reports in its words).
#[derive(Debug)]
pub(crate) struct Unsupported;

impl std::fmt::Display for Unsupported {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("left to serde_json's tree")
    }
}

impl std::error::Error for Unsupported {}

impl ser::Error for Unsupported {
    fn custom<M: std::fmt::Display>(_: M) -> Self {
        Unsupported
    }
}

type Result<T = ()> = std::result::Result<T, Unsupported>;

#[derive(Default)]
struct Writer {
    canon: Vec<u8>,
    text: Vec<u8>,
    /// The entries of every map still open, innermost last.
    entries: Vec<Entry>,
    /// Reused while a map's entries are put in order.
    scratch: Vec<u8>,
}

impl Writer {
    fn null(&mut self) {
        self.canon.push(b'n');
        self.text.extend_from_slice(b"null");
    }

    fn int(&mut self, i: i64) {
        self.canon.push(b'i');
        self.canon.extend_from_slice(&i.to_le_bytes());
        let _ = serde_json::to_writer(&mut self.text, &i);
    }

    fn uint(&mut self, u: u64) {
        // The tree's number answers `as_i64` for every u64 up to i64::MAX.
        match i64::try_from(u) {
            Ok(i) => self.int(i),
            Err(_) => {
                self.canon.push(b'u');
                self.canon.extend_from_slice(&u.to_le_bytes());
                let _ = serde_json::to_writer(&mut self.text, &u);
            }
        }
    }

    fn str(&mut self, s: &str) {
        crate::canon::encode_str(s, &mut self.canon);
        json_str(s, &mut self.text);
    }

    /// Opens `{"<variant>": ...}`, the tree's form of an enum variant with content.
    fn open_variant(&mut self, variant: &str) {
        self.canon.push(b'o');
        self.canon.extend_from_slice(&1u64.to_le_bytes());
        crate::canon::encode_str(variant, &mut self.canon);
        self.text.push(b'{');
        json_str(variant, &mut self.text);
        self.text.push(b':');
    }

    fn open_seq(&mut self) -> Seq {
        self.canon.push(b'a');
        let len_at = self.canon.len();
        self.canon.extend_from_slice(&0u64.to_le_bytes());
        self.text.push(b'[');
        Seq { len_at, len: 0 }
    }

    fn open_map(&mut self) -> Map {
        self.canon.push(b'o');
        let count_at = self.canon.len();
        self.canon.extend_from_slice(&0u64.to_le_bytes());
        self.text.push(b'{');
        Map {
            count_at,
            text_at: self.text.len(),
            first: self.entries.len(),
            key: None,
        }
    }
}

/// A string as serde_json writes it (its escapes).
fn json_str(s: &str, out: &mut Vec<u8>) {
    // Writing to a Vec cannot fail, and a &str always serialises.
    let _ = serde_json::to_writer(&mut *out, s);
}

struct Seq {
    len_at: usize,
    len: u64,
}

/// An open object. Its entries are written as they arrive (key and value, in both
/// encodings) and noted on the writer's stack; at the end they are put in the tree's
/// order if they are not in it already.
struct Map {
    /// Where the entry count goes in the canonical bytes.
    count_at: usize,
    /// Where the entries' text starts (after `{`).
    text_at: usize,
    /// This map's first entry on [`Writer::entries`].
    first: usize,
    key: Option<String>,
}

/// One entry of an open map: its key, and its spans (key and value) in both buffers; the
/// text span leaves out the comma before it.
struct Entry {
    key: std::borrow::Cow<'static, str>,
    canon: std::ops::Range<usize>,
    text: std::ops::Range<usize>,
}

impl Map {
    fn value<T: Serialize + ?Sized>(
        &mut self,
        w: &mut Writer,
        key: std::borrow::Cow<'static, str>,
        v: &T,
    ) -> Result {
        if w.entries.len() > self.first {
            w.text.push(b',');
        }
        let (c, t) = (w.canon.len(), w.text.len());
        crate::canon::encode_str(&key, &mut w.canon);
        json_str(&key, &mut w.text);
        w.text.push(b':');
        v.serialize(&mut *w)?;
        w.entries.push(Entry {
            key,
            canon: c..w.canon.len(),
            text: t..w.text.len(),
        });
        Ok(())
    }

    /// Frames the entries as the object the tree would write: keys sorted, a repeated
    /// key's last value kept (the tree's map insert replaces).
    fn close(self, w: &mut Writer) {
        let Writer {
            canon,
            text,
            entries,
            scratch,
        } = w;
        let mine = &mut entries[self.first..];
        let in_order = mine.windows(2).all(|p| p[0].key < p[1].key);
        if !in_order {
            mine.sort_by(|a, b| a.key.cmp(&b.key));
        }
        let mine = &entries[self.first..];
        let kept = |i: usize| mine.get(i + 1).is_none_or(|next| next.key != mine[i].key);
        let count = (0..mine.len()).filter(|&i| kept(i)).count();
        if !in_order {
            let survivors = || (0..mine.len()).filter(|&i| kept(i)).map(|i| &mine[i]);
            scratch.clear();
            for e in survivors() {
                scratch.extend_from_slice(&canon[e.canon.clone()]);
            }
            canon.truncate(self.count_at + 8);
            canon.extend_from_slice(scratch);
            scratch.clear();
            for (n, e) in survivors().enumerate() {
                if n > 0 {
                    scratch.push(b',');
                }
                scratch.extend_from_slice(&text[e.text.clone()]);
            }
            text.truncate(self.text_at);
            text.extend_from_slice(scratch);
        }
        canon[self.count_at..self.count_at + 8].copy_from_slice(&(count as u64).to_le_bytes());
        text.push(b'}');
        entries.truncate(self.first);
    }
}

/// serde_json's own types (`RawValue`, arbitrary-precision numbers) serialise as structs
/// of these names; the tree treats them specially, so this writer does not.
fn private(name: &str) -> bool {
    name.starts_with("$serde_json::private")
}

impl<'a> ser::Serializer for &'a mut Writer {
    type Ok = ();
    type Error = Unsupported;
    type SerializeSeq = SeqWriter<'a>;
    type SerializeTuple = SeqWriter<'a>;
    type SerializeTupleStruct = SeqWriter<'a>;
    type SerializeTupleVariant = SeqWriter<'a>;
    type SerializeMap = MapWriter<'a>;
    type SerializeStruct = MapWriter<'a>;
    type SerializeStructVariant = MapWriter<'a>;

    fn serialize_bool(self, v: bool) -> Result {
        self.canon.push(if v { b't' } else { b'f' });
        self.text
            .extend_from_slice(if v { b"true" } else { b"false" });
        Ok(())
    }
    fn serialize_i8(self, v: i8) -> Result {
        self.int(v.into());
        Ok(())
    }
    fn serialize_i16(self, v: i16) -> Result {
        self.int(v.into());
        Ok(())
    }
    fn serialize_i32(self, v: i32) -> Result {
        self.int(v.into());
        Ok(())
    }
    fn serialize_i64(self, v: i64) -> Result {
        self.int(v);
        Ok(())
    }
    fn serialize_u8(self, v: u8) -> Result {
        self.uint(v.into());
        Ok(())
    }
    fn serialize_u16(self, v: u16) -> Result {
        self.uint(v.into());
        Ok(())
    }
    fn serialize_u32(self, v: u32) -> Result {
        self.uint(v.into());
        Ok(())
    }
    fn serialize_u64(self, v: u64) -> Result {
        self.uint(v);
        Ok(())
    }
    fn serialize_f32(self, _: f32) -> Result {
        Err(Unsupported)
    }
    fn serialize_f64(self, v: f64) -> Result {
        if !v.is_finite() {
            // The tree holds a NaN or an infinity as null.
            self.null();
            return Ok(());
        }
        let folded = if v == 0.0 { 0.0 } else { v };
        self.canon.push(b'd');
        self.canon
            .extend_from_slice(&folded.to_bits().to_le_bytes());
        // serde_json writes the tree's float through this same path.
        let _ = serde_json::to_writer(&mut self.text, &v);
        Ok(())
    }
    fn serialize_char(self, v: char) -> Result {
        self.str(v.encode_utf8(&mut [0; 4]));
        Ok(())
    }
    fn serialize_str(self, v: &str) -> Result {
        self.str(v);
        Ok(())
    }
    fn serialize_bytes(self, _: &[u8]) -> Result {
        Err(Unsupported)
    }
    fn serialize_none(self) -> Result {
        self.null();
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result {
        self.null();
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result {
        self.null();
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, variant: &'static str) -> Result {
        self.str(variant);
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(self, name: &'static str, v: &T) -> Result {
        if private(name) {
            return Err(Unsupported);
        }
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &T,
    ) -> Result {
        self.open_variant(variant);
        v.serialize(&mut *self)?;
        self.text.push(b'}');
        Ok(())
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<SeqWriter<'a>> {
        let seq = self.open_seq();
        Ok(SeqWriter {
            w: self,
            seq,
            variant: false,
        })
    }
    fn serialize_tuple(self, len: usize) -> Result<SeqWriter<'a>> {
        self.serialize_seq(Some(len))
    }
    fn serialize_tuple_struct(self, _: &'static str, len: usize) -> Result<SeqWriter<'a>> {
        self.serialize_seq(Some(len))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<SeqWriter<'a>> {
        self.open_variant(variant);
        let seq = self.open_seq();
        Ok(SeqWriter {
            w: self,
            seq,
            variant: true,
        })
    }
    fn serialize_map(self, _: Option<usize>) -> Result<MapWriter<'a>> {
        let map = self.open_map();
        Ok(MapWriter {
            w: self,
            map,
            variant: false,
        })
    }
    fn serialize_struct(self, name: &'static str, _: usize) -> Result<MapWriter<'a>> {
        if private(name) {
            return Err(Unsupported);
        }
        self.serialize_map(None)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<MapWriter<'a>> {
        self.open_variant(variant);
        let map = self.open_map();
        Ok(MapWriter {
            w: self,
            map,
            variant: true,
        })
    }
}

pub(crate) struct SeqWriter<'a> {
    w: &'a mut Writer,
    seq: Seq,
    /// Inside a `{"<variant>": ...}` to close.
    variant: bool,
}

impl SeqWriter<'_> {
    fn element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result {
        if self.seq.len > 0 {
            self.w.text.push(b',');
        }
        self.seq.len += 1;
        v.serialize(&mut *self.w)
    }

    fn close(self) -> Result {
        let at = self.seq.len_at;
        self.w.canon[at..at + 8].copy_from_slice(&self.seq.len.to_le_bytes());
        self.w.text.push(b']');
        if self.variant {
            self.w.text.push(b'}');
        }
        Ok(())
    }
}

/// The four sequence traits of serde, one body: each element goes through
/// [`SeqWriter::element`], the end through [`SeqWriter::close`].
macro_rules! seq_traits {
    ($($trait:ident :: $method:ident),*) => {$(
        impl ser::$trait for SeqWriter<'_> {
            type Ok = ();
            type Error = Unsupported;
            fn $method<T: Serialize + ?Sized>(&mut self, v: &T) -> Result {
                self.element(v)
            }
            fn end(self) -> Result {
                self.close()
            }
        }
    )*};
}

seq_traits!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

pub(crate) struct MapWriter<'a> {
    w: &'a mut Writer,
    map: Map,
    /// Inside a `{"<variant>": ...}` to close.
    variant: bool,
}

impl MapWriter<'_> {
    fn close(self) -> Result {
        self.map.close(self.w);
        if self.variant {
            self.w.text.push(b'}');
        }
        Ok(())
    }
}

impl ser::SerializeMap for MapWriter<'_> {
    type Ok = ();
    type Error = Unsupported;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result {
        self.map.key = Some(map_key(key)?);
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, v: &T) -> Result {
        let key = self.map.key.take().ok_or(Unsupported)?;
        self.map.value(self.w, key.into(), v)
    }
    fn end(self) -> Result {
        self.close()
    }
}

/// The two struct traits of serde, one body: a field is a map entry with a static key.
macro_rules! struct_traits {
    ($($trait:ident),*) => {$(
        impl ser::$trait for MapWriter<'_> {
            type Ok = ();
            type Error = Unsupported;
            fn serialize_field<T: Serialize + ?Sized>(
                &mut self,
                key: &'static str,
                v: &T,
            ) -> Result {
                self.map.value(self.w, key.into(), v)
            }
            fn end(self) -> Result {
                self.close()
            }
        }
    )*};
}

struct_traits!(SerializeStruct, SerializeStructVariant);

/// A map key as the tree's key serializer makes it: a string (a unit variant's name, a
/// newtype's string) or an integer's digits; anything else (floats, booleans, structs) is
/// left to the tree. Keys are few (only maps have them, not structs), so they go through
/// the tree's value.
fn map_key<T: Serialize + ?Sized>(key: &T) -> Result<String> {
    match serde_json::to_value(key).map_err(|_| Unsupported)? {
        serde_json::Value::String(s) => Ok(s),
        serde_json::Value::Number(n) if n.is_i64() || n.is_u64() => Ok(n.to_string()),
        _ => Err(Unsupported),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Serialize;
    use serde_json::json;
    use std::collections::{BTreeMap, HashMap};

    /// What the tree gives, for comparison.
    fn through_tree<T: Serialize>(v: &T) -> (Vec<u8>, String) {
        let value = serde_json::to_value(v).unwrap();
        (
            crate::canon::to_bytes(&value),
            serde_json::to_string(&value).unwrap(),
        )
    }

    fn same_as_tree<T: Serialize>(v: &T) {
        let e = encode(v).expect("written without the tree");
        let (canon, text) = through_tree(v);
        assert_eq!(e.text, text);
        assert_eq!(e.canon, canon, "{text}");
    }

    #[derive(Serialize)]
    #[serde(rename_all = "lowercase")]
    enum Role {
        Rrs { split: usize, swap: bool },
        Cv { folds: usize, fold: usize },
        Unit,
        New(i32),
        Pair(u8, String),
    }

    #[derive(Serialize)]
    struct Inner {
        zeta: Option<f64>,
        alpha: Vec<Role>,
        #[serde(skip_serializing_if = "Vec::is_empty")]
        skipped: Vec<u8>,
        #[serde(flatten)]
        extra: BTreeMap<String, i64>,
    }

    #[derive(Serialize)]
    struct Outer {
        name: &'static str,
        inner: Inner,
        by_id: BTreeMap<u32, (bool, char)>,
        hashed: HashMap<String, u64>,
        any: serde_json::Value,
        unit: (),
        nested: Vec<Vec<i8>>,
    }

    #[test]
    fn writes_what_the_tree_writes() {
        let v = Outer {
            name: "a \"quoted\" name\n\u{1}é",
            inner: Inner {
                zeta: Some(-0.0),
                alpha: vec![
                    Role::Rrs {
                        split: 3,
                        swap: true,
                    },
                    Role::Cv { folds: 5, fold: 0 },
                    Role::Unit,
                    Role::New(-7),
                    Role::Pair(255, "x".into()),
                ],
                skipped: vec![],
                extra: [("mid".to_string(), -1), ("zeta".to_string(), 9)].into(),
            },
            by_id: [(10, (true, 'q')), (2, (false, '\u{2028}'))].into(),
            hashed: (0..20).map(|i| (format!("k{i}"), u64::MAX - i)).collect(),
            any: json!({"b": [1.5, 1e300, 2.0, 1e-7, null], "a": {"y": "s", "x": i64::MIN}}),
            unit: (),
            nested: vec![vec![], vec![1, -2]],
        };
        same_as_tree(&v);
        for x in [
            0.1,
            1.0,
            -3.25e-12,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
        ] {
            same_as_tree(&x);
            same_as_tree(&vec![Some(x), None]);
        }
        same_as_tree(&(i64::MAX as u64 + 1));
        same_as_tree(&"plain");
        same_as_tree(&BTreeMap::<String, ()>::new());
    }

    #[test]
    fn leaves_to_the_tree_what_it_cannot_write_exactly() {
        assert!(encode(&1.5f32).is_none());
        assert!(encode(&vec![1u128]).is_none());
        let raw = serde_json::value::RawValue::from_string("{\"b\":1,\"a\":2}".into()).unwrap();
        assert!(encode(&raw).is_none());
        assert!(encode(&BTreeMap::from([(true, 1)])).is_none());
    }
}
