use flow_cache::TaskKey;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::params::Params;

/// Everything that determines a task's output, and nothing else.
///
/// `inputs` are positional (a stage reads input 0, input 1, ...), so their order is part of
/// the identity and is not sorted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fingerprint {
    /// Stage kind, e.g. `train`.
    pub stage: String,
    /// The stage implementation's version string; bump it when outputs change.
    pub version: String,
    /// Canonical parameters, as compact JSON text; shared by the tasks of one
    /// [`crate::TaskTemplate`] (an AH pair's trainings on every subset hold one copy).
    pub params: Params,
    /// Keys of the input tasks, in the order the stage reads them.
    pub inputs: Vec<TaskKey>,
}

impl Fingerprint {
    /// A fingerprint.
    pub fn new(
        stage: impl Into<String>,
        version: impl Into<String>,
        params: impl Into<Params>,
        inputs: Vec<TaskKey>,
    ) -> Self {
        Fingerprint {
            stage: stage.into(),
            version: version.into(),
            params: params.into(),
            inputs,
        }
    }

    /// The task key: blake3 over the canonical encoding of all four parts.
    pub fn key(&self) -> TaskKey {
        key_of(
            &prefix(&self.stage, &self.version, &self.params.value()),
            &self.inputs,
        )
    }
}

/// The canonical bytes of a fingerprint's stage, version and parameters, which every task
/// of one template shares.
pub(crate) fn prefix(stage: &str, version: &str, params: &Value) -> Vec<u8> {
    prefix_of_canon(stage, version, &crate::canon::to_bytes(params))
}

/// [`prefix`] from the parameters' canonical bytes ([`crate::canon::encode`]'s).
pub(crate) fn prefix_of_canon(stage: &str, version: &str, canon: &[u8]) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(canon.len() + stage.len() + version.len() + 18);
    crate::canon::encode_str(stage, &mut bytes);
    crate::canon::encode_str(version, &mut bytes);
    bytes.extend_from_slice(canon);
    bytes
}

/// The key of the fingerprint whose [`prefix`] is `prefix`, with `inputs`.
pub(crate) fn key_of(prefix: &[u8], inputs: &[TaskKey]) -> TaskKey {
    let mut h = blake3::Hasher::new();
    h.update(prefix);
    h.update(&(inputs.len() as u64).to_le_bytes());
    for k in inputs {
        h.update(&k.0);
    }
    TaskKey(*h.finalize().as_bytes())
}

/// A planned task: its fingerprint plus presentation (label, AH pair) that is not part of
/// its identity.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSpec {
    /// What determines the output.
    pub fingerprint: Fingerprint,
    /// Readable label, e.g. `train bc{epochs=15} on rrs-3/train`.
    pub label: String,
    /// The id of the AH pair the task belongs to, if exactly one.
    pub ah: Option<String>,
    key: TaskKey,
}

impl TaskSpec {
    /// A task with no AH pair.
    pub fn new(fingerprint: Fingerprint, label: impl Into<String>) -> TaskSpec {
        let key = fingerprint.key();
        TaskSpec::with_key(fingerprint, label, key)
    }

    /// A task whose key its template already computed.
    pub(crate) fn with_key(
        fingerprint: Fingerprint,
        label: impl Into<String>,
        key: TaskKey,
    ) -> TaskSpec {
        debug_assert_eq!(key, fingerprint.key());
        TaskSpec {
            fingerprint,
            label: fitted(label.into()),
            ah: None,
            key,
        }
    }

    /// Sets the AH pair.
    pub fn with_ah(mut self, ah: impl Into<String>) -> TaskSpec {
        self.ah = Some(fitted(ah.into()));
        self
    }

    /// The task key (computed once).
    pub fn key(&self) -> TaskKey {
        self.key
    }

    /// The stage kind.
    pub fn stage(&self) -> &str {
        &self.fingerprint.stage
    }

    /// The index row that lets any process run this task later.
    pub fn to_row(&self) -> flow_cache::TaskRow {
        flow_cache::TaskRow {
            key: self.key,
            stage: self.fingerprint.stage.clone(),
            label: self.label.clone(),
            ah: self.ah.clone(),
            fingerprint: serde_json::to_string(&self.fingerprint).unwrap_or_default(),
        }
    }

    /// Rebuilds a task from its index row.
    pub fn from_row(row: &flow_cache::TaskRow) -> crate::Result<TaskSpec> {
        let fingerprint: Fingerprint =
            serde_json::from_str(&row.fingerprint).map_err(|e| crate::Error::Fingerprint {
                key: row.key.short(),
                msg: e.to_string(),
            })?;
        let spec = TaskSpec {
            key: fingerprint.key(),
            fingerprint,
            label: row.label.clone(),
            ah: row.ah.clone(),
        };
        if spec.key != row.key {
            return Err(crate::Error::Fingerprint {
                key: row.key.short(),
                msg: "does not hash to its key".into(),
            });
        }
        Ok(spec)
    }
}

/// `s` without spare capacity: a plan holds a label per task for the whole run, and
/// `format!` leaves up to half of a label's allocation unused.
fn fitted(mut s: String) -> String {
    s.shrink_to_fit();
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn every_part_changes_the_key() {
        let base = Fingerprint::new("train", "1", json!({"a": 1}), vec![TaskKey::of(b"x")]);
        let k = base.key();
        let mut f = base.clone();
        f.stage = "eval".into();
        assert_ne!(f.key(), k);
        let mut f = base.clone();
        f.version = "2".into();
        assert_ne!(f.key(), k);
        let mut f = base.clone();
        f.params = json!({"a": 2}).into();
        assert_ne!(f.key(), k);
        let mut f = base.clone();
        f.inputs = vec![TaskKey::of(b"y")];
        assert_ne!(f.key(), k);
        assert_eq!(base.clone().key(), k);
    }

    #[test]
    fn row_round_trip() {
        let t =
            TaskSpec::new(Fingerprint::new("s", "1", json!([1, 2.5]), vec![]), "l").with_ah("ah1");
        assert_eq!(TaskSpec::from_row(&t.to_row()).unwrap(), t);
    }
}

#[cfg(test)]
mod pinned {
    use super::*;
    use serde_json::json;

    /// Keys are what every user's cache is indexed by: a change to the canonical encoding
    /// or to how the four parts are joined would silently recompute everything. This pins
    /// one key, with nested maps out of order, floats, -0, integers, strings and inputs.
    #[test]
    fn a_known_fingerprint_keeps_its_key() {
        let f = Fingerprint::new(
            "train",
            "1+bc.2",
            json!({"z": [1, -0.0, 2.5, "s"], "a": {"y": null, "b": true}, "m": -7}),
            vec![TaskKey::of(b"x"), TaskKey::of(b"y")],
        );
        assert_eq!(
            f.key().to_hex(),
            "c3aee3cb15371a0e2b6e0a0ab613808c69618e11286cbdf4dd4b741bce918b76"
        );
    }
}
