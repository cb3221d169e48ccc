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

    /// Small deterministic generator of nested values, so the property below runs over many
    /// shapes without a proptest dependency.
    fn value(seed: &mut u64, depth: u32) -> Value {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let r = *seed >> 33;
        match (r % 7, depth) {
            (0, _) => Value::Null,
            (1, _) => json!(r.is_multiple_of(2)),
            (2, _) => json!((r % 1000) as i64 - 500),
            (3, _) => json!((r % 1000) as f64 / 7.0),
            (4, _) => json!(format!("s{}", r % 50)),
            (5, d) if d < 3 => Value::Array((0..r % 4).map(|_| value(seed, d + 1)).collect()),
            (_, d) if d < 3 => Value::Object(
                (0..r % 4)
                    .map(|i| (format!("k{}", (r + i) % 9), value(seed, d + 1)))
                    .collect(),
            ),
            _ => json!(r),
        }
    }

    #[test]
    fn encoding_is_injective_on_generated_values_and_survives_json_round_trip() {
        let mut seen = std::collections::HashMap::new();
        let mut seed = 42;
        for _ in 0..3000 {
            let v = value(&mut seed, 0);
            let bytes = to_bytes(&v);
            let back: Value = serde_json::from_str(&serde_json::to_string(&v).unwrap()).unwrap();
            assert_eq!(
                to_bytes(&back),
                bytes,
                "round trip changed the encoding of {v}"
            );
            if let Some(prev) = seen.insert(bytes, v.clone()) {
                assert_eq!(prev, v, "two values share an encoding");
            }
        }
    }
}
