//! `pois`, `bc_pois`, `bc_mini_pois`: policy optimisation through importance sampling
//! (Metelli et al. 2018, in the form of Futoma et al. 2020 without the generative model).
//!
//! A softmax policy network maximises `J = V_hat - ess_penalty / ESS` on the training
//! trajectories, where
//! - `V_hat = sum_i w_i G_i / sum_i w_i` is the weighted (self-normalised) IS estimate of
//!   the undiscounted return `G_i`; WIS rather than plain IS because its gradient is
//!   centred (`G_i - V_hat`), which keeps full-batch and 4-trajectory steps stable;
//! - `w_i = prod_t pi(a_t|s_t) / pi_b~(a_t|s_t)`, clipped like the authors' estimators to
//!   `[1e-16, 1e3]` (a clipped weight passes no gradient);
//! - `ESS = (sum_i w_i)^2 / sum_i w_i^2`.
//!
//! Safety threshold: behaviour probabilities below `safety` are zeroed and the rest
//! renormalised (`pi_b~`). The policy class is the softmax restricted to the same safe
//! actions at every logged step, so a trajectory that logged an unsafe action has weight
//! 0 exactly; the final tabular policy is masked per observation as in `bc`.
//!
//! Gradients: `dJ/dw_i = (G_i - V)/S1 - lambda (2 w_i / S1^2 - 2 S2 / S1^3)` with
//! `S1 = sum w`, `S2 = sum w^2`, and `dw_i/dz_t = w_i (onehot(a_t) - pi_t)` through the
//! log-probabilities of step `t`'s logits `z_t`.
//!
//! Each step runs the network once per distinct observation of its trajectories
//! ([`crate::nn::DistinctBatch`]) and sums the rows' logit gradients onto it.
//!
//! One epoch is one pass over the trajectories in steps of `batch` trajectories in an
//! order shuffled by the rng (`batch = 0`: all of them, one step per epoch, as in the
//! full-data objective of POIS and POPCORN). `bc_pois` and `bc_mini_pois` start from `bc`
//! with the same hidden widths, safety threshold, learning rate and number of epochs, with
//! minibatches of [`BC_BATCH`] transitions (`PoisParams` has no BC batch size): the
//! [`bc_pretraining`], a `pretrain` task shared with every pair of the same BC parameters
//! (version 3; `super::pretrain` says why that is the authors' behaviour too).

use serde::{Deserialize, Serialize};
use std::ops::Range;

use ndarray::{Array2, ArrayView2, ArrayViewMut2, Axis, Slice};
use rand_chacha::ChaCha20Rng;

use super::bc::{BcParams, masked_policy};
use super::hyperparams::{self as hp, Hyperparams, hidden_64, lr_default};
use super::pretrain::{Pretraining, Targets};
use super::recipe::{Form, Recipe};
use super::softmax::{ACTIVATION, allowed, safe_behavior};
use crate::data::{Dataset, Policy};
use crate::error::Result;
use crate::nn::{
    Adam, DistinctBatch, InputIds, Mlp, Scratch, Transitions, masked_log_softmax_row, shuffle,
};

/// POIS and its BC-initialised variants (paper grid: hidden x epochs x safety x
/// ess_penalty 0/0.01/0.05). `batch` counts trajectories; 0 means the whole train set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoisParams {
    /// Hidden layer widths.
    #[serde(default = "hidden_64")]
    pub hidden: Vec<usize>,
    /// Passes over the data.
    #[serde(default = "BcParams::epochs_default")]
    pub epochs: usize,
    /// Behaviour probabilities below this are zeroed and the rest renormalised.
    #[serde(default = "BcParams::safety_default")]
    pub safety: f64,
    /// Weight of the 1/ESS penalty.
    #[serde(default = "PoisParams::ess_default")]
    pub ess_penalty: f64,
    /// Adam learning rate.
    #[serde(default = "lr_default")]
    pub lr: f64,
    /// Trajectories per gradient step; 0 = all (POIS, BC+POIS), 4 for BC+mini-POIS.
    #[serde(default)]
    pub batch: usize,
    /// Trained as the paper's text says (default) or as the authors' code does
    /// ([`Recipe`]: the safety mask and the objective).
    #[serde(default, skip_serializing_if = "Recipe::is_paper")]
    pub recipe: Recipe,
}
impl PoisParams {
    fn ess_default() -> f64 {
        0.01
    }
}

