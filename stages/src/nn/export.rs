//! From a trained [`Mlp`] to the plain-data [`Policy`] artifacts: a [`NetworkPolicy`] for
//! continuous domains, a [`Policy::Table`] over every observation for tabular ones.

use ndarray::{Array2, ArrayView2};

use super::features::{feature_dim, obs_features};
use super::loss::softmax_rows;
use super::mlp::{Dense, Mlp};
use crate::data::{DenseLayer, DomainKind, NetworkPolicy, Policy};
use crate::error::{Error, Result};

impl Mlp {
    /// The network as plain data; `temperature` divides the logits before the softmax.
    pub fn to_network_policy(&self, temperature: f64) -> NetworkPolicy {
        NetworkPolicy {
            layers: self
                .layers
                .iter()
                .map(|d| DenseLayer {
                    inp: d.inp(),
                    out: d.out(),
                    w: d.w.iter().cloned().collect(),
                    b: d.b.to_vec(),
                })
                .collect(),
            activation: self.activation,
            temperature,
        }
    }

    /// Rebuilds a network from plain data (shapes checked).
    pub fn from_network_policy(p: &NetworkPolicy) -> Result<Mlp> {
        let layers = p
            .layers
            .iter()
            .map(|l| {
                let w = Array2::from_shape_vec((l.out, l.inp), l.w.clone()).map_err(|_| {
                    Error::ShapeMismatch {
                        what: "layer weights",
                        expected: format!("{} values", l.out * l.inp),
                        got: format!("{} values", l.w.len()),
                    }
                })?;
                if l.b.len() != l.out {
                    return Err(Error::ShapeMismatch {
                        what: "layer biases",
                        expected: l.out.to_string(),
                        got: l.b.len().to_string(),
                    });
                }
                Ok(Dense {
                    w,
                    b: l.b.clone().into(),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Mlp {
            layers,
            activation: p.activation,
        })
    }
}

/// The feature matrix of every observation of a tabular domain, `(n_obs, feature_dim)`.
pub fn obs_feature_matrix(domain: DomainKind) -> Result<Array2<f64>> {
    let n_obs = domain.n_obs().ok_or_else(|| {
        Error::Data(format!(
            "{} has continuous observations; it cannot be tabulated",
            domain.name()
        ))
    })?;
    let d = feature_dim(domain);
    let mut x = Array2::zeros((n_obs, d));
    for (o, mut row) in x.rows_mut().into_iter().enumerate() {
        for (dst, v) in row.iter_mut().zip(obs_features(domain, o as u32)) {
            *dst = v;
        }
    }
    Ok(x)
}

/// A probability matrix `(n_obs, n_actions)` as a [`Policy::Table`].
pub fn table_policy(probs: Array2<f64>) -> Policy {
    let (n_obs, n_actions) = probs.dim();
    Policy::Table {
        n_obs,
        n_actions,
        probs: probs.iter().cloned().collect(),
    }
}

/// Softmax of `net`'s logits divided by `temperature` at every row of `features`
/// (`(n_obs, inp)` -> `(n_obs, out)`).
pub fn tabulate_probs(
    net: &Mlp,
    features: ArrayView2<f64>,
    temperature: f64,
) -> Result<Array2<f64>> {
    let mut logits = net.predict(features)?;
    if temperature != 1.0 {
        logits.mapv_inplace(|z| z / temperature);
    }
    let mut probs = Array2::zeros(logits.dim());
    softmax_rows(logits.view(), probs.view_mut());
    Ok(probs)
}

/// The softmax policy of `net` tabulated over every observation of a tabular `domain`.
pub fn tabulate(net: &Mlp, domain: DomainKind, temperature: f64) -> Result<Policy> {
    let x = obs_feature_matrix(domain)?;
    Ok(table_policy(tabulate_probs(net, x.view(), temperature)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Activation;
    use rand::SeedableRng;
    use rand_chacha::ChaCha20Rng;

    #[test]
    fn export_matches_training_forward_pass() {
        for act in [Activation::Relu, Activation::Gelu] {
            let mut rng = ChaCha20Rng::seed_from_u64(11);
            let mut net = Mlp::new(6, &[8, 8], 8, act, &mut rng);
            for w in net.layers[2].w.iter_mut() {
                *w *= 50.0;
            }
            let table = tabulate(&net, DomainKind::SepsisPomdp, 0.5).unwrap();
            table.validate(8).unwrap();
            let plain = Policy::Network(net.to_network_policy(0.5));
            plain.validate(8).unwrap();
            for o in [0u32, 17, 100, 143] {
                let f = obs_features(DomainKind::SepsisPomdp, o);
                let a = table.probs(o, &f, 8).unwrap();
                let b = plain.probs(o, &f, 8).unwrap();
                for (x, y) in a.iter().zip(&b) {
                    assert!((x - y).abs() < 1e-12, "{act:?} obs {o}: {x} vs {y}");
                }
            }
            let Policy::Network(np) = plain else { panic!() };
            assert_eq!(Mlp::from_network_policy(&np).unwrap(), net);
        }
        assert!(
            tabulate(
                &Mlp::new(
                    4,
                    &[4],
                    3,
                    Activation::Relu,
                    &mut ChaCha20Rng::seed_from_u64(0)
                ),
                DomainKind::Tutorbot,
                1.0
            )
            .is_err()
        );
    }
}
