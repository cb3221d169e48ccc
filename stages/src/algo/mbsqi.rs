//! `mbsqi`: MBS-QI (Liu et al. 2020) as the paper ran it, BCQ plus state clipping.
//!
//! The bootstrap value at a next state is `max_{a' allowed} (zeta o Q')(s', a')` with
//! `zeta(s, a) = 1(mu_hat(s, a) >= beta)` (paper appendix, MBS-QI), where the BCQ
//! constraint (`threshold`) decides the allowed actions as in `bcq`.
//!
//! **Clipped actions.** Liu et al. write `zeta o f = zeta f`: an unfamiliar action is worth
//! 0, which is the lowest value there is because they assume rewards in `[0, R_max]`.
//! Sepsis returns lie in `[-1, 1]`, where 0 beats every negative Q and the clip would make
//! unfamiliar actions attractive. So an unfamiliar action is worth the lowest return
//! instead, `V_min` ([`return_floor`]): it is never preferred to a familiar one, which is
//! the clip's point. `V_min` is the domain's known minimum (Sepsis -1: the only non-zero
//! reward is the last, -1 or +1, and the `ssr-sepsis` reader refuses others; TutorBot and
//! chain 0: non-negative rewards), lowered to the lowest discounted return-to-go logged in
//! the training set if that is lower (a TutorBot file's rewards are not range-checked).
//! The domain's bound rather than the data's minimum alone, because Liu et al.'s 0 is
//! the a-priori bottom of the value range, not an estimate, and because a data minimum
//! would move with each split (a training half without a death would clip at 0 again).
//! Either way the training stays a function of the data and the rng. Where no allowed
//! action is left, the bootstrap is `V_min` too (BCQ's is 0). On TutorBot and chain data
//! with non-negative rewards `V_min` is 0, so only Sepsis (and files with negative
//! rewards) train differently from MBS-QI version 1.
//!
//! Density `mu_hat`, in units of logged visits so one `beta` scale serves every domain:
//! - tabular domains: the number of logged transitions with observation `s` and action
//!   `a` (the empirical visitation count). `beta = 1` clips only never-seen pairs, `2` and
//!   `4` (the paper's grid) also clip pairs seen once or up to three times, which matters
//!   at N = 200 where most of the 144 x 8 pairs are seen a handful of times;
//! - continuous domains (TutorBot): a Gaussian-kernel visit count, `mu_hat(s, a) =
//!   sum_j 1(a_j = a) exp(-|z(s) - z(s_j)|^2 / (2 h^2))` over logged steps `j`, with
//!   features standardised per column (`z`) and bandwidth `h` = [`BANDWIDTH`]. An exact
//!   match counts 1, so it reduces to the tabular count as `h -> 0`. (The authors used a
//!   VAE's reconstruction error; a kernel count needs no extra training and keeps `beta`
//!   in visit units.)
//!
//! `density: vae` reads `beta` as the paper's appendix defines it instead: a threshold on
//! a variational autoencoder's reconstruction loss of the next *state*
//! ([`super::state_vae`], architecture and units there); a state whose loss exceeds `beta`
//! has every action clipped. The VAE trains on the training rows' features from a stream
//! of its own (stream 1 of a copy of the training's ChaCha stream), so the Q fit draws the
//! same numbers under either density. The default `count` keeps every key.
//!
//! The final tabular policy is greedy over the actions that are allowed and familiar
//! (`mu_hat >= beta`) at each observation, the argmax of `zeta o Q` with clipped actions
//! at `V_min`, or over the allowed ones where none is familiar (there every action is
//! worth `V_min` and Q breaks the tie). TutorBot exports the Q network as `bcq` does.
//!
//! Version 4: G is BCQ's shared `pretrain` fit (`bcq` module doc), so pairs that differ
//! only in `threshold` or `beta` start Q from the same G.

use ndarray::Array2;
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

use super::bcq::{BcqParams, Clip, GAMMA, QParams, fit_q, q_policy};
use super::hyperparams::{self as hp, Hyperparams, batch_64, hidden_64, lr_default};
use super::pretrain::Pretraining;
use super::q_export::Export;
use crate::data::{Dataset, DomainKind, Policy};
use crate::error::Result;
use crate::nn::{Mlp, Transitions};

