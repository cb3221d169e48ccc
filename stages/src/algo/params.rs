//! An AH pair from its name and (partial) parameter object, its readable id and its
//! canonical parameters: the registry's side of the hyperparameters, the same for every
//! algorithm. What an algorithm's own struct offers is in [`super::hyperparams`].

use super::AlgoConfig;
use crate::error::Result;

impl AlgoConfig {
    /// Builds a complete configuration from an algorithm name and its (partial) parameter
    /// object, filling defaults. An integer `hidden: n` means two layers of width n, as the
    /// paper's BCQ grid writes it. Errors name the offending field.
    pub fn from_params(
        algo: &str,
        params: &serde_json::Map<String, serde_json::Value>,
    ) -> Result<AlgoConfig> {
        let mut params = params.clone();
        for v in params.values_mut() {
            fold_negative_zero(v);
        }
        if let Some(serde_json::Value::Number(n)) = params.get("hidden") {
            let n = n.clone();
            params.insert("hidden".into(), serde_json::json!([n, n]));
        }
        let cfg = AlgoConfig::decode(algo, params)?;
        cfg.check()?;
        Ok(cfg)
    }

    /// The readable id of an AH pair: the algorithm and its non-default parameters, sorted
    /// by name, e.g. `bc{epochs=15,hidden=[32,32]}`. Equal configurations get equal ids.
    /// An algorithm may leave parameters out and add a suffix ([`ID_OMITS`],
    /// [`id_suffix`]): a `command` pair shows a hash of its command line.
    ///
    /// [`ID_OMITS`]: super::Hyperparams::ID_OMITS
    /// [`id_suffix`]: super::Hyperparams::id_suffix
    pub fn id(&self) -> String {
        fn compact(v: &serde_json::Value) -> String {
            match v {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            }
        }
        let params = self.canonical_params();
        let defaults = AlgoConfig::from_params(self.name(), &Default::default())
            .ok()
            .map(|d| d.canonical_params());
        let mut parts = Vec::new();
        if let Some(obj) = params.as_object() {
            for (k, v) in obj {
                if self.id_omits().contains(&k.as_str()) {
                    continue;
                }
                let default = defaults.as_ref().and_then(|d| d.get(k));
                if default != Some(v) {
                    parts.push(format!("{k}={}", compact(v)));
                }
            }
        }
        let mut id = if parts.is_empty() {
            self.name().to_string()
        } else {
            format!("{}{{{}}}", self.name(), parts.join(","))
        };
        id.push_str(&self.id_suffix());
        id
    }

    /// The canonical parameter object (every field, defaults filled), as hashed into keys.
    pub fn canonical_params(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or(serde_json::Value::Null);
        if let Some(o) = v.as_object_mut() {
            o.remove("algo");
        }
        v
    }
}

/// `-0.0` becomes `0.0`: keys already treat them alike, and AH ids must too, or one pair
/// would be ranked twice under two names.
fn fold_negative_zero(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Number(n) if n.as_f64() == Some(0.0) && n.is_f64() => {
            *v = serde_json::json!(0.0);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(fold_negative_zero),
        serde_json::Value::Object(o) => o.values_mut().for_each(fold_negative_zero),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::ALGORITHMS;

    #[test]
    fn bare_algorithm_is_complete_and_canonical() {
        let a = AlgoConfig::from_params("bcq", &Default::default()).unwrap();
        let mut m = serde_json::Map::new();
        m.insert("epochs".into(), serde_json::json!(20));
        let b = AlgoConfig::from_params("bcq", &m).unwrap();
        assert_eq!(a.canonical_params(), b.canonical_params());
        for name in ALGORITHMS.iter().filter(|n| **n != "command") {
            AlgoConfig::from_params(name, &Default::default()).unwrap();
        }
    }

    #[test]
    fn unknown_field_and_range_are_errors() {
        let mut m = serde_json::Map::new();
        m.insert("epoch".into(), serde_json::json!(20));
        let e = AlgoConfig::from_params("bc", &m).unwrap_err().to_string();
        assert!(e.contains("epoch"), "{e}");
        let mut m = serde_json::Map::new();
        m.insert("safety".into(), serde_json::json!(2.0));
        assert!(AlgoConfig::from_params("bc", &m).is_err());
    }

    #[test]
    fn integer_hidden_means_two_layers() {
        let mut m = serde_json::Map::new();
        m.insert("hidden".into(), serde_json::json!(32));
        let AlgoConfig::Bcq(p) = AlgoConfig::from_params("bcq", &m).unwrap() else {
            panic!()
        };
        assert_eq!(p.hidden, vec![32, 32]);
    }
}
