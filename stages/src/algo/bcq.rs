//! `bcq`: discrete batch-constrained Q-learning (Fujimoto et al. 2019, discrete version),
//! and the Q-fitting core that `mbsqi` reuses with state clipping.
//!
//! Two networks: an imitation network G(a|s) (softmax, cross-entropy on the logged
//! actions) and a Q network. G is trained first; an action `a` is *allowed* at `s` when
//! `G(a|s) / max_a' G(a'|s) > threshold`. Q is then trained by TD regression,
//! `Q(s,a) <- r + gamma * max_{a' allowed at s'} Q'(s', a')` (0 after the episode's last
//! step), minimising `0.5 (Q(s,a) - y)^2` on minibatches. The target network Q' is a hard
//! copy of Q refreshed at the start of every epoch, so each epoch is one fitted-Q
//! iteration done with one SGD pass; the 15-25 epochs of the paper's grid then cover the
//! Sepsis horizon (at most 20 steps). Because Q' = Q when the targets are computed, the
//! double-Q action choice of discrete BCQ coincides with the max and is not separate.
//!
//! `gamma = 0.99`: the Sepsis reward comes only at the end, so an undiscounted target would
//! do, but like the authors we keep `gamma < 1` for planning.
//!
//! Final policy: greedy over the allowed actions (ties: lowest index), tabulated as a
//! one-hot [`Policy::Table`] for tabular domains. For TutorBot a greedy constrained policy
//! is not a softmax network; we export the Q network as a [`Policy::Network`] whose
//! softmax temperature is [`GREEDY_TEMPERATURE`] (near-greedy over Q, without the BCQ
//! constraint at deployment).
//!
//! Versions: 2 (MBS-QI 3) runs every network pass once per distinct observation
//! ([`fit_q`]); the maths is version 1's (MBS-QI 2), the summation order of the gradients
//! is not, so trained networks differ in the last bits. 3 (MBS-QI 4) fits G in a
//! `pretrain` task of its own ([`g_pretraining`]), seeded from that task's key and shared
//! by the pairs that differ only in `threshold` (and `beta`); Q's initialisation and
//! shuffles come from the training's stream.

use ndarray::{Array2, ArrayView1, ArrayView2};
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

use super::hyperparams::{self as hp, Hyperparams, batch_64, hidden_64, lr_default};
use super::pretrain::{Pretraining, Targets};
use super::q_export::Export;
#[cfg(test)]
use super::q_export::greedy_table;
use super::softmax::ACTIVATION;
use crate::data::{Dataset, Policy};
use crate::error::Result;
use crate::nn::{
    Adam, DistinctBatch, InputIds, Mlp, Scratch, Transitions, obs_feature_matrix, shuffle,
    softmax_rows, table_policy,
};

/// Discrete BCQ (paper grid: hidden 32/64/128, epochs 15/20/25, threshold 0.1/0.3/0.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BcqParams {
    /// Hidden layer widths of the Q and imitation networks.
    #[serde(default = "hidden_64")]
    pub hidden: Vec<usize>,
    /// Passes over the data.
    #[serde(default = "BcqParams::epochs_default")]
    pub epochs: usize,
    /// BCQ threshold: actions with relative behaviour probability below it are not maxed over.
    #[serde(default = "BcqParams::threshold_default")]
    pub threshold: f64,
    /// Adam learning rate.
    #[serde(default = "lr_default")]
    pub lr: f64,
    /// Minibatch size in transitions.
    #[serde(default = "batch_64")]
    pub batch: usize,
    /// The deployed form of the trained Q network ([`Export`]): greedy unless set.
    #[serde(default, skip_serializing_if = "Export::is_greedy")]
    pub export: Export,
}
impl BcqParams {
    pub(crate) fn epochs_default() -> usize {
        20
    }
    pub(crate) fn threshold_default() -> f64 {
        0.3
    }
}

impl Hyperparams for BcqParams {
    fn check(&self) -> Result<()> {
        hp::hidden(&self.hidden)?;
        hp::epochs(self.epochs)?;
        hp::prob("threshold", self.threshold)?;
        hp::pos("lr", self.lr > 0.0, "must be positive")?;
        hp::batch(self.batch, false)?;
        self.export.check()
    }
}

/// Discount of the TD targets.
pub(crate) const GAMMA: f64 = 0.99;

