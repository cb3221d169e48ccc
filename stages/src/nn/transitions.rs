//! A dataset flattened into the matrices the training loops read, and seeded minibatch
//! shuffling.

use std::ops::Range;

use ndarray::{Array2, ArrayView2, ArrayViewMut2};
use rand::Rng;

use super::features::{feature_dim, obs_features};
use crate::data::Dataset;
use crate::error::{Error, Result};

/// Every logged transition of a dataset as rows, in trajectory order.
///
/// The network input of a tabular domain is [`obs_features`] of the step's observation
/// (not `Step::features`), so training and tabulation over every observation use the very
/// same encoding; continuous domains use `Step::features`.
#[derive(Debug, Clone)]
pub struct Transitions {
    /// Network inputs, `(n, d)`.
    pub x: Array2<f64>,
    /// Tabular observation index per row (0 for continuous domains).
    pub obs: Vec<u32>,
    /// Logged action per row.
    pub actions: Vec<usize>,
    /// Reward per row.
    pub rewards: Vec<f64>,
    /// Behaviour probabilities, `(n, n_actions)`.
    pub behavior: Array2<f64>,
    /// Row of the next step, `None` when the row ends its trajectory.
    pub next: Vec<Option<usize>>,
    /// Row range of each trajectory.
    pub trajs: Vec<Range<usize>>,
    /// Number of actions.
    pub n_actions: usize,
}

