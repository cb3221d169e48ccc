//! Canonical bytes of a JSON value, the only encoding task keys hash.
//!
//! Maps are written with their keys sorted, strings and containers are length-prefixed and
//! every value carries a type tag, so distinct values never share bytes. Integers and
//! floats are different tags: stages normalise their parameters through typed structs
//! first, so `epochs: 20` always arrives as the same integer. Floats are written as their
//! IEEE-754 bit pattern, with `-0.0` folded into `0.0`.

use serde_json::Value;

/// Appends the canonical encoding of `v` to `out`.
pub fn encode(v: &Value, out: &mut Vec<u8>) {
    match v {
        Value::Null => out.push(b'n'),
        Value::Bool(b) => out.extend_from_slice(if *b { b"t" } else { b"f" }),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                out.push(b'i');
                out.extend_from_slice(&i.to_le_bytes());
            } else if let Some(u) = n.as_u64() {
                out.push(b'u');
                out.extend_from_slice(&u.to_le_bytes());
            } else {
                let f = n.as_f64().unwrap_or(f64::NAN);
                let f = if f == 0.0 { 0.0 } else { f };
                out.push(b'd');
                out.extend_from_slice(&f.to_bits().to_le_bytes());
            }
        }
        Value::String(s) => encode_str(s, out),
        Value::Array(a) => {
            out.push(b'a');
            out.extend_from_slice(&(a.len() as u64).to_le_bytes());
            for x in a {
                encode(x, out);
            }
        }
        Value::Object(m) => {
            out.push(b'o');
            out.extend_from_slice(&(m.len() as u64).to_le_bytes());
            // serde_json's map is usually sorted already; sorting here keeps the bytes the
            // same if a dependency turns on its `preserve_order` feature.
            let mut entries: Vec<(&String, &Value)> = m.iter().collect();
            if !entries.is_sorted_by(|a, b| a.0 <= b.0) {
                entries.sort_unstable_by(|a, b| a.0.cmp(b.0));
            }
            for (k, v) in entries {
                encode_str(k, out);
                encode(v, out);
            }
        }
    }
}

/// A string's encoding (also every map key's).
pub fn encode_str(s: &str, out: &mut Vec<u8>) {
    out.push(b's');
    out.extend_from_slice(&(s.len() as u64).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// Whether two values encode to the same canonical bytes (and so hash alike).
pub fn equal(a: &Value, b: &Value) -> bool {
    to_bytes(a) == to_bytes(b)
}

/// The canonical encoding of `v`.
pub fn to_bytes(v: &Value) -> Vec<u8> {
    let mut out = Vec::new();
    encode(v, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn key_order_does_not_matter_and_types_do() {
        let a: Value = serde_json::from_str(r#"{"b": 1, "a": [1.5, "x"]}"#).unwrap();
        let b: Value = serde_json::from_str(r#"{"a": [1.5, "x"], "b": 1}"#).unwrap();
        assert_eq!(to_bytes(&a), to_bytes(&b));
        assert_ne!(to_bytes(&json!(1)), to_bytes(&json!(1.0)));
        assert_ne!(to_bytes(&json!(["ab"])), to_bytes(&json!(["a", "b"])));
        assert_eq!(to_bytes(&json!(-0.0)), to_bytes(&json!(0.0)));
    }

    use proptest::prelude::*;

    /// Nested JSON values of every kind, floats included (finite: JSON has no others).
    fn value() -> impl Strategy<Value = Value> {
        let leaf = prop_oneof![
            Just(Value::Null),
            any::<bool>().prop_map(Value::from),
            any::<i64>().prop_map(Value::from),
            any::<u64>().prop_map(Value::from),
            (-1e6f64..1e6).prop_map(Value::from),
            // Tag letters: a string that spells another value's encoding is the
            // collision an unprefixed encoding would have.
            "[snt]{0,3}".prop_map(Value::from),
        ];
        leaf.prop_recursive(3, 24, 4, |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
                prop::collection::btree_map("[sn]{1,2}", inner, 0..4)
                    .prop_map(|m| Value::Object(m.into_iter().collect())),
            ]
        })
    }

    /// Arrays of a few very short strings of tag letters: few enough that a case draws
    /// pairs like `["n", "st"]` and `["ns", "t"]`, which only the length prefixes tell
    /// apart.
    fn short_strings() -> impl Strategy<Value = Value> {
        prop::collection::vec("[snt]{0,2}", 0..3).prop_map(Value::from)
    }

    /// A map's keys written in the given order, as text (what a YAML file or a struct's
    /// serialisation hands over).
    fn object_text(pairs: &[(String, Value)]) -> String {
        let fields: Vec<String> = pairs
            .iter()
            .map(|(k, v)| format!("{}:{v}", Value::from(k.as_str())))
            .collect();
        format!("{{{}}}", fields.join(","))
    }

    proptest! {
        /// Writing a value as JSON and reading it back keeps its encoding (floats
        /// round-trip exactly), and distinct values never share an encoding (up to -0.0,
        /// which keys treat as 0.0). Many small values per case, over small alphabets, so
        /// near-collisions (`["ab"]` and `["a", "b"]`) are common.
        #[test]
        fn encoding_survives_json_and_is_injective(
            vs in prop::collection::vec(prop_oneof![value(), short_strings()], 2..60)
        ) {
            let mut seen = std::collections::HashMap::new();
            for v in vs {
                let text = v.to_string();
                let back: Value = serde_json::from_str(&text).unwrap();
                prop_assert_eq!(to_bytes(&back), to_bytes(&v));
                let plain = text.replace("-0.0", "0.0");
                if let Some(prev) = seen.insert(to_bytes(&v), plain.clone()) {
                    prop_assert_eq!(prev, plain, "two values share an encoding");
                }
            }
        }

        /// A fingerprint's key does not depend on the order its parameters' keys were
        /// written in.
        #[test]
        fn fingerprints_ignore_map_order(
            pairs in prop::collection::btree_map("[a-h]{1,3}", value(), 0..6),
            seed in any::<u64>(),
        ) {
            let mut pairs: Vec<(String, Value)> = pairs.into_iter().collect();
            let forward: Value = serde_json::from_str(&object_text(&pairs)).unwrap();
            // A seeded shuffle of the same pairs.
            let mut s = seed;
            for i in (1..pairs.len()).rev() {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                pairs.swap(i, (s >> 33) as usize % (i + 1));
            }
            let shuffled: Value = serde_json::from_str(&object_text(&pairs)).unwrap();
            let key = |v: Value| crate::Fingerprint::new("k", "1", v, vec![]).key();
            prop_assert_eq!(key(forward), key(shuffled));
        }
    }
}