/// MBS-QI: BCQ plus state clipping (paper grid: BCQ's x beta 1/2/4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MbsqiParams {
    /// Hidden layer widths.
    #[serde(default = "hidden_64")]
    pub hidden: Vec<usize>,
    /// Passes over the data.
    #[serde(default = "BcqParams::epochs_default")]
    pub epochs: usize,
    /// BCQ threshold.
    #[serde(default = "BcqParams::threshold_default")]
    pub threshold: f64,
    /// State-clipping threshold on the estimated density.
    #[serde(default = "MbsqiParams::beta_default")]
    pub beta: f64,
    /// Adam learning rate.
    #[serde(default = "lr_default")]
    pub lr: f64,
    /// Minibatch size in transitions.
    #[serde(default = "batch_64")]
    pub batch: usize,
    /// The deployed form of the trained Q network, as `bcq`'s.
    #[serde(default, skip_serializing_if = "Export::is_greedy")]
    pub export: Export,
    /// What `beta` thresholds (module doc).
    #[serde(default, skip_serializing_if = "Density::is_count")]
    pub density: Density,
}

/// The density estimate `mu_hat` that `beta` thresholds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Density {
    /// Logged visits of (observation, action), or a kernel count of them (TutorBot).
    #[default]
    Count,
    /// A state VAE's reconstruction loss: a next state is familiar when it is at most
    /// `beta` (the paper's appendix).
    Vae,
}

impl Density {
    /// Whether this is the default (left out of the serialised parameters, hence the key).
    fn is_count(&self) -> bool {
        matches!(self, Density::Count)
    }
}

impl MbsqiParams {
    fn beta_default() -> f64 {
        2.0
    }
}

impl Hyperparams for MbsqiParams {
    fn check(&self) -> Result<()> {
        hp::hidden(&self.hidden)?;
        hp::epochs(self.epochs)?;
        hp::prob("threshold", self.threshold)?;
        hp::pos("beta", self.beta >= 0.0, "must be non-negative")?;
        hp::pos("lr", self.lr > 0.0, "must be positive")?;
        hp::batch(self.batch, false)?;
        self.export.check()
    }
}

/// Kernel bandwidth in standard deviations of each feature (continuous domains).
pub(crate) const BANDWIDTH: f64 = 0.5;

/// Logged visit counts per (observation, action), `(n_obs, n_actions)`.
pub(crate) fn visit_counts(tr: &Transitions, n_obs: usize) -> Array2<f64> {
    let mut c = Array2::zeros((n_obs, tr.n_actions));
    for (&o, &a) in tr.obs.iter().zip(&tr.actions) {
        c[[o as usize, a]] += 1.0;
    }
    c
}

/// Kernel visit counts at every logged row's state, `(n, n_actions)`.
pub(crate) fn kernel_counts(tr: &Transitions) -> Array2<f64> {
    let n = tr.len();
    let d = tr.dim();
    let mut z = tr.x.clone();
    for k in 0..d {
        let col = tr.x.column(k);
        let mean = col.sum() / n as f64;
        let var = col.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
        let sd = if var > 0.0 { var.sqrt() } else { 1.0 };
        z.column_mut(k).mapv_inplace(|v| (v - mean) / sd);
    }
    let mut mu = Array2::zeros((n, tr.n_actions));
    let inv = 1.0 / (2.0 * BANDWIDTH * BANDWIDTH);
    for i in 0..n {
        let zi = z.row(i);
        for j in 0..n {
            let d2: f64 = zi
                .iter()
                .zip(z.row(j))
                .map(|(a, b)| (a - b) * (a - b))
                .sum();
            mu[[i, tr.actions[j]]] += (-d2 * inv).exp();
        }
    }
    mu
}

/// The value of a clipped action, `V_min`: the lowest return `domain` allows (Sepsis -1,
/// TutorBot and chain 0), or the lowest discounted return-to-go (gamma [`GAMMA`]) of a
/// row of `tr` if that is lower.
pub(crate) fn return_floor(domain: DomainKind, tr: &Transitions) -> f64 {
    let known = match domain {
        DomainKind::SepsisPomdp | DomainKind::SepsisMdp => -1.0,
        DomainKind::Tutorbot | DomainKind::Chain => 0.0,
    };
    let mut to_go = vec![0.0; tr.len()];
    for i in (0..tr.len()).rev() {
        // Rows are in trajectory order: the next row comes later and is already done.
        to_go[i] = tr.rewards[i] + tr.next[i].map_or(0.0, |j| GAMMA * to_go[j]);
    }
    to_go.into_iter().fold(known, f64::min)
}