impl Hyperparams for PoisParams {
    fn check(&self) -> Result<()> {
        hp::hidden(&self.hidden)?;
        hp::epochs(self.epochs)?;
        hp::prob("safety", self.safety)?;
        hp::pos(
            "ess_penalty",
            self.ess_penalty >= 0.0,
            "must be non-negative",
        )?;
        hp::pos("lr", self.lr > 0.0, "must be positive")?;
        hp::batch(self.batch, true)
    }
}

/// How the policy network starts.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Start {
    /// Random initialisation (`pois`).
    Random,
    /// The fitted network of [`bc_pretraining`] (`bc_pois`, `bc_mini_pois`).
    Bc(Mlp),
}

/// The BC initialisation of `bc_pois` and `bc_mini_pois`: BC with the pair's widths,
/// epochs, safety and learning rate, in minibatches of [`BC_BATCH`] transitions. It is the
/// very fit of the `bc` pair of those parameters at BC's default batch, so one serves both.
pub(crate) fn bc_pretraining(p: &PoisParams, seed: u32) -> Pretraining {
    Pretraining {
        targets: Targets::Behavior {
            safety: p.recipe.safety(p.safety),
        },
        hidden: p.hidden.clone(),
        epochs: p.epochs,
        lr: p.lr,
        batch: BC_BATCH,
        seed,
    }
}

/// Minibatch size (transitions) of the BC initialisation.
pub(crate) const BC_BATCH: usize = 64;

/// Trajectories per step of `bc_mini_pois` when the pair does not set `batch`.
pub(crate) const MINI_BATCH: usize = 4;

/// `bc_mini_pois`'s own default, filled into its parameter object before decoding:
/// `batch` is [`MINI_BATCH`] trajectories, not `PoisParams`'s 0 (all of them).
pub(crate) fn mini_defaults(params: &mut serde_json::Map<String, serde_json::Value>) {
    if !params.contains_key("batch") {
        params.insert("batch".into(), serde_json::json!(MINI_BATCH));
    }
}

/// Cumulative importance weights are clipped to `[W_MIN, cap]` ([`Form::cap`]: `1e3`, or
/// the authors' `1e2` for minibatches), as the authors do.
const W_MIN: f64 = 1e-16;

/// The fixed per-row and per-trajectory quantities of the objective.
#[derive(Debug, Clone)]
pub(crate) struct PoisData {
    /// Logged action per row.
    actions: Vec<usize>,
    /// `ln pi_b~(a_t|s_t)` per row; `-inf` when the logged action is unsafe.
    log_b: Vec<f64>,
    /// Safe actions per row, `(n, n_actions)`.
    allow: Array2<bool>,
    /// Row range of each trajectory.
    trajs: Vec<Range<usize>>,
    /// Undiscounted return of each trajectory.
    returns: Vec<f64>,
}

impl PoisData {
    /// Derives the objective's data from `tr` under `safety`.
    pub(crate) fn new(tr: &Transitions, safety: f64) -> PoisData {
        let (n, na) = (tr.len(), tr.n_actions);
        let mut safe = ndarray::Array1::zeros(na);
        let mut allow = Array2::from_elem((n, na), false);
        let mut log_b = Vec::with_capacity(n);
        for (i, b) in tr.behavior.rows().into_iter().enumerate() {
            safe_behavior(b, safety, safe.view_mut());
            let any = b.iter().any(|&p| allowed(p, safety));
            for a in 0..na {
                allow[[i, a]] = if any {
                    allowed(b[a], safety)
                } else {
                    b[a] > 0.0
                };
            }
            let pb = safe[tr.actions[i]];
            log_b.push(if pb > 0.0 { pb.ln() } else { f64::NEG_INFINITY });
        }
        PoisData {
            actions: tr.actions.clone(),
            log_b,
            allow,
            trajs: tr.trajs.clone(),
            returns: tr
                .trajs
                .iter()
                .map(|r| tr.rewards[r.clone()].iter().sum())
                .collect(),
        }
    }
}

