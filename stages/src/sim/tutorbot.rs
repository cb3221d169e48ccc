//! TutorBot, the student simulator of the SSR paper (FACTS.md section 3; authors'
//! `envs/tutorbot/tutor_env.py`).
//!
//! Observation features `[pre, anxiety, thinking, last_step]`, `Step.obs = 0`, 3 actions
//! (encourage, hint, guided prompt). The only non-zero reward is the last step's.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;
use rayon::prelude::*;

use crate::data::categorical::draw;
use crate::data::{
    Activation, Dataset, DenseLayer, DomainKind, NetworkPolicy, Policy, Step, Trajectory,
};
use crate::error::{Error, Result};

/// Number of actions.
pub const N_ACTIONS: usize = 3;
/// Number of observation features.
pub const N_FEATURES: usize = 4;
/// Probability of a "high" (pre-test 5..=8) student.
const P_HIGH: f64 = 0.35;
const PRE_HIGH: [f64; 4] = [
    0.1,
    0.216_666_666_666_666_67,
    0.216_666_666_666_666_67,
    0.466_666_666_666_666_7,
];
const PRE_LOW: [f64; 5] = [
    0.036_036_036_036_036_036,
    0.081_081_081_081_081_09,
    0.207_207_207_207_207_2,
    0.342_342_342_342_342_34,
    0.333_333_333_333_333_3,
];
const HIGH_REWARD: [f64; 4] = [2.17, 1.75, 0.91, 0.0];
const HIGH_SD: [f64; 4] = [0.5, 0.5, 0.44, 0.0];
const RL_IMPROVE: [f64; 5] = [3.0, 2.11, 2.13, 2.39, 1.89];
const BASE_IMPROVE: [f64; 5] = [0.67, 0.86, 1.24, 1.67, 1.65];
const ANNOYANCE: f64 = 0.15;
const ANXIETY_COEFF: [f64; 4] = [0.0, -0.05, -0.2, -0.5];
const THINKING_COEFF: [f64; 4] = [0.5, 0.3, 0.2, 0.0];
const JITTER: [f64; 3] = [-0.1, 0.0, 0.1];

/// One simulated student.
#[derive(Debug, Clone)]
pub struct Student {
    /// Pre-test score 0..=8.
    pub pre: u8,
    /// Anxiety (clipped to [-1, 0] after the first step).
    pub anxiety: f64,
    /// Thinking (clipped to [0, 1] after the first step).
    pub thinking: f64,
    /// Episode length `T` (2..=8).
    pub length: usize,
    /// Steps taken so far.
    pub step: usize,
    /// High students: the terminal reward's mean, lowered by each action.
    final_reward: f64,
    /// Low students: the last four actions, oldest first.
    past: VecDeque<f64>,
}

/// A standard normal draw (Box-Muller, two uniforms).
fn normal<R: Rng>(rng: &mut R) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // in (0, 1]
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

impl Student {
    /// Draws a new student.
    pub fn sample<R: Rng>(rng: &mut R) -> Student {
        let high = rng.random::<f64>() < P_HIGH;
        let pre = if high {
            5 + draw(&PRE_HIGH, rng) as u8
        } else {
            draw(&PRE_LOW, rng) as u8
        };
        let k = rng.random_range(-1i32..=1);
        Student::of(pre, k)
    }

    /// The student of pre-test score `pre` (high when at least 5) whose episode length is
    /// shifted by `k` in -1..=1.
    fn of(pre: u8, k: i32) -> Student {
        let high = pre >= 5;
        // 7 - 0.46 pre never ends in .5, so rounding ties do not arise.
        let length = (7.0 - 0.46 * f64::from(pre) + f64::from(k)).round() as usize;
        let (anxiety, thinking) = if high { (0.2, 0.5) } else { (0.3, 0.3) };
        Student {
            pre,
            anxiety,
            thinking,
            length,
            step: 0,
            final_reward: if high {
                HIGH_REWARD[pre as usize - 5]
            } else {
                0.0
            },
            past: VecDeque::with_capacity(4),
        }
    }

    /// Features `[pre, anxiety, thinking, last_step]` of the current state.
    pub fn features(&self) -> Vec<f64> {
        let last = self.step + 1 == self.length;
        vec![
            f64::from(self.pre),
            self.anxiety,
            self.thinking,
            f64::from(u8::from(last)),
        ]
    }

    /// True once the episode is over.
    pub fn done(&self) -> bool {
        self.step >= self.length
    }

