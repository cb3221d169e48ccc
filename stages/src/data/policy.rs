use serde::{Deserialize, Serialize};

/// Why a policy could not answer.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The observation index is outside the table.
    #[error("observation {obs} outside the policy table of {n_obs} observations")]
    ObsOutOfRange {
        /// The index asked for.
        obs: u32,
        /// Rows in the table.
        n_obs: usize,
    },
    /// Features of the wrong length were given to a network policy.
    #[error("network policy expects {expected} features, got {got}")]
    FeatureShape {
        /// Input width of the first layer.
        expected: usize,
        /// Features given.
        got: usize,
    },
    /// The policy is internally inconsistent (table size, layer shapes, probabilities).
    #[error("invalid policy: {0}")]
    Invalid(String),
}

/// Activation after a hidden layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// max(0, x)
    Relu,
    /// tanh-approximated GELU
    Gelu,
}

/// A dense layer stored as plain data: `w` is row-major `(out, inp)`, `b` has length `out`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DenseLayer {
    /// Input width.
    pub inp: usize,
    /// Output width.
    pub out: usize,
    /// Row-major weights, `out * inp` values.
    pub w: Vec<f64>,
    /// Biases, `out` values.
    pub b: Vec<f64>,
}

/// A softmax policy network as plain data, so the artifact format does not depend on the
/// training code: hidden layers use `activation`, the last layer gives logits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetworkPolicy {
    /// Layers from input to logits.
    pub layers: Vec<DenseLayer>,
    /// Activation between layers.
    pub activation: Activation,
    /// Softmax temperature applied to the logits (1.0 = none).
    pub temperature: f64,
}

/// A trained policy: action probabilities for any observation.
///
/// Tabular domains always store a [`Policy::Table`] (networks are tabulated over every
/// observation after training), so the exact true value and the estimators read the same
/// numbers. Continuous domains (TutorBot) store a [`Policy::Network`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// Row-major `(n_obs, n_actions)` probabilities; each row sums to 1.
    Table {
        /// Rows.
        n_obs: usize,
        /// Columns.
        n_actions: usize,
        /// `n_obs * n_actions` probabilities.
        probs: Vec<f64>,
    },
    /// A softmax network over the step's features.
    Network(NetworkPolicy),
}

impl Policy {
    /// The uniform policy over a table.
    pub fn uniform_table(n_obs: usize, n_actions: usize) -> Policy {
        Policy::Table {
            n_obs,
            n_actions,
            probs: vec![1.0 / n_actions as f64; n_obs * n_actions],
        }
    }

    /// Writes the action probabilities at an observation into `out` (length `n_actions`).
    /// Tables read row `obs`; networks read `features`.
    pub fn probs_into(
        &self,
        obs: u32,
        features: &[f64],
        out: &mut [f64],
    ) -> Result<(), PolicyError> {
        match self {
            Policy::Table {
                n_obs,
                n_actions,
                probs,
            } => {
                let o = obs as usize;
                if o >= *n_obs {
                    return Err(PolicyError::ObsOutOfRange { obs, n_obs: *n_obs });
                }
                out[..*n_actions].copy_from_slice(&probs[o * n_actions..(o + 1) * n_actions]);
                Ok(())
            }
            Policy::Network(net) => net.probs_into(features, out),
        }
    }

    /// The action probabilities at an observation, allocated.
    pub fn probs(
        &self,
        obs: u32,
        features: &[f64],
        n_actions: usize,
    ) -> Result<Vec<f64>, PolicyError> {
        let mut out = vec![0.0; n_actions];
        self.probs_into(obs, features, &mut out)?;
        Ok(out)
    }

