use std::collections::{HashMap, HashSet};
use std::fmt;
use std::hash::{BuildHasherDefault, Hasher};
use std::str::FromStr;

use crate::error::Error;

macro_rules! digest_newtype {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
        pub struct $name(pub [u8; 32]);

        /// The first 8 bytes: a blake3 digest is uniform already, and the engine's maps of
        /// 55,620 keys hashed all 32 bytes and a length through SipHash at every lookup.
        impl std::hash::Hash for $name {
            fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
                let mut head = [0u8; 8];
                head.copy_from_slice(&self.0[..8]);
                state.write_u64(u64::from_le_bytes(head));
            }
        }

        impl $name {
            /// Lowercase hex, 64 digits.
            pub fn to_hex(&self) -> String {
                blake3::Hash::from_bytes(self.0).to_hex().to_string()
            }

            /// The first 12 hex digits, for labels and logs.
            pub fn short(&self) -> String {
                blake3::Hash::from_bytes(self.0).to_hex()[..12].to_string()
            }

            /// The first two hex digits: the shard directory.
            pub fn prefix(&self) -> String {
                self.to_hex()[..2].to_string()
            }

            /// The blake3 digest of some bytes.
            pub fn of(bytes: &[u8]) -> Self {
                Self(*blake3::hash(bytes).as_bytes())
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.to_hex())
            }
        }

        impl fmt::Debug for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "{}({})", stringify!($name), self.short())
            }
        }

        impl FromStr for $name {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self, Error> {
                from_hex(s).map(Self).ok_or_else(|| Error::BadKey(s.to_string()))
            }
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(&self.to_hex())
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let s = String::deserialize(d)?;
                s.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}

/// The hasher of [`KeyMap`] and [`KeySet`]: a digest's `Hash` writes one `u64` of uniform
/// bits, which this keeps as the hash. Other writes (never made by a digest) are mixed in
/// FxHash's way, so the type stays a correct `Hasher` for any key.
#[derive(Debug, Default, Clone, Copy)]
pub struct DigestHasher(u64);

impl Hasher for DigestHasher {
    fn write_u64(&mut self, n: u64) {
        // The first write (a digest's only one) is kept as it is.
        self.0 = if self.0 == 0 {
            n
        } else {
            (self.0.rotate_left(5) ^ n).wrapping_mul(FX)
        };
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ u64::from(b)).wrapping_mul(FX);
        }
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

const FX: u64 = 0x517c_c1b7_2722_0a95;

/// A map keyed by task keys (or other digests), hashed by [`DigestHasher`].
pub type KeyMap<K, V> = HashMap<K, V, BuildHasherDefault<DigestHasher>>;
/// A set of task keys (or other digests), hashed by [`DigestHasher`].
pub type KeySet<K> = HashSet<K, BuildHasherDefault<DigestHasher>>;

/// 64 hex digits (either case) as 32 bytes. A rerun's scan parses a few per row of the
/// index (keys, artifacts, checked inline artifacts: about 200,000 for the paper grid):
/// through `blake3::Hash::from_hex` that was 4% of a no-op rerun's CPU, and a digit at a
/// time with a branch per digit 9%. A table and one validity test at the end.
fn from_hex(s: &str) -> Option<[u8; 32]> {
    /// Each byte's digit value, or 0xff if it is not a hex digit.
    const DIGIT: [u8; 256] = {
        let mut t = [0xffu8; 256];
        let mut c = 0;
        while c < 10 {
            t[b'0' as usize + c] = c as u8;
            c += 1;
        }
        let mut c = 0;
        while c < 6 {
            t[b'a' as usize + c] = 10 + c as u8;
            t[b'A' as usize + c] = 10 + c as u8;
            c += 1;
        }
        t
    };
    let b: &[u8; 64] = s.as_bytes().try_into().ok()?;
    let mut out = [0u8; 32];
    let mut bad = 0u8;
    for (o, pair) in out.iter_mut().zip(b.chunks_exact(2)) {
        let (hi, lo) = (DIGIT[pair[0] as usize], DIGIT[pair[1] as usize]);
        bad |= hi | lo;
        *o = (hi << 4) | (lo & 0x0f);
    }
    (bad & 0xf0 == 0).then_some(out)
}

digest_newtype!(
    /// A task's identity: blake3 over its canonical fingerprint.
    TaskKey
);
digest_newtype!(
    /// An artifact's identity: blake3 over its bytes.
    ContentHash
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_digest_hashes_to_its_first_eight_bytes_and_other_writes_still_mix() {
        use std::hash::{BuildHasher, BuildHasherDefault};
        let build = BuildHasherDefault::<DigestHasher>::default();
        let k = TaskKey::of(b"x");
        let head = u64::from_le_bytes(k.0[..8].try_into().unwrap());
        assert_eq!(build.hash_one(k), head);
        assert_ne!(build.hash_one((k, 1u32)), build.hash_one((k, 2u32)));
        assert_ne!(build.hash_one("ab"), build.hash_one("ba"));
        let mut m: KeyMap<TaskKey, u8> = KeyMap::default();
        for i in 0..=255u8 {
            m.insert(TaskKey::of(&[i]), i);
        }
        assert!((0..=255u8).all(|i| m[&TaskKey::of(&[i])] == i));
    }

    #[test]
    fn hex_round_trip() {
        let k = TaskKey::of(b"x");
        assert_eq!(k.to_hex().parse::<TaskKey>().unwrap(), k);
        assert_eq!(k.short().len(), 12);
        assert!("zz".parse::<TaskKey>().is_err());
        assert_eq!(k.to_hex().to_uppercase().parse::<TaskKey>().unwrap(), k);
        let mut bad = k.to_hex();
        bad.replace_range(63.., "g");
        assert!(bad.parse::<TaskKey>().is_err());
        assert!(format!("{}0", k.to_hex()).parse::<TaskKey>().is_err());
        assert!(k.to_hex()[..63].parse::<TaskKey>().is_err());
        // Agrees with blake3's own parser on every digit value.
        for i in 0..=255u8 {
            let h = ContentHash::of(&[i]).to_hex();
            assert_eq!(
                h.parse::<ContentHash>().unwrap().0,
                *blake3::Hash::from_hex(&h).unwrap().as_bytes()
            );
        }
        let j = serde_json::to_string(&k).unwrap();
        assert_eq!(serde_json::from_str::<TaskKey>(&j).unwrap(), k);
        // Every character that is not a hex digit is refused, wherever it stands.
        for c in (0u8..128).map(char::from) {
            for at in [0, 37, 63] {
                let mut s = k.to_hex();
                s.replace_range(at..at + 1, c.encode_utf8(&mut [0; 4]));
                assert_eq!(
                    s.parse::<TaskKey>().is_ok(),
                    c.is_ascii_hexdigit(),
                    "{c:?} at {at}"
                );
            }
        }
        assert!(format!("é{}", &k.to_hex()[2..]).parse::<TaskKey>().is_err());
    }
}
