use std::fmt;
use std::str::FromStr;

use crate::error::Error;

macro_rules! digest_newtype {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub struct $name(pub [u8; 32]);

        impl $name {
            /// Lowercase hex, 64 digits.
            pub fn to_hex(&self) -> String {
                blake3::Hash::from_bytes(self.0).to_hex().to_string()
            }

            /// The first 12 hex digits, for labels and logs.
            pub fn short(&self) -> String {
                self.to_hex()[..12].to_string()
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
                blake3::Hash::from_hex(s).map(|h| Self(*h.as_bytes())).map_err(|_| Error::BadKey(s.to_string()))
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
    fn hex_round_trip() {
        let k = TaskKey::of(b"x");
        assert_eq!(k.to_hex().parse::<TaskKey>().unwrap(), k);
        assert_eq!(k.short().len(), 12);
        assert!("zz".parse::<TaskKey>().is_err());
        let j = serde_json::to_string(&k).unwrap();
        assert_eq!(serde_json::from_str::<TaskKey>(&j).unwrap(), k);
    }
}