    /// Applies `action` (0..3) and returns the reward (non-zero only at the end).
    pub fn act<R: Rng>(&mut self, action: usize, rng: &mut R) -> f64 {
        // A high student's two jitters, drawn in this order (anxiety, then thinking).
        let jitter = if self.pre >= 5 {
            (rng.random_range(0..3), rng.random_range(0..3))
        } else {
            (1, 1)
        };
        self.advance(action, jitter);
        if !self.done() {
            return 0.0;
        }
        let pre = self.pre as usize;
        if self.pre >= 5 {
            if self.pre == 8 {
                0.0
            } else {
                (self.final_reward + HIGH_SD[pre - 5] * normal(rng)).max(0.0)
            }
        } else if rng.random::<f64>() <= self.anxiety + self.thinking {
            (RL_IMPROVE[pre] + normal(rng)).max(0.0)
        } else {
            (BASE_IMPROVE[pre] + 0.4 * normal(rng)).max(0.0)
        }
    }

    /// The state after `action`, given a high student's jitters (indices into `JITTER` of
    /// anxiety's and thinking's; ignored for a low student): everything of [`Student::act`]
    /// but the reward.
    fn advance(&mut self, action: usize, (ja, jt): (usize, usize)) {
        let a = action as f64;
        if self.past.len() == 4 {
            self.past.pop_front();
        }
        self.past.push_back(a);
        if self.pre >= 5 {
            self.final_reward -= ANNOYANCE * a;
            self.anxiety = (self.anxiety + JITTER[ja]).max(0.0);
            self.thinking = (self.anxiety + JITTER[jt]).max(0.0);
        } else if self.past.len() >= 4 {
            self.anxiety = 0.0;
            self.thinking = 0.0;
            for (i, &p) in self.past.iter().enumerate() {
                self.anxiety += ANXIETY_COEFF[i] * p;
                self.thinking += THINKING_COEFF[i] * p;
            }
        } else {
            for (i, &p) in self.past.iter().enumerate() {
                self.anxiety += ANXIETY_COEFF[3 - i] * p;
                self.thinking += THINKING_COEFF[3 - i] * p;
            }
        }
        self.anxiety = self.anxiety.clamp(-1.0, 0.0);
        self.thinking = self.thinking.clamp(0.0, 1.0);
        self.step += 1;
    }

    /// The expected reward of a finished episode (what [`Student::act`] draws on its last
    /// step): `E[max(m + s Z, 0)]` for a standard normal `Z`, mixed over a low student's
    /// two outcomes.
    fn expected_final_reward(&self) -> f64 {
        let pre = self.pre as usize;
        if self.pre >= 5 {
            if self.pre == 8 {
                0.0
            } else {
                positive_part(self.final_reward, HIGH_SD[pre - 5])
            }
        } else {
            // `random::<f64>()` is uniform on [0, 1): below `x` with probability `x`
            // clamped to [0, 1] (to within 2^-53).
            let p = (self.anxiety + self.thinking).clamp(0.0, 1.0);
            p * positive_part(RL_IMPROVE[pre], 1.0)
                + (1.0 - p) * positive_part(BASE_IMPROVE[pre], 0.4)
        }
    }

    /// Everything the rest of the episode depends on, bit for bit.
    fn state_key(&self) -> StateKey {
        // A high student's future does not depend on its past actions (only on their sum,
        // in `final_reward`).
        let mut past = [u8::MAX; 4];
        if self.pre < 5 {
            for (p, a) in past.iter_mut().zip(&self.past) {
                *p = *a as u8;
            }
        }
        (
            self.pre,
            self.length as u8,
            self.step as u8,
            past,
            [
                self.anxiety.to_bits(),
                self.thinking.to_bits(),
                self.final_reward.to_bits(),
            ],
        )
    }
}

/// A student's state as [`Student::state_key`] spells it.
type StateKey = (u8, u8, u8, [u8; 4], [u64; 3]);

/// `E[max(m + s Z, 0)] = m Phi(m / s) + s phi(m / s)` for a standard normal `Z`, `s > 0`.
fn positive_part(m: f64, s: f64) -> f64 {
    let z = m / s;
    let cdf = 0.5 * statrs::function::erf::erfc(-z / std::f64::consts::SQRT_2);
    let pdf = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    m * cdf + s * pdf
}

/// The probabilities of a categorical draw over `probs` as [`draw`] makes it: the last
/// category absorbs the rounding.
fn as_drawn(probs: &[f64]) -> Vec<f64> {
    let mut p = probs.to_vec();
    let head: f64 = p[..p.len() - 1].iter().sum();
    if let Some(last) = p.last_mut() {
        *last = 1.0 - head;
    }
    p
}