    /// Checks shapes and that every row is a probability distribution (within 1e-6).
    pub fn validate(&self, n_actions: usize) -> Result<(), PolicyError> {
        match self {
            Policy::Table {
                n_obs,
                n_actions: na,
                probs,
            } => {
                if *na != n_actions {
                    return Err(PolicyError::Invalid(format!(
                        "table has {na} actions, domain has {n_actions}"
                    )));
                }
                if probs.len() != n_obs * na {
                    return Err(PolicyError::Invalid(format!(
                        "table holds {} values, expected {n_obs} x {na}",
                        probs.len()
                    )));
                }
                for (o, row) in probs.chunks(*na).enumerate() {
                    let sum: f64 = row.iter().sum();
                    if row.iter().any(|p| !p.is_finite() || *p < 0.0) || (sum - 1.0).abs() > 1e-6 {
                        return Err(PolicyError::Invalid(format!(
                            "row {o} is not a probability distribution (sums to {sum})"
                        )));
                    }
                }
                Ok(())
            }
            Policy::Network(net) => net.validate(n_actions),
        }
    }
}

impl NetworkPolicy {
    fn validate(&self, n_actions: usize) -> Result<(), PolicyError> {
        let Some(last) = self.layers.last() else {
            return Err(PolicyError::Invalid("network has no layers".into()));
        };
        if last.out != n_actions {
            return Err(PolicyError::Invalid(format!(
                "network gives {} logits for {n_actions} actions",
                last.out
            )));
        }
        for (i, l) in self.layers.iter().enumerate() {
            if l.w.len() != l.inp * l.out || l.b.len() != l.out {
                return Err(PolicyError::Invalid(format!(
                    "layer {i} has inconsistent shapes"
                )));
            }
            if i > 0 && self.layers[i - 1].out != l.inp {
                return Err(PolicyError::Invalid(format!(
                    "layer {i} input does not match layer {}",
                    i - 1
                )));
            }
        }
        Ok(())
    }

    /// Forward pass to probabilities. Allocates two small buffers; the training code uses
    /// its own allocation-free path.
    pub fn probs_into(&self, features: &[f64], out: &mut [f64]) -> Result<(), PolicyError> {
        let first = self
            .layers
            .first()
            .ok_or_else(|| PolicyError::Invalid("network has no layers".into()))?;
        if features.len() != first.inp {
            return Err(PolicyError::FeatureShape {
                expected: first.inp,
                got: features.len(),
            });
        }
        let mut x = features.to_vec();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            let mut y = l.b.clone();
            for (o, yo) in y.iter_mut().enumerate() {
                let row = &l.w[o * l.inp..(o + 1) * l.inp];
                *yo += row.iter().zip(&x).map(|(w, v)| w * v).sum::<f64>();
            }
            if i < last {
                for v in &mut y {
                    *v = match self.activation {
                        Activation::Relu => v.max(0.0),
                        Activation::Gelu => gelu(*v),
                    };
                }
            }
            x = y;
        }
        let t = if self.temperature > 0.0 {
            self.temperature
        } else {
            1.0
        };
        let max = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let mut sum = 0.0;
        for (o, v) in out.iter_mut().zip(&x) {
            *o = ((v - max) / t).exp();
            sum += *o;
        }
        for o in out.iter_mut() {
            *o /= sum;
        }
        Ok(())
    }
}

/// tanh approximation of GELU, the one the training code differentiates.
pub(crate) fn gelu(x: f64) -> f64 {
    const C: f64 = 0.797_884_560_802_865_4; // sqrt(2/pi)
    0.5 * x * (1.0 + (C * (x + 0.044_715 * x * x * x)).tanh())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_rows_are_read_and_validated() {
        let p = Policy::uniform_table(3, 2);
        assert_eq!(p.probs(2, &[], 2).unwrap(), vec![0.5, 0.5]);
        assert!(p.probs(3, &[], 2).is_err());
        p.validate(2).unwrap();
        let bad = Policy::Table {
            n_obs: 1,
            n_actions: 2,
            probs: vec![0.7, 0.7],
        };
        assert!(bad.validate(2).is_err());
    }

    #[test]
    fn network_gives_softmax() {
        let net = NetworkPolicy {
            layers: vec![DenseLayer {
                inp: 1,
                out: 2,
                w: vec![1.0, -1.0],
                b: vec![0.0, 0.0],
            }],
            activation: Activation::Relu,
            temperature: 1.0,
        };
        let p = Policy::Network(net);
        let v = p.probs(0, &[1.0], 2).unwrap();
        assert!((v[0] - 1.0 / (1.0 + (-2.0f64).exp())).abs() < 1e-12);
        p.validate(2).unwrap();
    }
}
