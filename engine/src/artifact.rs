//! What a task's output is as bytes. A kind names its output type
//! ([`crate::TaskKind::Output`]); the engine encodes it after the stage returns and decodes
//! it for every consumer, so no stage writes or parses another's bytes by hand.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::StageError;

/// A value a task produces, and how it is stored. Encoding must be deterministic: the
/// same value gives the same bytes on every machine (the cache and `flow verify` compare
/// bytes, and results files are byte-identical across `--jobs` and executors).
pub trait Artifact: Sized + Send + Sync + 'static {
    /// The stored bytes.
    fn encode(&self) -> Result<Vec<u8>, StageError>;
    /// The value back from stored bytes.
    fn decode(bytes: &[u8]) -> Result<Self, StageError>;
}

/// Marks a type whose artifact is its JSON (`serde_json`: floats round-trip exactly, maps
/// keep the order their type gives them). Implement it for a stage's output type with an
/// empty `impl Json for T {}`.
pub trait Json: Serialize + DeserializeOwned + Send + Sync + 'static {}

impl<T: Json> Artifact for T {
    fn encode(&self) -> Result<Vec<u8>, StageError> {
        serde_json::to_vec(self).map_err(|e| StageError::wrap("encoding artifact", e))
    }
    fn decode(bytes: &[u8]) -> Result<Self, StageError> {
        serde_json::from_slice(bytes)
            .map_err(|e| StageError::wrap(format!("decoding {}", std::any::type_name::<T>()), e))
    }
}

/// A JSON tree, for kinds whose output has no schema of its own (tests, tools).
impl Json for serde_json::Value {}

/// An artifact that is raw bytes, stored as they are: a file that entered the cache from
/// outside (a CSV dataset, a user's script).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Bytes(pub Vec<u8>);

impl Artifact for Bytes {
    fn encode(&self) -> Result<Vec<u8>, StageError> {
        Ok(self.0.clone())
    }
    fn decode(bytes: &[u8]) -> Result<Self, StageError> {
        Ok(Bytes(bytes.to_vec()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct Point {
        x: f64,
        name: String,
    }
    impl Json for Point {}

    #[test]
    fn json_artifacts_round_trip_exactly_and_bytes_stay_as_they_are() {
        let p = Point {
            x: 0.1 + 0.2,
            name: "a".into(),
        };
        let bytes = p.encode().unwrap();
        assert_eq!(bytes, br#"{"x":0.30000000000000004,"name":"a"}"#);
        assert_eq!(Point::decode(&bytes).unwrap(), p);
        let err = Point::decode(b"{\"x\": 1}").unwrap_err().to_string();
        assert!(err.contains("Point"), "{err}");
        let raw = Bytes(b"\x00not json".to_vec());
        assert_eq!(Bytes::decode(&raw.encode().unwrap()).unwrap(), raw);
    }
}