/// Working buffers of [`objective`], allocated once.
#[derive(Debug, Clone)]
pub(crate) struct Work {
    /// Policy probabilities of the batch rows, `(max_rows, n_actions)`.
    probs: Array2<f64>,
    /// Logits of one row.
    z: Vec<f64>,
    /// Safe-action mask of one row.
    mask: Vec<bool>,
    /// Log-probabilities of one row.
    lp: Vec<f64>,
    /// Weight of each batch trajectory.
    w: Vec<f64>,
    /// Whether each batch trajectory's weight passes gradient (not clipped, not zero).
    live: Vec<bool>,
    /// Return of each batch trajectory.
    g: Vec<f64>,
    /// `dJ/dw` of each batch trajectory.
    slopes: Vec<f64>,
}

impl Work {
    pub(crate) fn new(max_rows: usize, n_actions: usize, max_trajs: usize) -> Work {
        Work {
            probs: Array2::zeros((max_rows, n_actions)),
            z: vec![0.0; n_actions],
            mask: vec![false; n_actions],
            lp: vec![0.0; n_actions],
            w: Vec::with_capacity(max_trajs),
            live: Vec::with_capacity(max_trajs),
            g: Vec::with_capacity(max_trajs),
            slopes: Vec::with_capacity(max_trajs),
        }
    }
}

/// The POIS objective `J` ([`Form`]) of the trajectories `batch` (indices into `pd.trajs`) whose rows,
/// concatenated in that order, have logits `logits (m, n_actions)`. Writes `-dJ/dlogits`
/// (the gradient of the loss to minimise) into `grad (m, n_actions)`. Returns `None`, with
/// a zero gradient, when every weight is zero.
pub(crate) fn objective(
    logits: ArrayView2<f64>,
    batch: &[usize],
    pd: &PoisData,
    form: &Form,
    mut grad: ArrayViewMut2<f64>,
    work: &mut Work,
) -> Option<f64> {
    let na = logits.ncols();
    work.w.clear();
    work.live.clear();
    let (lo, hi) = (W_MIN.ln(), form.cap.ln());
    let mut r = 0;
    for &ti in batch {
        let mut logw = 0.0;
        let mut dead = false;
        for row in pd.trajs[ti].clone() {
            for a in 0..na {
                work.z[a] = logits[[r, a]];
                work.mask[a] = pd.allow[[row, a]];
            }
            masked_log_softmax_row(&work.z, &work.mask, &mut work.lp);
            for a in 0..na {
                work.probs[[r, a]] = work.lp[a].exp();
            }
            if pd.log_b[row] == f64::NEG_INFINITY {
                dead = true;
            } else {
                logw += work.lp[pd.actions[row]] - pd.log_b[row];
            }
            r += 1;
        }
        if dead {
            work.w.push(0.0);
            work.live.push(false);
        } else {
            work.w.push(logw.clamp(lo, hi).exp());
            work.live.push(logw > lo && logw < hi);
        }
    }
    debug_assert_eq!(r, logits.nrows());
    work.g.clear();
    work.g.extend(batch.iter().map(|&ti| pd.returns[ti]));
    let Some(j) = form.value_and_slopes(&work.w, &work.g, &mut work.slopes) else {
        grad.fill(0.0);
        return None;
    };
    let mut r = 0;
    for (k, &ti) in batch.iter().enumerate() {
        let w = work.w[k];
        let djdw = work.slopes[k];
        let scale = if work.live[k] { -djdw * w } else { 0.0 };
        for row in pd.trajs[ti].clone() {
            let a_t = pd.actions[row];
            for a in 0..na {
                let onehot = if a == a_t { 1.0 } else { 0.0 };
                grad[[r, a]] = if pd.allow[[row, a]] {
                    scale * (onehot - work.probs[[r, a]])
                } else {
                    0.0
                };
            }
            r += 1;
        }
    }
    Some(j)
}