/// Softmax temperature of exported Q networks (continuous domains only).
pub(crate) const GREEDY_TEMPERATURE: f64 = 1e-3;

/// The hyperparameters BCQ and MBS-QI share.
#[derive(Debug, Clone)]
pub(crate) struct QParams {
    /// Hidden widths of both networks.
    pub hidden: Vec<usize>,
    /// Passes over the data for G and for Q.
    pub epochs: usize,
    /// Relative-probability threshold of the allowed actions.
    pub threshold: f64,
    /// Adam learning rate.
    pub lr: f64,
    /// Minibatch size in transitions.
    pub batch: usize,
}

/// The trained networks: Q-values and imitation logits, both `(n, in) -> (n, n_actions)`.
#[derive(Debug, Clone)]
pub(crate) struct QNets {
    /// The Q network.
    pub q: Mlp,
    /// The imitation network G (logits).
    pub g: Mlp,
}

/// `allowed[i, a] = probs[i, a] / max_a' probs[i, a'] > threshold` for `probs (n, k)`.
pub(crate) fn allowed_actions(probs: &Array2<f64>, threshold: f64) -> Array2<bool> {
    let mut out = Array2::from_elem(probs.dim(), false);
    for (p, mut o) in probs.rows().into_iter().zip(out.rows_mut()) {
        let max = p.iter().cloned().fold(0.0, f64::max);
        for (ok, &v) in o.iter_mut().zip(p) {
            *ok = max > 0.0 && v / max > threshold;
        }
    }
    out
}

/// MBS-QI's state clipping of the bootstrap value (`fit_q`): which actions are familiar
/// at each row's state, and what an unfamiliar one is worth instead of its Q.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Clip<'a> {
    /// `(n, n_actions)`: `zeta = 1(mu_hat(s, a) >= beta)` at row `i`'s state.
    pub familiar: &'a Array2<bool>,
    /// The value of an unfamiliar action: the lowest return (see `mbsqi`).
    pub floor: f64,
}

/// `max_{a allowed}` of `q[a]`, or with `clip = (familiar, floor)` of `q[a]` where
/// `familiar[a]` and `floor` elsewhere. Nothing allowed: 0, or `floor` with a clip.
fn bootstrap(
    q: ArrayView1<f64>,
    allowed: ArrayView1<bool>,
    clip: Option<(ArrayView1<bool>, f64)>,
) -> f64 {
    let mut best = f64::NEG_INFINITY;
    for a in 0..q.len() {
        if allowed[a] {
            let v = match clip {
                Some((familiar, floor)) if !familiar[a] => floor,
                _ => q[a],
            };
            best = best.max(v);
        }
    }
    if best.is_finite() {
        best
    } else {
        clip.map_or(0.0, |c| c.1)
    }
}

/// The TD targets `y[i] = r_i + gamma * bootstrap(s_j)` for every row `i` with next row
/// `j` (just `r_i` at an episode's end). `qa` and `allowed` hold row `at(j)` for row `j`:
/// one row per distinct observation in [`fit_q`], one per transition in the per-row
/// reference its test compares with.
fn td_targets(
    tr: &Transitions,
    qa: ArrayView2<f64>,
    allowed: &Array2<bool>,
    clip: Option<Clip<'_>>,
    at: impl Fn(usize) -> usize,
    y: &mut [f64],
) {
    for (i, yi) in y.iter_mut().enumerate() {
        *yi = tr.rewards[i]
            + tr.next[i].map_or(0.0, |j| {
                GAMMA
                    * bootstrap(
                        qa.row(at(j)),
                        allowed.row(at(j)),
                        clip.map(|c| (c.familiar.row(j), c.floor)),
                    )
            });
    }
}