/// The exact expected return of `policy` (a 1-row table or a 4-input network), what
/// [`rollout_value`] estimates: dynamic programming over TutorBot's finite model. A
/// student is one of 9 pre-test scores and 3 episode lengths; a step's randomness is a
/// high student's two jitters (3 x 3 equally likely), the last step's reward a clipped
/// normal whose mean has a closed form ([`positive_part`]); anxiety and thinking follow
/// from the actions and jitters, so the states, keyed bit for bit, are few (about 10^4)
/// and the policy is evaluated once on each.
pub fn exact_value(policy: &Policy) -> Result<f64> {
    policy.validate(N_ACTIONS)?;
    let mut memo = std::collections::HashMap::new();
    let mut total = 0.0;
    let high = as_drawn(&PRE_HIGH);
    let low = as_drawn(&PRE_LOW);
    let pres = high
        .iter()
        .enumerate()
        .map(|(i, p)| (5 + i as u8, P_HIGH * p))
        .chain(
            low.iter()
                .enumerate()
                .map(|(i, p)| (i as u8, (1.0 - P_HIGH) * p)),
        );
    for (pre, p) in pres {
        for k in -1..=1 {
            total += p / 3.0 * state_value(&Student::of(pre, k), policy, &mut memo)?;
        }
    }
    Ok(total)
}

/// The expected return from `st` (not done) on, memoised by state.
fn state_value(
    st: &Student,
    policy: &Policy,
    memo: &mut std::collections::HashMap<StateKey, f64>,
) -> Result<f64> {
    let key = st.state_key();
    if let Some(v) = memo.get(&key) {
        return Ok(*v);
    }
    const HIGH: [(usize, usize); 9] = [
        (0, 0),
        (0, 1),
        (0, 2),
        (1, 0),
        (1, 1),
        (1, 2),
        (2, 0),
        (2, 1),
        (2, 2),
    ];
    let jitters: &[(usize, usize)] = if st.pre >= 5 { &HIGH } else { &[(1, 1)] };
    let mut probs = [0.0; N_ACTIONS];
    policy.probs_into(0, &st.features(), &mut probs)?;
    let mut v = 0.0;
    for (a, &pa) in probs.iter().enumerate() {
        if pa == 0.0 {
            continue;
        }
        let mut sum = 0.0;
        for &j in jitters {
            let mut next = st.clone();
            next.advance(a, j);
            sum += if next.done() {
                next.expected_final_reward()
            } else {
                state_value(&next, policy, memo)?
            };
        }
        v += pa * sum / jitters.len() as f64;
    }
    memo.insert(key, v);
    Ok(v)
}

/// The uniform behaviour policy of the shipped data: a one-row table (TutorBot steps
/// have `obs = 0`).
pub fn uniform_policy() -> Policy {
    Policy::uniform_table(1, N_ACTIONS)
}

/// The authors' near-optimal rule (`NearOptimalPolicy_NoNoise` in `tutor_env.py`) as a
/// small ReLU network over `[pre, anxiety, thinking, last_step]`: high students
/// (pre >= 5) get action 0; low students get action 2, and action 0 on their last step.
/// Hidden units `relu(pre - 4.5)` and `relu(last_step)`; logits
/// `[200 h1 + 100 h2, -50, 50]`, so the softmax is one-hot to within 1e-20.
pub fn near_optimal_policy() -> Policy {
    Policy::Network(NetworkPolicy {
        layers: vec![
            DenseLayer {
                inp: N_FEATURES,
                out: 2,
                w: vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                b: vec![-4.5, 0.0],
            },
            DenseLayer {
                inp: 2,
                out: N_ACTIONS,
                w: vec![200.0, 100.0, 0.0, 0.0, 0.0, 0.0],
                b: vec![0.0, -50.0, 50.0],
            },
        ],
        activation: Activation::Relu,
        temperature: 1.0,
    })
}

/// Simulates one student under `policy`, calling `visit(features, probs, action, reward)`.
fn episode<R: Rng>(
    policy: &Policy,
    rng: &mut R,
    mut visit: impl FnMut(Vec<f64>, &[f64], usize, f64),
) -> Result<f64> {
    let mut st = Student::sample(rng);
    let mut probs = [0.0; N_ACTIONS];
    let mut ret = 0.0;
    while !st.done() {
        let f = st.features();
        policy.probs_into(0, &f, &mut probs)?;
        let a = draw(&probs, rng);
        let r = st.act(a, rng);
        ret += r;
        visit(f, &probs, a, r);
    }
    Ok(ret)
}

