//! A task's parameters as the compact JSON text of their value ([`Params`]).
//!
//! A planned task holds its parameters for the whole run, and a `serde_json::Value` tree
//! costs far more than its text: every map is a B-tree node of several hundred bytes and
//! every key a heap string. The paper grid's score table alone (one layout entry per
//! training, 15,120 of them) was 31 MB as a tree and is about 3 MB as text. Keys
//! hash the canonical encoding of the value ([`crate::canon`]), which the text parses
//! back to exactly (sorted maps, floats that round-trip), so no key changes; stages
//! decode their typed parameters from the text.

use std::fmt;
use std::ops::Deref;
use std::sync::{Arc, OnceLock};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::Value;
use serde_json::value::RawValue;

/// Canonical parameters, shared: cloning is a reference count (the tasks of one
/// [`crate::TaskTemplate`] hold one copy). Serialises as the value it holds, so a
/// fingerprint's JSON is what it was when it held the value itself.
#[derive(Clone)]
pub struct Params(Arc<Inner>);

struct Inner {
    /// `serde_json::to_string` of the value: compact, maps sorted.
    text: Box<RawValue>,
    /// The tree, parsed at the first [`Deref`] and kept (tests index parameters); the
    /// engine itself reads the text.
    tree: OnceLock<Value>,
}

impl Params {
    /// The parameters whose value is `value`.
    pub fn new(value: &Value) -> Params {
        // A `Value` always serialises (its map keys are strings), and the text it gives
        // is valid JSON.
        Params::from_text(serde_json::to_string(value).unwrap_or_else(|_| "null".to_string()))
    }

    /// The parameters whose compact, sorted JSON text (`serde_json::to_string` of their
    /// value) is `text`, as [`Params::new`] and `canon_ser` write it.
    pub(crate) fn from_text(text: String) -> Params {
        let text = RawValue::from_string(text)
            .unwrap_or_else(|_| RawValue::from_string("null".into()).expect("valid JSON"));
        Params(Arc::new(Inner {
            text,
            tree: OnceLock::new(),
        }))
    }

    /// The compact JSON text.
    pub fn text(&self) -> &str {
        self.0.text.get()
    }

    /// The value, parsed afresh (not kept).
    pub fn value(&self) -> Value {
        match self.0.tree.get() {
            Some(v) => v.clone(),
            None => serde_json::from_str(self.text()).unwrap_or(Value::Null),
        }
    }

    /// The parameters as a kind's typed parameters.
    pub fn decode<T: DeserializeOwned>(&self) -> serde_json::Result<T> {
        serde_json::from_str(self.text())
    }

    /// Whether both are the very same shared copy.
    pub fn ptr_eq(a: &Params, b: &Params) -> bool {
        Arc::ptr_eq(&a.0, &b.0)
    }

    /// The address of the shared copy: equal for the tasks of one template.
    pub fn as_ptr(&self) -> *const () {
        Arc::as_ptr(&self.0).cast()
    }
}

impl From<Value> for Params {
    fn from(value: Value) -> Params {
        Params::new(&value)
    }
}

impl From<&Value> for Params {
    fn from(value: &Value) -> Params {
        Params::new(value)
    }
}

/// The value as a tree, parsed once and then kept with the parameters: for tests and
/// readers of a few tasks. Code that visits every task reads [`Params::text`] or
/// [`Params::decode`] instead.
impl Deref for Params {
    type Target = Value;
    fn deref(&self) -> &Value {
        self.0
            .tree
            .get_or_init(|| serde_json::from_str(self.text()).unwrap_or(Value::Null))
    }
}

impl PartialEq for Params {
    fn eq(&self, other: &Params) -> bool {
        Params::ptr_eq(self, other) || self.text() == other.text()
    }
}

impl fmt::Debug for Params {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.text())
    }
}

impl Serialize for Params {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.text.serialize(s)
    }
}

impl<'de> Deserialize<'de> for Params {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Params, D::Error> {
        // Through the tree, so the text is compact and sorted whatever the input's layout.
        Value::deserialize(d).map(Params::from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_text_parses_back_to_the_value_and_its_canonical_bytes() {
        let v = json!({"z": [1, -0.0, 2.5, 1e-300, 0.1, "s\"q"], "a": {"y": null, "b": true},
                       "m": -7, "u": u64::MAX, "f": 20.0});
        let p = Params::from(v.clone());
        assert_eq!(p.value(), v);
        assert_eq!(*p, v);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        crate::canon::encode(&v, &mut a);
        crate::canon::encode(&p.value(), &mut b);
        assert_eq!(a, b);
        assert_eq!(p.text(), serde_json::to_string(&v).unwrap());
    }

    #[test]
    fn serialises_as_the_value_and_decodes_typed() {
        let v = json!({"epochs": 20, "hidden": [64, 64], "rate": 0.001});
        let p = Params::from(v.clone());
        assert_eq!(
            serde_json::to_string(&json!({"p": p.clone()})).unwrap(),
            serde_json::to_string(&json!({"p": v})).unwrap()
        );
        #[derive(Deserialize, PartialEq, Debug)]
        #[serde(deny_unknown_fields)]
        struct T {
            epochs: usize,
            hidden: Vec<usize>,
            rate: f64,
        }
        assert_eq!(
            p.decode::<T>().unwrap(),
            T {
                epochs: 20,
                hidden: vec![64, 64],
                rate: 0.001
            }
        );
        let back: Params =
            serde_json::from_str(" { \"rate\":0.001, \"epochs\" :20, \"hidden\":[64,64]}").unwrap();
        assert_eq!(back, p);
        assert!(!Params::ptr_eq(&back, &p));
        assert!(Params::ptr_eq(&p.clone(), &p));
    }
}