/// Which actions are familiar at each row's state (`(n, n_actions)`) and, for a tabular
/// domain, at each observation (`(n_obs, n_actions)`), by visit counts at least `beta`.
fn counted(
    p: &MbsqiParams,
    data: &Dataset,
    tr: &Transitions,
) -> (Array2<bool>, Option<Array2<bool>>) {
    let (row_mu, obs_familiar) = match data.n_obs() {
        Some(n_obs) => {
            let counts = visit_counts(tr, n_obs);
            let mut row_mu = Array2::zeros((tr.len(), tr.n_actions));
            for (i, &o) in tr.obs.iter().enumerate() {
                row_mu.row_mut(i).assign(&counts.row(o as usize));
            }
            (row_mu, Some(counts.mapv(|c| c >= p.beta)))
        }
        None => (kernel_counts(tr), None),
    };
    (row_mu.mapv(|m| m >= p.beta), obs_familiar)
}

/// The same by a state VAE's reconstruction loss at most `beta` (every action of a state
/// alike), the VAE fitted on the training rows from stream 1 of a copy of `rng`.
fn vae_familiar(
    p: &MbsqiParams,
    data: &Dataset,
    tr: &Transitions,
    rng: &ChaCha20Rng,
) -> Result<(Array2<bool>, Option<Array2<bool>>)> {
    let mut own = rng.clone();
    own.set_stream(1);
    let fit = super::state_vae::VaeFit {
        hidden: &p.hidden,
        epochs: p.epochs,
        lr: p.lr,
        batch: p.batch,
    };
    let vae = super::state_vae::StateVae::fit(tr.x.view(), &fit, &mut own);
    let per_state = |loss: Vec<f64>| {
        let n = loss.len();
        Array2::from_shape_fn((n, tr.n_actions), |(i, _)| loss[i] <= p.beta)
    };
    let rows = per_state(vae.recon_loss(tr.x.view())?);
    let obs = match data.n_obs() {
        Some(_) => {
            let x = crate::nn::obs_feature_matrix(data.domain)?;
            Some(per_state(vae.recon_loss(x.view())?))
        }
        None => None,
    };
    Ok((rows, obs))
}

/// MBS-QI's fit of G: BCQ's ([`bcq::g_pretraining`](super::bcq::g_pretraining)) of the
/// same widths, epochs, rate and batch, so one fit serves both.
pub(crate) fn pretraining(p: &MbsqiParams, seed: u32) -> Pretraining {
    super::bcq::g_pretraining(&p.hidden, p.epochs, p.lr, p.batch, seed)
}