/// Trains a POIS-family policy on `data`.
pub(crate) fn train(
    p: &PoisParams,
    start: Start,
    data: &Dataset,
    rng: &mut ChaCha20Rng,
) -> Result<Policy> {
    let tr = Transitions::from_dataset(data, "pois")?;
    let net = fit_pois(p, start, &tr, rng);
    let policy = masked_policy(&net, data, &tr, p.recipe.safety(p.safety))?;
    super::bc::checked(policy, data, "pois")
}

/// The POIS training loop on `tr`; returns the policy network (logits).
pub(crate) fn fit_pois(
    p: &PoisParams,
    start: Start,
    tr: &Transitions,
    rng: &mut ChaCha20Rng,
) -> Mlp {
    let pd = PoisData::new(tr, p.recipe.safety(p.safety));
    let mut net = match start {
        Start::Random => Mlp::new(tr.dim(), &p.hidden, tr.n_actions, ACTIVATION, rng),
        Start::Bc(net) => net,
    };
    let nt = pd.trajs.len();
    let bs = if p.batch == 0 || p.batch >= nt {
        nt
    } else {
        p.batch
    };
    let mut lens: Vec<usize> = pd.trajs.iter().map(|r| r.len()).collect();
    lens.sort_unstable_by(|a, b| b.cmp(a));
    let max_rows: usize = lens[..bs].iter().sum();
    let ids = InputIds::new(tr.x.view());
    let mut db = DistinctBatch::new(&ids);
    let mut sc = Scratch::new(&net, max_rows.min(ids.n_distinct()));
    let mut logits = Array2::zeros((max_rows, tr.n_actions));
    let mut grad = Array2::zeros((max_rows, tr.n_actions));
    let mut work = Work::new(max_rows, tr.n_actions, bs);
    let mut adam = Adam::new(&net, p.lr);
    let form = p.recipe.objective(p.ess_penalty, bs == nt);
    let mut order: Vec<usize> = (0..nt).collect();
    let head = |m: usize| Slice::from(..m);
    for _ in 0..p.epochs {
        if bs < nt {
            shuffle(&mut order, rng);
        }
        for chunk in order.chunks(bs) {
            // One forward and backward pass per distinct observation of the chunk; the
            // objective reads every row's logits and its gradient is summed per input.
            let u = db.group(&ids, chunk.iter().flat_map(|&ti| pd.trajs[ti].clone()));
            let m = db.rows();
            db.gather_inputs(tr.x.view(), sc.input_mut(u));
            net.forward(&mut sc, u);
            db.expand(sc.output(u), logits.view_mut());
            let live = objective(
                logits.slice_axis(Axis(0), head(m)),
                chunk,
                &pd,
                &form,
                grad.slice_axis_mut(Axis(0), head(m)),
                &mut work,
            );
            if live.is_some() {
                db.reduce(grad.view(), sc.output_grad_mut(u));
                net.backward(&mut sc, u);
                adam.step(&mut net, &sc.grads);
            }
        }
    }
    net
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::bc::tests::{sepsis_like, synthetic};
    use crate::data::{DomainKind, Step, Trajectory};
    use rand::{Rng, SeedableRng};

    /// Which start, for the one-stream trainings below.
    #[derive(Clone, Copy)]
    enum Init {
        Random,
        Bc,
    }

    /// A POIS-family training in one random stream: the BC fit drawn from `rng` first, as
    /// `algo::train` runs it.
    fn train(p: &PoisParams, init: Init, data: &Dataset, rng: &mut ChaCha20Rng) -> Result<Policy> {
        let start = match init {
            Init::Random => Start::Random,
            Init::Bc => Start::Bc(bc_pretraining(p, 0).fit(data, rng)?),
        };
        super::train(p, start, data, rng)
    }

    /// The paper's objective at penalty `lambda`.
    fn paper(lambda: f64) -> Form {
        Recipe::Paper.objective(lambda, true)
    }

    fn step(action: u32, reward: f64) -> Step {
        Step {
            obs: 0,
            features: vec![0.0; 4],
            action,
            reward,
            behavior: vec![0.6, 0.395, 0.005],
            full_state: None,
        }
    }

    #[test]
    fn objective_gradient_matches_finite_differences() {
        // TutorBot shape (3 actions); with safety 0.01 action 2 is unsafe.
        let traj = |id, steps| Trajectory { id, steps };
        let data = Dataset {
            domain: DomainKind::Tutorbot,
            trajectories: vec![
                traj(0, vec![step(0, 0.0), step(1, 1.0)]),
                traj(1, vec![step(1, -1.0)]),
                // Logs the unsafe action: weight 0.
                traj(2, vec![step(2, 5.0)]),
                traj(3, vec![step(1, 0.5), step(0, 0.2), step(0, 0.0)]),
            ],
        };
        let tr = Transitions::from_dataset(&data, "pois").unwrap();
        let pd = PoisData::new(&tr, 0.01);
        assert_eq!(pd.log_b[3], f64::NEG_INFINITY);
        assert!((pd.log_b[0] - (0.6f64 / 0.995).ln()).abs() < 1e-15);
        let batch = [0usize, 1, 2, 3];
        let m = tr.len();
        let mut rng = ChaCha20Rng::seed_from_u64(4);
        let z = Array2::from_shape_fn((m, 3), |_| rng.random::<f64>() * 2.0 - 1.0);
        let mut work = Work::new(m, 3, 4);
        let mut grad = Array2::zeros((m, 3));
        let mut tmp = Array2::zeros((m, 3));
        for lambda in [0.0, 0.05, 0.7] {
            objective(
                z.view(),
                &batch,
                &pd,
                &paper(lambda),
                grad.view_mut(),
                &mut work,
            )
            .unwrap();
            let mut worst: f64 = 0.0;
            for r in 0..m {
                for a in 0..3 {
                    let mut up = z.clone();
                    up[[r, a]] += 1e-6;
                    let mut down = z.clone();
                    down[[r, a]] -= 1e-6;
                    let ju = objective(
                        up.view(),
                        &batch,
                        &pd,
                        &paper(lambda),
                        tmp.view_mut(),
                        &mut work,
                    );
                    let jd = objective(
                        down.view(),
                        &batch,
                        &pd,
                        &paper(lambda),
                        tmp.view_mut(),
                        &mut work,
                    );
                    let fd = -(ju.unwrap() - jd.unwrap()) / 2e-6;
                    let an = grad[[r, a]];
                    worst = worst.max((fd - an).abs() / (fd.abs() + an.abs()).max(1e-6));
                }
            }
            assert!(
                worst < 1e-5,
                "lambda {lambda}: worst relative error {worst:e}"
            );
            assert!(grad.iter().any(|&g| g.abs() > 1e-3));
        }
        // The unsafe trajectory and the unsafe action get no gradient.
        assert!(grad.row(3).iter().all(|&g| g == 0.0));
        assert!(grad.column(2).iter().all(|&g| g == 0.0));
        // J itself: all weights equal to 1 at logits that reproduce pi_b~ gives the mean
        // return of the live trajectories minus lambda / ESS.
        let mut zb = Array2::zeros((m, 3));
        for mut row in zb.rows_mut() {
            row[0] = (0.6f64 / 0.995).ln();
            row[1] = (0.395f64 / 0.995).ln();
        }
        let j = objective(
            zb.view(),
            &batch,
            &pd,
            &paper(0.3),
            grad.view_mut(),
            &mut work,
        )
        .unwrap();
        let mean = (1.0 - 1.0 + 0.7) / 3.0;
        assert!((j - (mean - 0.3 / 3.0)).abs() < 1e-12, "{j}");
    }

    /// The parameter gradient of one POIS step on trajectories `chunk`, row by row (the
    /// pre-distinct code path) and over distinct observations.
    fn step_gradients(net: &Mlp, tr: &Transitions, pd: &PoisData, chunk: &[usize]) -> (Mlp, Mlp) {
        let rows: Vec<usize> = chunk.iter().flat_map(|&ti| pd.trajs[ti].clone()).collect();
        let m = rows.len();
        let na = tr.n_actions;
        let mut work = Work::new(m, na, chunk.len());
        let mut sc = Scratch::new(net, m);
        crate::nn::gather_rows(tr.x.view(), &rows, sc.input_mut(m));
        net.forward(&mut sc, m);
        let (out, grad) = sc.output_and_grad(m);
        let j_rows = objective(out, chunk, pd, &paper(0.3), grad, &mut work).unwrap();
        net.backward(&mut sc, m);
        let per_row = sc.grads.clone();

        let ids = InputIds::new(tr.x.view());
        let mut db = DistinctBatch::new(&ids);
        let u = db.group(&ids, rows.iter().copied());
        assert!(u < m, "{u} distinct inputs in {m} rows");
        let mut sc = Scratch::new(net, u);
        db.gather_inputs(tr.x.view(), sc.input_mut(u));
        net.forward(&mut sc, u);
        let mut logits = Array2::zeros((m, na));
        let mut g = Array2::zeros((m, na));
        db.expand(sc.output(u), logits.view_mut());
        let j_distinct = objective(
            logits.view(),
            chunk,
            pd,
            &paper(0.3),
            g.view_mut(),
            &mut work,
        );
        assert_eq!(Some(j_rows), j_distinct);
        db.reduce(g.view(), sc.output_grad_mut(u));
        net.backward(&mut sc, u);
        (per_row, sc.grads.clone())
    }

    #[test]
    fn distinct_observation_gradient_equals_the_per_transition_gradient() {
        let data = sepsis_like(300, 13, 5);
        let tr = Transitions::from_dataset(&data, "pois").unwrap();
        let pd = PoisData::new(&tr, 0.01);
        let mut rng = ChaCha20Rng::seed_from_u64(8);
        let mut net = Mlp::new(tr.dim(), &[64, 64], tr.n_actions, ACTIVATION, &mut rng);
        for w in net.layers[2].w.iter_mut() {
            *w *= 20.0;
        }
        let all: Vec<usize> = (0..pd.trajs.len()).collect();
        let mut order = all.clone();
        shuffle(&mut order, &mut rng);
        for chunk in [&all[..], &order[..40], &order[40..44]] {
            let (a, b) = step_gradients(&net, &tr, &pd, chunk);
            let mut worst: f64 = 0.0;
            let mut scale: f64 = 0.0;
            for (la, lb) in a.layers.iter().zip(&b.layers) {
                for (p, q) in la.w.iter().zip(&lb.w).chain(la.b.iter().zip(&lb.b)) {
                    worst = worst.max((p - q).abs());
                    scale = scale.max(p.abs());
                }
            }
            assert!(scale > 1e-6, "trivial gradient");
            assert!(
                worst < 1e-12,
                "{} trajectories: {worst:e} (scale {scale:e})",
                chunk.len()
            );
        }
    }

    fn params(batch: usize, epochs: usize, ess_penalty: f64) -> PoisParams {
        PoisParams {
            hidden: vec![16, 16],
            epochs,
            safety: 0.0,
            ess_penalty,
            lr: 3e-3,
            batch,
            recipe: Recipe::Paper,
        }
    }

    /// Bandit-like chain data: one-step episodes, uniform behaviour, reward 1 for action 1
    /// at state 0 and for action 0 at state 1.
    fn bandit() -> Dataset {
        let reward = |_: bool, o: u32, a: u32| {
            if (o == 0 && a == 1) || (o == 1 && a == 0) {
                1.0
            } else {
                0.0
            }
        };
        synthetic(200, 1, |_| vec![0.5, 0.5], reward, 6)
    }

    fn good_prob(p: &Policy) -> [f64; 2] {
        [
            p.probs(0, &[], 2).unwrap()[1],
            p.probs(1, &[], 2).unwrap()[0],
        ]
    }

    #[test]
    fn moves_toward_the_better_action() {
        let data = bandit();
        let mini = train(
            &params(4, 10, 0.0),
            Init::Bc,
            &data,
            &mut ChaCha20Rng::seed_from_u64(1),
        )
        .unwrap();
        mini.validate(2).unwrap();
        let g = good_prob(&mini);
        assert!(g[0] > 0.9 && g[1] > 0.9, "bc_mini_pois: {g:?}");
        // Full-batch POIS from a random start takes one step per epoch: it moves, slowly.
        let full = train(
            &params(0, 40, 0.0),
            Init::Random,
            &data,
            &mut ChaCha20Rng::seed_from_u64(1),
        )
        .unwrap();
        let g = good_prob(&full);
        assert!(g[0] > 0.7 && g[1] > 0.7, "pois: {g:?}");
        // A strong ESS penalty keeps the policy closer to the behaviour.
        let held = train(
            &params(4, 10, 5.0),
            Init::Bc,
            &data,
            &mut ChaCha20Rng::seed_from_u64(1),
        )
        .unwrap();
        let h = good_prob(&held);
        let m = good_prob(&mini);
        println!("pi(good): bc_mini_pois {m:?}, pois full batch {g:?}, ess_penalty 5 {h:?}");
        assert!(h[0] < m[0] && h[1] < m[1], "penalised {h:?} vs free {m:?}");
    }

    #[test]
    fn the_authors_recipe_ignores_safety_and_trains_its_own_objective() {
        let data = sepsis_like(300, 13, 3);
        let with = |safety: f64, recipe: Recipe| PoisParams {
            safety,
            recipe,
            ..params(4, 3, 0.05)
        };
        let run =
            |p: &PoisParams| train(p, Init::Bc, &data, &mut ChaCha20Rng::seed_from_u64(5)).unwrap();
        // Under the authors' code the safety threshold changes nothing: the BC fit, the
        // weights and the export all run at 0, and so share the BC fit's key.
        let a05 = run(&with(0.05, Recipe::Authors));
        assert_eq!(a05, run(&with(0.0, Recipe::Authors)));
        assert_eq!(
            bc_pretraining(&with(0.05, Recipe::Authors), 0),
            bc_pretraining(&with(0.0, Recipe::Paper), 0)
        );
        // At safety 0 the two recipes differ only in the objective, and that shows.
        let p0 = run(&with(0.0, Recipe::Paper));
        assert_ne!(a05, p0);
        // The paper's text at 0.05 masks what the authors' code does not.
        assert_ne!(run(&with(0.05, Recipe::Paper)), p0);
        // The default recipe stays out of the parameters, hence out of every key.
        let json = serde_json::to_value(with(0.05, Recipe::Paper)).unwrap();
        assert!(json.get("recipe").is_none());
        let json = serde_json::to_value(with(0.05, Recipe::Authors)).unwrap();
        assert_eq!(json["recipe"], "authors");
    }

    #[test]
    fn deterministic_and_timed() {
        let data = sepsis_like(500, 13, 3);
        for name in ["pois", "bc_pois", "bc_mini_pois"] {
            let cfg = crate::algo::AlgoConfig::from_params(name, &Default::default()).unwrap();
            let t = std::time::Instant::now();
            let a = crate::algo::train(&cfg, &data, &mut ChaCha20Rng::seed_from_u64(1)).unwrap();
            println!(
                "{name} default params on {} transitions: {:.3} s",
                data.transitions(),
                t.elapsed().as_secs_f64()
            );
            a.validate(8).unwrap();
        }
        let small = bandit();
        let p = params(4, 2, 0.01);
        let x = train(&p, Init::Bc, &small, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        let y = train(&p, Init::Bc, &small, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        assert_eq!(x, y);
    }
}