fn stream(seed: u64, i: usize) -> ChaCha20Rng {
    let mut rng = ChaCha20Rng::seed_from_u64(seed);
    rng.set_stream(i as u64);
    rng
}

/// `n` students under `policy` (a 1-row table or a 4-input network), one ChaCha stream
/// per student (`seed`, stream `i`): identical for any thread count.
pub fn generate(policy: &Policy, n: usize, seed: u64) -> Result<Dataset> {
    policy.validate(N_ACTIONS)?;
    let trajectories = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut rng = stream(seed, i);
            let mut steps = Vec::new();
            episode(policy, &mut rng, |features, probs, a, r| {
                steps.push(Step {
                    obs: 0,
                    features,
                    action: a as u32,
                    reward: r,
                    behavior: probs.to_vec(),
                    full_state: None,
                })
            })?;
            Ok(Trajectory {
                id: i as u32,
                steps,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Dataset {
        domain: DomainKind::Tutorbot,
        trajectories,
    })
}

/// The true value as the authors measured it: the mean return of `n` simulated students.
pub fn rollout_value(policy: &Policy, n: usize, seed: u64) -> Result<f64> {
    policy.validate(N_ACTIONS)?;
    if n == 0 {
        return Err(Error::Param {
            field: "n".into(),
            msg: "need at least one rollout".into(),
        });
    }
    let rets = (0..n)
        .into_par_iter()
        .map(|i| episode(policy, &mut stream(seed, i), |_, _, _, _| {}))
        .collect::<Result<Vec<f64>>>()?;
    Ok(rets.iter().sum::<f64>() / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::DatasetStats;
    use crate::data::csv::{Format, read};

    #[test]
    fn dynamics_follow_the_shipped_first_student() {
        // Shipped student 0: pre 3, actions 2, 2, 0 give (anxiety, thinking)
        // (0.3, 0.3) -> (-0.7, 0.3) -> (-1.0, 0.7) -> (-1.0, 1.0).
        let mut rng = ChaCha20Rng::seed_from_u64(0);
        let mut st = Student {
            pre: 3,
            anxiety: 0.3,
            thinking: 0.3,
            length: 7,
            step: 0,
            final_reward: 0.0,
            past: VecDeque::new(),
        };
        let mut seen = vec![];
        for a in [2, 2, 0] {
            st.act(a, &mut rng);
            seen.push((st.anxiety, st.thinking));
        }
        let want = [(-0.7, 0.3), (-1.0, 0.7), (-1.0, 1.0)];
        for (g, w) in seen.iter().zip(want) {
            assert!(
                (g.0 - w.0).abs() < 1e-12 && (g.1 - w.1).abs() < 1e-12,
                "{seen:?}"
            );
        }
        assert_eq!(st.features()[3], 0.0);
    }

    /// Uniform behaviour data against the shipped file's statistics: mean return 1.246
    /// (within 3 standard errors of the mean of 4000 students) and lengths 2..=8.
    #[test]
    fn behaviour_data_match_shipped_stats() {
        let d = generate(&uniform_policy(), 4000, 17).unwrap();
        let st = DatasetStats::of(&d);
        println!("simulated: {st}");
        let se = st.sd_return / (st.trajectories as f64).sqrt();
        let target = match crate::testutil::ssr_data("behaviour_data_match_shipped_stats") {
            Some(dir) => {
                let shipped = DatasetStats::of(
                    &read(&dir.join("student_200_rand.csv"), Format::SsrTutorbot).unwrap(),
                );
                println!("shipped: {shipped}");
                // Compare two sample means: combine both standard errors.
                let se2 =
                    (se * se + (shipped.sd_return.powi(2) / shipped.trajectories as f64)).sqrt();
                assert!((st.mean_return - shipped.mean_return).abs() < 3.0 * se2);
                shipped.mean_return
            }
            None => 1.246,
        };
        println!("mean return {:.4} vs {target}", st.mean_return);
        assert_eq!((st.min_length, st.max_length), (2, 8));
        assert!(
            d.trajectories
                .iter()
                .all(|t| t.steps.last().unwrap().features[3] == 1.0)
        );
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        assert_eq!(
            pool.install(|| generate(&uniform_policy(), 50, 17).unwrap())
                .trajectories[..],
            d.trajectories[..50]
        );
    }

    #[test]
    fn rollout_value_of_uniform_policy() {
        let v = rollout_value(&uniform_policy(), 4000, 1).unwrap();
        assert!((v - 1.246).abs() < 0.1, "{v}");
    }

    /// Rollouts of a network policy: the near-optimal rule gives about the paper's
    /// "optimal" 1.43 (itself a mean of 1000 students, standard error about 0.03; ours
    /// has about 0.015, so 0.1 is over 3 combined standard errors) and beats uniform.
    #[test]
    fn near_optimal_network_rollouts() {
        let p = near_optimal_policy();
        p.validate(N_ACTIONS).unwrap();
        let probs = |f: [f64; 4]| p.probs(0, &f, 3).unwrap();
        assert!(probs([3.0, -0.5, 0.5, 0.0])[2] > 1.0 - 1e-12);
        assert!(probs([3.0, -0.5, 0.5, 1.0])[0] > 1.0 - 1e-12);
        assert!(probs([5.0, 0.0, 0.1, 0.0])[0] > 1.0 - 1e-12);
        let v = rollout_value(&p, 4000, 2).unwrap();
        let u = rollout_value(&uniform_policy(), 4000, 2).unwrap();
        println!("near-optimal {v:.4}, uniform {u:.4}");
        assert!(v > u + 0.1);
        assert!((v - 1.43).abs() < 0.1, "{v}");
    }

    /// Mean and standard error of `n` rollouts' returns of `policy` (seed 11).
    fn mc(policy: &Policy, n: usize) -> (f64, f64) {
        let rets: Vec<f64> = (0..n)
            .into_par_iter()
            .map(|i| episode(policy, &mut stream(11, i), |_, _, _, _| {}).unwrap())
            .collect();
        let (m, sd) = crate::select::mean_sd(&rets);
        (m, sd.unwrap() / (n as f64).sqrt())
    }

    /// The exact value is what rollouts estimate: within 4 standard errors of 200,000
    /// students for the uniform behaviour policy, the near-optimal network, a stochastic
    /// table and a policy that reads anxiety and thinking; and the shipped data's 1.246
    /// for uniform (itself a mean of 200 students, standard error about 0.07).
    #[test]
    fn the_exact_value_is_what_rollouts_estimate() {
        // Prefers hints while thinking is low, a guided prompt while anxiety is low.
        let reads_state = Policy::Network(NetworkPolicy {
            layers: vec![DenseLayer {
                inp: N_FEATURES,
                out: N_ACTIONS,
                w: vec![0.1, 0.0, 0.0, 0.5, 0.0, 1.0, -2.0, 0.0, 0.0, -3.0, 0.5, 0.0],
                b: vec![0.0, 0.2, -0.1],
            }],
            activation: Activation::Relu,
            temperature: 1.0,
        });
        let table = Policy::Table {
            n_obs: 1,
            n_actions: N_ACTIONS,
            probs: vec![0.5, 0.25, 0.25],
        };
        let policies = [
            ("uniform", uniform_policy()),
            ("near-optimal", near_optimal_policy()),
            ("table", table),
            ("reads-state", reads_state),
        ];
        for (name, p) in &policies {
            let exact = exact_value(p).unwrap();
            let (m, se) = mc(p, 200_000);
            println!("{name}: exact {exact:.5}, 200k rollouts {m:.5} ± {se:.5}");
            assert!(
                (exact - m).abs() < 4.0 * se,
                "{name}: {exact} vs {m} ± {se}"
            );
        }
        let u = exact_value(&uniform_policy()).unwrap();
        assert!((u - 1.246).abs() < 0.15, "{u}");
        // Deterministic, and the same for one thread.
        assert_eq!(
            u.to_bits(),
            exact_value(&uniform_policy()).unwrap().to_bits()
        );
    }

    /// The logged behaviour probabilities and rewards are what the policy and the student
    /// did: importance sampling of a stochastic policy on uniform-behaviour data recovers
    /// its rollout value (weights at most 1.5^T, so no clipping and a small variance).
    #[test]
    fn importance_sampling_on_behaviour_data_recovers_the_rollout_value() {
        let pi = Policy::Table {
            n_obs: 1,
            n_actions: N_ACTIONS,
            probs: vec![0.5, 0.25, 0.25],
        };
        let data = generate(&uniform_policy(), 20000, 7).unwrap();
        let cfg = crate::ope::OpeConfig::default();
        let is = crate::ope::estimate(crate::ope::Estimator::Is, &data, &pi, &cfg).unwrap();
        let truth = rollout_value(&pi, 20000, 8).unwrap();
        println!("IS {is:.4}, rollouts {truth:.4}");
        // Returns have sd below 1 and weights below 17: 4 standard errors of the
        // difference are well under 0.1.
        assert!((is - truth).abs() < 0.1, "IS {is} against rollouts {truth}");
    }
}