/// Trains Q on `tr` from the fitted G ([`g_pretraining`]). With a `clip` (MBS-QI), the
/// target of a row whose next row is `j` uses `max_{a' allowed}` of `Q'(s_j, a')` where
/// `a'` is familiar at row `j` and `clip.floor` where it is not.
///
/// Every network pass runs once per distinct input ([`crate::nn::DistinctBatch`]): G's
/// probabilities and the target network's values
/// are computed once per distinct observation of the data, and each Q minibatch's TD
/// gradient is summed onto its distinct inputs (in batch row order) before one backward
/// pass. The same shuffles, minibatches, targets and Adam steps as the per-row loop of
/// version 1, equal up to floating-point summation order.
pub(crate) fn fit_q(
    p: &QParams,
    tr: &Transitions,
    clip: Option<Clip<'_>>,
    g: Mlp,
    rng: &mut ChaCha20Rng,
) -> Result<QNets> {
    let n = tr.len();
    let na = tr.n_actions;
    let ids = InputIds::new(tr.x.view());
    let nd = ids.n_distinct();
    let xd = ids.distinct_rows(tr.x.view());
    let mut gp = Array2::zeros((nd, na));
    softmax_rows(g.predict(xd.view())?.view(), gp.view_mut());
    let allowed = allowed_actions(&gp, p.threshold);

    let mut q = Mlp::new(tr.dim(), &p.hidden, na, ACTIVATION, rng);
    let mut qt = q.clone();
    let bs = p.batch.clamp(1, n);
    let mut db = DistinctBatch::new(&ids);
    let mut sc = Scratch::new(&q, bs.min(nd));
    let mut sc_all = Scratch::new(&q, nd);
    sc_all.input_mut(nd).assign(&xd);
    let mut out = Array2::zeros((bs, na));
    let mut grad = Array2::zeros((bs, na));
    let mut adam = Adam::new(&q, p.lr);
    let mut y = vec![0.0; n];
    let mut idx: Vec<usize> = (0..n).collect();
    for _ in 0..p.epochs {
        qt.assign(&q);
        qt.forward(&mut sc_all, nd);
        td_targets(tr, sc_all.output(nd), &allowed, clip, |j| ids.id(j), &mut y);
        shuffle(&mut idx, rng);
        for chunk in idx.chunks(bs) {
            let m = chunk.len();
            let u = db.group(&ids, chunk.iter().copied());
            db.gather_inputs(tr.x.view(), sc.input_mut(u));
            q.forward(&mut sc, u);
            db.expand(sc.output(u), out.view_mut());
            grad.fill(0.0);
            for (k, &i) in chunk.iter().enumerate() {
                let a = tr.actions[i];
                grad[[k, a]] = (out[[k, a]] - y[i]) / m as f64;
            }
            db.reduce(grad.view(), sc.output_grad_mut(u));
            q.backward(&mut sc, u);
            adam.step(&mut q, &sc.grads);
        }
    }
    Ok(QNets { q, g })
}

/// The final policy of trained Q networks: for tabular domains the `export` table (greedy
/// or softmax, [`Export`]) over the allowed actions at every observation, further
/// restricted to `familiar (n_obs, n_actions)` where that leaves an action; for continuous
/// domains the Q network at [`GREEDY_TEMPERATURE`], or at the softmax's temperature.
pub(crate) fn q_policy(
    nets: &QNets,
    data: &Dataset,
    threshold: f64,
    familiar: Option<&Array2<bool>>,
    export: Export,
) -> Result<Policy> {
    if data.n_obs().is_none() {
        let temperature = match export {
            Export::Greedy => GREEDY_TEMPERATURE,
            Export::Softmax(tau) => tau,
        };
        return Ok(Policy::Network(nets.q.to_network_policy(temperature)));
    }
    let x = obs_feature_matrix(data.domain)?;
    let qv = nets.q.predict(x.view())?;
    let mut gp = Array2::zeros(qv.dim());
    softmax_rows(nets.g.predict(x.view())?.view(), gp.view_mut());
    let mut mask = allowed_actions(&gp, threshold);
    if let Some(f) = familiar {
        for (mut m, fr) in mask.rows_mut().into_iter().zip(f.rows()) {
            if m.iter().zip(fr).any(|(&a, &b)| a && b) {
                m.zip_mut_with(&fr, |a, &b| *a = *a && b);
            }
        }
    }
    Ok(table_policy(export.table(&qv, &mask)))
}

/// G's fit, shared by every BCQ and MBS-QI pair of the same widths, epochs, learning rate
/// and batch: the `threshold` and MBS-QI's `beta` act only after it.
pub(crate) fn g_pretraining(
    hidden: &[usize],
    epochs: usize,
    lr: f64,
    batch: usize,
    seed: u32,
) -> Pretraining {
    Pretraining {
        targets: Targets::Actions,
        hidden: hidden.to_vec(),
        epochs,
        lr,
        batch,
        seed,
    }
}

/// BCQ's fit of G ([`g_pretraining`]) at the pair's widths, epochs, rate and batch.
pub(crate) fn pretraining(p: &BcqParams, seed: u32) -> Pretraining {
    g_pretraining(&p.hidden, p.epochs, p.lr, p.batch, seed)
}