impl Transitions {
    /// Flattens `data`, checking actions, behaviour vectors, observation indices and
    /// feature widths. `algo` names the caller in errors.
    pub fn from_dataset(data: &Dataset, algo: &'static str) -> Result<Transitions> {
        let n = data.transitions();
        if n == 0 {
            return Err(Error::Algo {
                algo,
                msg: "the training set holds no transitions".into(),
            });
        }
        let na = data.n_actions();
        let d = feature_dim(data.domain);
        let n_obs = data.n_obs();
        let mut tr = Transitions {
            x: Array2::zeros((n, d)),
            obs: Vec::with_capacity(n),
            actions: Vec::with_capacity(n),
            rewards: Vec::with_capacity(n),
            behavior: Array2::zeros((n, na)),
            next: Vec::with_capacity(n),
            trajs: Vec::with_capacity(data.trajectories.len()),
            n_actions: na,
        };
        let mut row = 0;
        for t in &data.trajectories {
            if t.steps.is_empty() {
                return Err(Error::Data(format!("trajectory {} has no steps", t.id)));
            }
            let start = row;
            for (k, s) in t.steps.iter().enumerate() {
                if s.action as usize >= na {
                    return Err(Error::Data(format!(
                        "trajectory {}: action {} outside 0..{na}",
                        t.id, s.action
                    )));
                }
                if s.behavior.len() != na {
                    return Err(Error::ShapeMismatch {
                        what: "behaviour probabilities",
                        expected: na.to_string(),
                        got: s.behavior.len().to_string(),
                    });
                }
                let bsum: f64 = s.behavior.iter().sum();
                if s.behavior.iter().any(|p| !p.is_finite() || *p < 0.0) || bsum <= 0.0 {
                    return Err(Error::Data(format!(
                        "trajectory {}: behaviour probabilities {:?} are not a distribution",
                        t.id, s.behavior
                    )));
                }
                match n_obs {
                    Some(no) => {
                        if s.obs as usize >= no {
                            return Err(Error::Data(format!(
                                "trajectory {}: observation {} outside 0..{no}",
                                t.id, s.obs
                            )));
                        }
                        for (dst, v) in
                            tr.x.row_mut(row)
                                .iter_mut()
                                .zip(obs_features(data.domain, s.obs))
                        {
                            *dst = v;
                        }
                    }
                    None => {
                        if s.features.len() != d {
                            return Err(Error::ShapeMismatch {
                                what: "step features",
                                expected: d.to_string(),
                                got: s.features.len().to_string(),
                            });
                        }
                        for (dst, v) in tr.x.row_mut(row).iter_mut().zip(&s.features) {
                            *dst = *v;
                        }
                    }
                }
                for (dst, v) in tr.behavior.row_mut(row).iter_mut().zip(&s.behavior) {
                    *dst = *v;
                }
                tr.obs.push(s.obs);
                tr.actions.push(s.action as usize);
                tr.rewards.push(s.reward);
                tr.next.push((k + 1 < t.steps.len()).then_some(row + 1));
                row += 1;
            }
            tr.trajs.push(start..row);
        }
        Ok(tr)
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are no rows (never, after [`Transitions::from_dataset`]).
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Input width.
    pub fn dim(&self) -> usize {
        self.x.ncols()
    }
}

/// Fisher-Yates shuffle driven by `rng`: the same seed gives the same order.
pub fn shuffle(idx: &mut [usize], rng: &mut impl Rng) {
    for i in (1..idx.len()).rev() {
        let j = rng.random_range(0..=i);
        idx.swap(i, j);
    }
}

/// Copies rows `idx` of `src (m, k)` into the first `idx.len()` rows of `dst (>= len, k)`.
pub fn gather_rows(src: ArrayView2<f64>, idx: &[usize], mut dst: ArrayViewMut2<f64>) {
    debug_assert_eq!(src.ncols(), dst.ncols());
    for (k, &i) in idx.iter().enumerate() {
        dst.row_mut(k).assign(&src.row(i));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{DomainKind, Step, Trajectory};
    use rand::SeedableRng;
    use rand_chacha::ChaCha20Rng;

    fn step(obs: u32, action: u32, reward: f64) -> Step {
        Step {
            obs,
            features: vec![],
            action,
            reward,
            behavior: vec![0.5, 0.5],
            full_state: None,
        }
    }

    #[test]
    fn flattens_trajectories_with_next_links() {
        let data = Dataset {
            domain: DomainKind::Chain,
            trajectories: vec![
                Trajectory {
                    id: 0,
                    steps: vec![step(0, 1, 0.0), step(1, 0, 1.0)],
                },
                Trajectory {
                    id: 1,
                    steps: vec![step(3, 0, -1.0)],
                },
            ],
        };
        let tr = Transitions::from_dataset(&data, "test").unwrap();
        assert_eq!(tr.len(), 3);
        assert_eq!(tr.next, vec![Some(1), None, None]);
        assert_eq!(tr.trajs, vec![0..2, 2..3]);
        assert_eq!(tr.x.row(2).to_vec(), vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        let mut bad = data.clone();
        bad.trajectories[0].steps[0].action = 2;
        assert!(Transitions::from_dataset(&bad, "test").is_err());
        let mut bad = data.clone();
        bad.trajectories[0].steps[0].obs = 6;
        assert!(Transitions::from_dataset(&bad, "test").is_err());
        let mut bad = data.clone();
        bad.trajectories[1].steps[0].behavior = vec![0.0, 0.0];
        assert!(Transitions::from_dataset(&bad, "test").is_err());
        let empty = Dataset {
            domain: DomainKind::Chain,
            trajectories: vec![],
        };
        assert!(Transitions::from_dataset(&empty, "test").is_err());
        let mut bad = data.clone();
        bad.trajectories.push(Trajectory {
            id: 2,
            steps: vec![],
        });
        assert!(Transitions::from_dataset(&bad, "test").is_err());
    }

    #[test]
    fn shuffle_is_a_seeded_permutation() {
        let mut a: Vec<usize> = (0..50).collect();
        let mut b = a.clone();
        shuffle(&mut a, &mut ChaCha20Rng::seed_from_u64(3));
        shuffle(&mut b, &mut ChaCha20Rng::seed_from_u64(3));
        assert_eq!(a, b);
        assert_ne!(a, (0..50).collect::<Vec<_>>());
        a.sort_unstable();
        assert_eq!(a, (0..50).collect::<Vec<_>>());
    }
}