/// Trains `mbsqi` on `data` from its fitted G (`bcq::g_pretraining`, shared with BCQ).
pub(crate) fn train(
    p: &MbsqiParams,
    data: &Dataset,
    g: Mlp,
    rng: &mut ChaCha20Rng,
) -> Result<Policy> {
    let tr = Transitions::from_dataset(data, "mbsqi")?;
    let qp = QParams {
        hidden: p.hidden.clone(),
        epochs: p.epochs,
        threshold: p.threshold,
        lr: p.lr,
        batch: p.batch,
    };
    let (familiar, obs_familiar) = match p.density {
        Density::Count => counted(p, data, &tr),
        Density::Vae => vae_familiar(p, data, &tr, rng)?,
    };
    let clip = Clip {
        familiar: &familiar,
        floor: return_floor(data.domain, &tr),
    };
    let nets = fit_q(&qp, &tr, Some(clip), g, rng)?;
    let policy = q_policy(&nets, data, p.threshold, obs_familiar.as_ref(), p.export)?;
    super::bc::checked(policy, data, "mbsqi")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::bc::tests::{sepsis_like, synthetic};
    use crate::data::{DomainKind, Step, Trajectory};
    use rand::SeedableRng;

    /// MBS-QI in one random stream: G fitted from `rng` first, as `algo::train` runs it.
    fn train(p: &MbsqiParams, data: &Dataset, rng: &mut ChaCha20Rng) -> Result<Policy> {
        let g = crate::algo::bcq::g_pretraining(&p.hidden, p.epochs, p.lr, p.batch, 0)
            .fit(data, rng)?;
        super::train(p, data, g, rng)
    }

    fn params(beta: f64) -> MbsqiParams {
        MbsqiParams {
            hidden: vec![16, 16],
            epochs: 20,
            threshold: 0.0,
            beta,
            lr: 3e-3,
            batch: 32,
            export: Export::Greedy,
            density: Density::Count,
        }
    }

    /// Per step: action 0 pays 1 at state 1, action 1 pays 0.5 anywhere.
    fn reward(_last: bool, obs: u32, action: u32) -> f64 {
        match (obs, action) {
            (1, 0) => 1.0,
            (_, 1) => 0.5,
            _ => 0.0,
        }
    }

    #[test]
    fn rarely_seen_actions_are_clipped() {
        // Action 0 at state 1 is better but logged rarely (about 2% of ~300 visits).
        let beh = |o: u32| {
            if o == 0 {
                vec![0.5, 0.5]
            } else {
                vec![0.02, 0.98]
            }
        };
        let data = synthetic(200, 3, beh, reward, 1);
        let tr = Transitions::from_dataset(&data, "mbsqi").unwrap();
        let c = visit_counts(&tr, 6);
        let rare = c[[1, 0]];
        assert!((1.0..30.0).contains(&rare), "count {rare}");
        assert_eq!(c.sum(), tr.len() as f64);
        let row1 = |p: &Policy| p.probs(1, &[], 2).unwrap();
        // beta 1 (seen at least once) behaves like unconstrained BCQ: the better action.
        let low = train(&params(1.0), &data, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        low.validate(2).unwrap();
        assert_eq!(row1(&low), vec![1.0, 0.0]);
        // A beta above the rare count keeps the policy on the well-covered action.
        let high = train(
            &params(rare + 1.0),
            &data,
            &mut ChaCha20Rng::seed_from_u64(2),
        )
        .unwrap();
        assert_eq!(row1(&high), vec![0.0, 1.0]);
    }

    /// A Sepsis-POMDP step at `obs` with behaviour `b` on actions 0 and 1.
    fn sepsis_step(obs: u32, action: u32, reward: f64, b: [f64; 2]) -> Step {
        let mut behavior = vec![0.0; 8];
        behavior[..2].copy_from_slice(&b);
        Step {
            obs,
            features: Vec::new(),
            action,
            reward,
            behavior,
            full_state: None,
        }
    }

    #[test]
    fn a_clipped_action_does_not_make_a_bad_next_state_look_good() {
        // Sepsis-POMDP. At observation 0, action 1 ends with -0.3 and action 0 leads to
        // observation 1, where the only familiar action (0, logged 300 times) ends with
        // -0.6; action 1 there was logged once (+1), the rest never. With beta 2 every
        // action but 0 is clipped at observation 1, so Q(0, 0) = gamma x -0.6 < -0.3 and
        // the policy ends at once. Valuing clipped actions at 0 made Q(0, 0) = 0 and sent
        // it to observation 1 instead.
        let (a, b) = ([0.5, 0.5], [0.99, 0.01]);
        let mut trajectories = Vec::new();
        for _ in 0..300 {
            trajectories.push(vec![sepsis_step(0, 1, -0.3, a)]);
            trajectories.push(vec![sepsis_step(0, 0, 0.0, a), sepsis_step(1, 0, -0.6, b)]);
        }
        trajectories.push(vec![sepsis_step(0, 0, 0.0, a), sepsis_step(1, 1, 1.0, b)]);
        let data = crate::testutil::sepsis_dataset(trajectories);
        let tr = Transitions::from_dataset(&data, "mbsqi").unwrap();
        assert_eq!(return_floor(data.domain, &tr), -1.0);
        let p = MbsqiParams {
            epochs: 40,
            ..params(2.0)
        };
        let pol = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(3)).unwrap();
        let row = |o| pol.probs(o, &[], 8).unwrap();
        assert_eq!(row(0)[1], 1.0, "{:?}", row(0));
        assert_eq!(row(1)[0], 1.0, "{:?}", row(1));
    }

    #[test]
    fn the_floor_is_the_domains_lowest_return_or_the_datas() {
        // Chain rewards are non-negative: 0. Logged returns below it lower it: -0.5 on a
        // last step, or -0.5 on the last two steps (-0.5 - 0.5 gamma from the first).
        let pos = synthetic(20, 3, |_| vec![0.5, 0.5], reward, 1);
        let tr = Transitions::from_dataset(&pos, "mbsqi").unwrap();
        assert_eq!(return_floor(DomainKind::Chain, &tr), 0.0);
        assert_eq!(return_floor(DomainKind::SepsisPomdp, &tr), -1.0);
        let neg = synthetic(
            20,
            3,
            |_| vec![0.5, 0.5],
            |last, _, _| if last { -0.5 } else { 0.1 },
            1,
        );
        let tr = Transitions::from_dataset(&neg, "mbsqi").unwrap();
        assert_eq!(return_floor(DomainKind::Chain, &tr), -0.5);
        let early = synthetic(
            20,
            3,
            |_| vec![0.5, 0.5],
            |last, _, _| if last { 0.0 } else { -0.5 },
            1,
        );
        let tr = Transitions::from_dataset(&early, "mbsqi").unwrap();
        let want = -0.5 - GAMMA * 0.5;
        assert!((return_floor(DomainKind::Chain, &tr) - want).abs() < 1e-12);
    }

    #[test]
    fn kernel_counts_reduce_to_visit_counts_for_distinct_points() {
        // Three far-apart TutorBot states: each row sees only itself (exp(-large) ~ 0).
        let step = |f: Vec<f64>, a: u32| Step {
            obs: 0,
            features: f,
            action: a,
            reward: 0.0,
            behavior: vec![1.0 / 3.0; 3],
            full_state: None,
        };
        let data = Dataset {
            domain: DomainKind::Tutorbot,
            trajectories: vec![Trajectory {
                id: 0,
                steps: vec![
                    step(vec![0.0, 0.0, 0.0, 0.0], 0),
                    step(vec![0.0, 0.0, 0.0, 0.0], 2),
                    step(vec![8.0, -1.0, 1.0, 1.0], 1),
                ],
            }],
        };
        let tr = Transitions::from_dataset(&data, "mbsqi").unwrap();
        let mu = kernel_counts(&tr);
        assert!((mu[[0, 0]] - 1.0).abs() < 1e-12 && (mu[[0, 2]] - 1.0).abs() < 1e-12);
        assert!(mu[[0, 1]] < 1e-6 && (mu[[2, 1]] - 1.0).abs() < 1e-6);
        let pol = train(&params(1.0), &data, &mut ChaCha20Rng::seed_from_u64(0)).unwrap();
        pol.validate(3).unwrap();
        assert!(matches!(pol, Policy::Network(_)));
    }

    #[test]
    fn deterministic_and_timed() {
        let data = sepsis_like(500, 13, 3);
        let crate::algo::AlgoConfig::Mbsqi(p) =
            crate::algo::AlgoConfig::from_params("mbsqi", &Default::default()).unwrap()
        else {
            panic!()
        };
        let t = std::time::Instant::now();
        let a = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(1)).unwrap();
        println!(
            "mbsqi default params on {} transitions: {:.3} s",
            data.transitions(),
            t.elapsed().as_secs_f64()
        );
        a.validate(8).unwrap();
        let small = synthetic(40, 4, |_| vec![0.5, 0.5], reward, 9);
        let short = MbsqiParams {
            epochs: 3,
            ..params(2.0)
        };
        let x = train(&short, &small, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        let y = train(&short, &small, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        assert_eq!(x, y);
    }

    /// `density: vae` with a `beta` above every reconstruction loss clips nothing, as the
    /// count with `beta` 0 does; since the VAE draws from a stream of its own, the two
    /// trainings are the very same policy. With `beta` 0 every state is clipped and the
    /// policy still validates. The default `count` stays out of the serialised parameters.
    #[test]
    fn the_papers_vae_density_clips_states_by_reconstruction_loss() {
        let data = sepsis_like(120, 13, 5);
        let vae = |beta| MbsqiParams {
            epochs: 4,
            density: Density::Vae,
            ..params(beta)
        };
        let count0 = MbsqiParams {
            epochs: 4,
            ..params(0.0)
        };
        let run = |p: &MbsqiParams| train(p, &data, &mut ChaCha20Rng::seed_from_u64(8)).unwrap();
        assert_eq!(run(&vae(1e12)), run(&count0));
        let all_clipped = run(&vae(0.0));
        all_clipped.validate(8).unwrap();

        let parsed = crate::algo::AlgoConfig::from_params(
            "mbsqi",
            serde_json::json!({"density": "vae"}).as_object().unwrap(),
        )
        .unwrap();
        let crate::algo::AlgoConfig::Mbsqi(p) = &parsed else {
            panic!()
        };
        assert_eq!(p.density, Density::Vae);
        let json = |p: &MbsqiParams| serde_json::to_value(p).unwrap();
        assert_eq!(json(p)["density"], "vae");
        assert!(json(&params(2.0)).get("density").is_none());
    }
}