/// Trains `bcq` on `data` from its fitted G ([`g_pretraining`]).
pub(crate) fn train(
    p: &BcqParams,
    data: &Dataset,
    g: Mlp,
    rng: &mut ChaCha20Rng,
) -> Result<Policy> {
    let tr = Transitions::from_dataset(data, "bcq")?;
    let qp = QParams {
        hidden: p.hidden.clone(),
        epochs: p.epochs,
        threshold: p.threshold,
        lr: p.lr,
        batch: p.batch,
    };
    let nets = fit_q(&qp, &tr, None, g, rng)?;
    let policy = q_policy(&nets, data, p.threshold, None, p.export)?;
    super::bc::checked(policy, data, "bcq")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::bc::tests::{sepsis_like, synthetic};
    use ndarray::array;
    use rand::SeedableRng;

    /// BCQ in one random stream: G fitted from `rng` first, as `algo::train` runs it.
    fn train(p: &BcqParams, data: &Dataset, rng: &mut ChaCha20Rng) -> Result<Policy> {
        let g = g_pretraining(&p.hidden, p.epochs, p.lr, p.batch, 0).fit(data, rng)?;
        super::train(p, data, g, rng)
    }

    /// [`super::fit_q`] in one random stream.
    fn fit_q(
        p: &QParams,
        tr: &Transitions,
        clip: Option<Clip<'_>>,
        rng: &mut ChaCha20Rng,
    ) -> Result<QNets> {
        let g = g_pretraining(&p.hidden, p.epochs, p.lr, p.batch, 0).fit_transitions(tr, rng);
        super::fit_q(p, tr, clip, g, rng)
    }

    fn params() -> BcqParams {
        BcqParams {
            hidden: vec![16, 16],
            epochs: 20,
            threshold: 0.3,
            lr: 3e-3,
            batch: 32,
            export: Export::Greedy,
        }
    }

    /// Per step: action 1 pays 1 at state 0, action 0 pays 1 at state 1 (else 0).
    fn reward(_last: bool, obs: u32, action: u32) -> f64 {
        if (obs == 0 && action == 1) || (obs == 1 && action == 0) {
            1.0
        } else {
            0.0
        }
    }

    /// Behaviour that rarely takes action 0 at state 1 (relative probability about 0.05).
    fn rare_better_action(o: u32) -> Vec<f64> {
        if o == 0 {
            vec![0.5, 0.5]
        } else {
            vec![0.05, 0.95]
        }
    }

    fn greedy(p: &Policy, o: u32) -> Vec<f64> {
        p.probs(o, &[], 2).unwrap()
    }

    #[test]
    fn a_softmax_export_samples_the_same_q_within_the_support() {
        let data = synthetic(300, 5, rare_better_action, reward, 2);
        let greedy_pol = train(&params(), &data, &mut ChaCha20Rng::seed_from_u64(3)).unwrap();
        let soft = BcqParams {
            export: Export::Softmax(0.1),
            ..params()
        };
        let pol = train(&soft, &data, &mut ChaCha20Rng::seed_from_u64(3)).unwrap();
        pol.validate(2).unwrap();
        // State 0: both actions allowed, so both get mass, more on the greedy one.
        let (p0, g0) = (greedy(&pol, 0), greedy(&greedy_pol, 0));
        assert!(p0[0] > 0.0 && p0[1] > 0.0 && p0[1] > p0[0], "{p0:?}");
        assert_eq!(g0, vec![0.0, 1.0]);
        // State 1: the rare action is outside the BCQ support and stays at exactly 0.
        assert_eq!(greedy(&pol, 1), vec![0.0, 1.0]);
        // The export is part of the pair: its key differs, the greedy default's does not.
        let json = |p: &BcqParams| serde_json::to_value(p).unwrap();
        assert!(json(&params()).get("export").is_none());
        assert_eq!(json(&soft)["export"], serde_json::json!({"softmax": 0.1}));
    }

    #[test]
    fn picks_the_better_action_within_the_support() {
        let data = synthetic(200, 5, |_| vec![0.5, 0.5], reward, 1);
        let pol = train(&params(), &data, &mut ChaCha20Rng::seed_from_u64(3)).unwrap();
        pol.validate(2).unwrap();
        assert_eq!(greedy(&pol, 0), vec![0.0, 1.0]);
        assert_eq!(greedy(&pol, 1), vec![1.0, 0.0]);
        // When the behaviour rarely takes the better action at state 1, its relative
        // probability (about 0.05 / 0.95) is under the threshold and BCQ stays in support.
        let data = synthetic(300, 5, rare_better_action, reward, 2);
        let pol = train(&params(), &data, &mut ChaCha20Rng::seed_from_u64(3)).unwrap();
        assert_eq!(greedy(&pol, 1), vec![0.0, 1.0]);
        assert_eq!(greedy(&pol, 0), vec![0.0, 1.0]);
        // Without the constraint (threshold 0) the better action is taken.
        let free = BcqParams {
            threshold: 0.0,
            ..params()
        };
        let pol = train(&free, &data, &mut ChaCha20Rng::seed_from_u64(3)).unwrap();
        assert_eq!(greedy(&pol, 1), vec![1.0, 0.0]);
    }

    /// The per-row loop of BCQ version 1: every network pass over all rows of the batch
    /// (or of the data). The reference the distinct-input [`fit_q`] is checked against.
    fn fit_q_per_row(
        p: &QParams,
        tr: &Transitions,
        clip: Option<Clip<'_>>,
        rng: &mut ChaCha20Rng,
    ) -> QNets {
        use crate::nn::gather_rows;
        let n = tr.len();
        let na = tr.n_actions;
        let g = crate::algo::softmax::fit_softmax(
            &g_pretraining(&p.hidden, p.epochs, p.lr, p.batch, 0).targets(tr),
            &p.hidden,
            p.epochs,
            p.lr,
            p.batch,
            tr,
            rng,
        );
        let mut gp = Array2::zeros((n, na));
        softmax_rows(g.predict(tr.x.view()).unwrap().view(), gp.view_mut());
        let allowed = allowed_actions(&gp, p.threshold);
        let mut q = Mlp::new(tr.dim(), &p.hidden, na, ACTIVATION, rng);
        let mut qt = q.clone();
        let bs = p.batch.clamp(1, n);
        let mut sc = Scratch::new(&q, bs);
        let mut sc_all = Scratch::new(&q, n);
        sc_all.input_mut(n).assign(&tr.x);
        let mut adam = Adam::new(&q, p.lr);
        let mut y = vec![0.0; n];
        let mut idx: Vec<usize> = (0..n).collect();
        for _ in 0..p.epochs {
            qt.assign(&q);
            qt.forward(&mut sc_all, n);
            td_targets(tr, sc_all.output(n), &allowed, clip, |j| j, &mut y);
            shuffle(&mut idx, rng);
            for chunk in idx.chunks(bs) {
                let m = chunk.len();
                gather_rows(tr.x.view(), chunk, sc.input_mut(m));
                q.forward(&mut sc, m);
                let (out, mut grad) = sc.output_and_grad(m);
                grad.fill(0.0);
                for (k, &i) in chunk.iter().enumerate() {
                    let a = tr.actions[i];
                    grad[[k, a]] = (out[[k, a]] - y[i]) / m as f64;
                }
                q.backward(&mut sc, m);
                adam.step(&mut q, &sc.grads);
            }
        }
        QNets { q, g }
    }

    #[test]
    fn distinct_q_training_follows_the_per_row_training() {
        // Same shuffles, targets and Adam steps; only the summation order of each gradient
        // differs. Over 3 epochs (3 target refreshes, about 150 Q steps and as many G
        // steps) both networks stay far below any tolerance a policy is compared at, with
        // and without MBS-QI's clip.
        let data = sepsis_like(200, 13, 4);
        let tr = Transitions::from_dataset(&data, "bcq").unwrap();
        let qp = QParams {
            hidden: vec![32, 32],
            epochs: 3,
            threshold: 0.3,
            lr: 1e-3,
            batch: 64,
        };
        let familiar = Array2::from_shape_fn((tr.len(), tr.n_actions), |(i, a)| (i + a) % 3 != 0);
        let mut trained = Vec::new();
        for clip in [
            None,
            Some(Clip {
                familiar: &familiar,
                floor: -1.0,
            }),
        ] {
            let rows = fit_q_per_row(&qp, &tr, clip, &mut ChaCha20Rng::seed_from_u64(7));
            let distinct = fit_q(&qp, &tr, clip, &mut ChaCha20Rng::seed_from_u64(7)).unwrap();
            let (gq, gg) = (
                crate::testutil::max_parameter_gap(&rows.q, &distinct.q),
                crate::testutil::max_parameter_gap(&rows.g, &distinct.g),
            );
            assert!(gq < 1e-9 && gg < 1e-9, "Q gap {gq:e}, G gap {gg:e}");
            trained.push(distinct.q);
        }
        // The clip reached the targets (so the clipped path was compared too).
        assert!(crate::testutil::max_parameter_gap(&trained[0], &trained[1]) > 1e-6);
    }

    #[test]
    fn q_values_reach_the_bellman_fixed_point() {
        // Two-step episodes 0 -> 1 under a uniform behaviour, per-step reward 1 for the
        // better action: Q(1, good) = 1, Q(1, bad) = 0, Q(0, good) = 1 + gamma,
        // Q(0, bad) = gamma.
        let mut data = synthetic(400, 2, |_| vec![0.5, 0.5], reward, 4);
        data.trajectories.retain(|t| t.steps[0].obs == 0);
        let tr = Transitions::from_dataset(&data, "bcq").unwrap();
        let p = params();
        let qp = QParams {
            hidden: p.hidden.clone(),
            epochs: 40,
            threshold: p.threshold,
            lr: p.lr,
            batch: p.batch,
        };
        let nets = fit_q(&qp, &tr, None, &mut ChaCha20Rng::seed_from_u64(5)).unwrap();
        let q = nets
            .q
            .predict(crate::nn::obs_feature_matrix(data.domain).unwrap().view())
            .unwrap();
        let expected = [[GAMMA, 1.0 + GAMMA], [1.0, 0.0]];
        for o in 0..2 {
            for a in 0..2 {
                let err = (q[[o, a]] - expected[o][a]).abs();
                assert!(
                    err < 0.05,
                    "Q({o},{a}) = {} vs {}",
                    q[[o, a]],
                    expected[o][a]
                );
            }
        }
    }

    #[test]
    fn clipped_actions_are_worth_the_floor_not_zero() {
        // Allowed: actions 0 and 1; familiar: 0 and 2. Q(0) = -0.5 is the only familiar
        // allowed value: it beats the floor -1. (Worth 0, the unfamiliar action 1 would
        // win with 0 > -0.5.)
        let q = array![-0.5, 1.0, 0.3];
        let allowed = array![true, true, false];
        let familiar = array![true, false, true];
        let clip = Some((familiar.view(), -1.0));
        assert_eq!(bootstrap(q.view(), allowed.view(), clip), -0.5);
        assert_eq!(bootstrap(q.view(), allowed.view(), None), 1.0);
        let none = array![false, false, true];
        assert_eq!(
            bootstrap(q.view(), allowed.view(), Some((none.view(), -1.0))),
            -1.0
        );
        let nothing = array![false, false, false];
        assert_eq!(bootstrap(q.view(), nothing.view(), None), 0.0);
        assert_eq!(bootstrap(q.view(), nothing.view(), clip), -1.0);
    }

    #[test]
    fn allowed_and_greedy_helpers() {
        let p = array![[0.5, 0.1, 0.4], [0.0, 0.0, 1.0]];
        let a = allowed_actions(&p, 0.3);
        assert_eq!(a, array![[true, false, true], [false, false, true]]);
        let q = array![[1.0, 5.0, 1.0], [2.0, 2.0, 0.0]];
        let all = Array2::from_elem((2, 3), true);
        assert_eq!(
            greedy_table(&q, &a),
            array![[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
        );
        assert_eq!(
            greedy_table(&q, &all),
            array![[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]
        );
    }

    #[test]
    fn deterministic_and_timed() {
        let data = sepsis_like(500, 13, 3);
        let crate::algo::AlgoConfig::Bcq(p) =
            crate::algo::AlgoConfig::from_params("bcq", &Default::default()).unwrap()
        else {
            panic!()
        };
        let t = std::time::Instant::now();
        let a = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(1)).unwrap();
        println!(
            "bcq default params on {} transitions: {:.3} s",
            data.transitions(),
            t.elapsed().as_secs_f64()
        );
        a.validate(8).unwrap();
        let small = synthetic(40, 4, |_| vec![0.5, 0.5], reward, 9);
        let short = BcqParams {
            epochs: 3,
            ..params()
        };
        let x = train(&short, &small, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        let y = train(&short, &small, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        assert_eq!(x, y);
    }
}
