//! Fitted Q evaluation of the evaluation policy `pi` on logged transitions.
//!
//! Tabular domains (Sepsis, chain): `Q` is an `(n_obs, n_actions)` table, initialised to 0
//! and swept (Jacobi) as
//! `Q(s,a) <- mean over logged (s,a,r,s') of [r + gamma (1 - done) sum_a' pi(a'|s') Q(s',a')]`
//! until no entry moves by more than `fqe_tolerance` or `fqe_iterations` sweeps ran. Pairs
//! never logged keep `Q = 0`. The last step of a trajectory is the `done` transition.
//!
//! Continuous domains (TutorBot, `obs = 0`): linear FQE on `Step::features`. The feature
//! map is `phi(s, a) = e_a (x) [features, 1]`, so the normal equations split into one ridge
//! regression per action (`(X_a^T X_a + ridge I) theta_a = X_a^T y_a`), re-solved each sweep
//! for the targets `y = r + gamma (1 - done) sum_a' pi(a'|s') phi(s',a') . theta`. Actions
//! never logged get `theta_a = 0` (with `ridge > 0`).
//!
//! The estimate is the mean over trajectories of `V(s_0) = sum_a pi(a|s_0) Q(s_0, a)`; the
//! bootstrap resamples these per-trajectory values and reuses the model fitted once on the
//! whole evaluation set.

use super::weights::PolicyPass;
use super::{OpeConfig, Terms};
use crate::data::{Dataset, Policy};
use crate::{Error, Result};

/// A fitted Q function.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub(crate) enum QModel {
    /// Row-major `(n_obs, n_actions)` table.
    Table {
        /// Columns.
        n_actions: usize,
        /// The table.
        q: Vec<f64>,
    },
    /// `n_actions` blocks of `n_features + 1` coefficients (features, then intercept).
    Linear {
        /// Blocks.
        n_actions: usize,
        /// The coefficients.
        theta: Vec<f64>,
    },
}

impl QModel {
    /// Number of actions.
    pub(crate) fn n_actions(&self) -> usize {
        match self {
            QModel::Table { n_actions, .. } | QModel::Linear { n_actions, .. } => *n_actions,
        }
    }

    /// Errors unless [`QModel::q_into`] can read this observation (a decoded model).
    pub(crate) fn check(&self, obs: u32, features: &[f64]) -> Result<()> {
        let ok = match self {
            QModel::Table { n_actions, q } => (obs as usize + 1) * n_actions <= q.len(),
            QModel::Linear { n_actions, theta } => (features.len() + 1) * n_actions == theta.len(),
        };
        if ok {
            Ok(())
        } else {
            Err(Error::Data(format!(
                "a Q-function of {} actions cannot read observation {obs} with {} features",
                self.n_actions(),
                features.len()
            )))
        }
    }

    /// `Q(s, a)` for every action into `out` (length `n_actions`).
    pub(crate) fn q_into(&self, obs: u32, features: &[f64], out: &mut [f64]) {
        match self {
            QModel::Table { n_actions, q } => {
                let o = obs as usize * n_actions;
                out.copy_from_slice(&q[o..o + n_actions]);
            }
            QModel::Linear { n_actions, theta } => {
                let d = features.len() + 1;
                for (a, o) in out.iter_mut().enumerate().take(*n_actions) {
                    *o = linear(&theta[a * d..(a + 1) * d], features);
                }
            }
        }
    }
}

fn linear(theta: &[f64], x: &[f64]) -> f64 {
    let d = x.len();
    theta[..d].iter().zip(x).map(|(t, v)| t * v).sum::<f64>() + theta[d]
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Fits `Q^pi` on `data`, reading `pi` at every step from the pass.
pub(crate) fn fit(
    data: &Dataset,
    policy: &Policy,
    pass: &PolicyPass,
    cfg: &OpeConfig,
) -> Result<QModel> {
    match (data.n_obs(), policy) {
        (Some(n_obs), Policy::Table { .. }) => {
            for t in &data.trajectories {
                if let Some(s) = t.steps.iter().find(|s| s.obs as usize >= n_obs) {
                    return Err(Error::Data(format!(
                        "trajectory {}: observation {} outside the domain's {n_obs}",
                        t.id, s.obs
                    )));
                }
            }
            Ok(fit_table(data, pass, n_obs, cfg))
        }
        (Some(_), Policy::Network(_)) => Err(Error::Data(
            "fqe on a tabular domain needs a table policy (tabulate the network first)".into(),
        )),
        (None, _) => fit_linear(data, pass, cfg),
    }
}

fn fit_table(data: &Dataset, pass: &PolicyPass, n_obs: usize, cfg: &OpeConfig) -> QModel {
    let na = pass.n_actions;
    // The transitions flattened once: (s, a) cell, reward and next observation. A table
    // policy's row at a step depends on the observation only, so `V(s') = sum_a' pi(a'|s')
    // Q(s', a')` is computed once per distinct next observation and sweep, with the very
    // same products and sums as per transition: the sweeps are bit-identical to the
    // per-transition form.
    const DONE: u32 = u32::MAX;
    let n: usize = data.trajectories.iter().map(|t| t.steps.len()).sum();
    let mut cell = Vec::with_capacity(n);
    let mut reward = Vec::with_capacity(n);
    let mut next_obs = Vec::with_capacity(n);
    let mut count = vec![0usize; n_obs * na];
    // Each next observation's policy row (the first logged one) and the observations to
    // evaluate each sweep.
    let mut pi_row: Vec<Option<&[f64]>> = vec![None; n_obs];
    let mut targets = Vec::new();
    for (traj, pi) in data.trajectories.iter().zip(&pass.pi) {
        for (t, s) in traj.steps.iter().enumerate() {
            let c = s.obs as usize * na + s.action as usize;
            count[c] += 1;
            cell.push(c);
            reward.push(s.reward);
            match traj.steps.get(t + 1) {
                Some(s2) => {
                    let o2 = s2.obs as usize;
                    let row = &pi[(t + 1) * na..(t + 2) * na];
                    match pi_row[o2] {
                        None => {
                            pi_row[o2] = Some(row);
                            targets.push(o2);
                        }
                        Some(r) => debug_assert_eq!(r, row, "a table policy's row per observation"),
                    }
                    next_obs.push(s2.obs);
                }
                None => next_obs.push(DONE),
            }
        }
    }
    let mut v = vec![0.0; n_obs];
    let mut q = vec![0.0; n_obs * na];
    let mut next = vec![0.0; n_obs * na];
    for _ in 0..cfg.fqe_iterations {
        for &o in &targets {
            if let Some(row) = pi_row[o] {
                v[o] = dot(row, &q[o * na..(o + 1) * na]);
            }
        }
        next.iter_mut().for_each(|x| *x = 0.0);
        for ((&c, &r), &o2) in cell.iter().zip(&reward).zip(&next_obs) {
            let mut y = r;
            if o2 != DONE {
                y += cfg.gamma * v[o2 as usize];
            }
            next[c] += y;
        }
        let mut delta = 0.0f64;
        for ((n, c), old) in next.iter_mut().zip(&count).zip(&q) {
            if *c > 0 {
                *n /= *c as f64;
            }
            delta = delta.max((*n - old).abs());
        }
        std::mem::swap(&mut q, &mut next);
        if delta <= cfg.fqe_tolerance {
            break;
        }
    }
    QModel::Table { n_actions: na, q }
}

fn fit_linear(data: &Dataset, pass: &PolicyPass, cfg: &OpeConfig) -> Result<QModel> {
    let na = pass.n_actions;
    let nf = data.trajectories[0].steps[0].features.len();
    let d = nf + 1;
    for t in &data.trajectories {
        for s in &t.steps {
            if s.features.len() != nf {
                return Err(Error::ShapeMismatch {
                    what: "step features",
                    expected: format!("{nf} features"),
                    got: format!("{} features in trajectory {}", s.features.len(), t.id),
                });
            }
        }
    }
    // Per-action Gram matrices (X^T X + ridge I), factored once.
    let mut gram = vec![0.0; na * d * d];
    let aug = |x: &[f64]| {
        let mut v = x.to_vec();
        v.push(1.0);
        v
    };
    for t in &data.trajectories {
        for s in &t.steps {
            let x = aug(&s.features);
            let g = &mut gram[s.action as usize * d * d..(s.action as usize + 1) * d * d];
            for i in 0..d {
                for j in 0..d {
                    g[i * d + j] += x[i] * x[j];
                }
            }
        }
    }
    let mut chol = Vec::with_capacity(na);
    for a in 0..na {
        let mut g = gram[a * d * d..(a + 1) * d * d].to_vec();
        for i in 0..d {
            g[i * d + i] += cfg.fqe_ridge;
        }
        chol.push(cholesky(&mut g, d).map(|()| g).ok_or_else(|| {
            Error::Data(format!(
                "linear fqe: the features of action {a} are collinear; raise fqe_ridge"
            ))
        })?);
    }
    let mut theta = vec![0.0; na * d];
    let mut rhs = vec![0.0; na * d];
    let mut qbuf = vec![0.0; na];
    for _ in 0..cfg.fqe_iterations {
        rhs.iter_mut().for_each(|x| *x = 0.0);
        let model = QModel::Linear {
            n_actions: na,
            theta: theta.clone(),
        };
        for (traj, pi) in data.trajectories.iter().zip(&pass.pi) {
            for (t, s) in traj.steps.iter().enumerate() {
                let mut y = s.reward;
                if let Some(s2) = traj.steps.get(t + 1) {
                    model.q_into(s2.obs, &s2.features, &mut qbuf);
                    y += cfg.gamma * dot(&pi[(t + 1) * na..(t + 2) * na], &qbuf);
                }
                let r = &mut rhs[s.action as usize * d..(s.action as usize + 1) * d];
                for (ri, xi) in r
                    .iter_mut()
                    .zip(s.features.iter().chain(std::iter::once(&1.0)))
                {
                    *ri += y * xi;
                }
            }
        }
        let mut delta = 0.0f64;
        for (a, l) in chol.iter().enumerate() {
            let b = &mut rhs[a * d..(a + 1) * d];
            cholesky_solve(l, d, b);
            for (old, new) in theta[a * d..(a + 1) * d].iter().zip(b.iter()) {
                delta = delta.max((old - new).abs());
            }
        }
        theta.copy_from_slice(&rhs);
        if delta <= cfg.fqe_tolerance {
            break;
        }
    }
    Ok(QModel::Linear {
        n_actions: na,
        theta,
    })
}

/// In-place lower Cholesky factor of a row-major `n x n` SPD matrix; `None` if not SPD.
fn cholesky(a: &mut [f64], n: usize) -> Option<()> {
    for j in 0..n {
        let mut s = a[j * n + j];
        for k in 0..j {
            s -= a[j * n + k] * a[j * n + k];
        }
        if s.is_nan() || s <= 1e-300 {
            return None;
        }
        let l = s.sqrt();
        a[j * n + j] = l;
        for i in j + 1..n {
            let mut t = a[i * n + j];
            for k in 0..j {
                t -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = t / l;
        }
    }
    Some(())
}

/// Solves `L L^T x = b` in place for a factor from [`cholesky`].
fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// `Q(s_t, a_t)` and `V(s_t)` at every step, `n x len_i` each.
pub(crate) fn step_values(
    data: &Dataset,
    pass: &PolicyPass,
    model: &QModel,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let na = pass.n_actions;
    let mut buf = vec![0.0; na];
    let mut qs = Vec::with_capacity(data.trajectories.len());
    let mut vs = Vec::with_capacity(data.trajectories.len());
    for (traj, pi) in data.trajectories.iter().zip(&pass.pi) {
        let mut q = Vec::with_capacity(traj.steps.len());
        let mut v = Vec::with_capacity(traj.steps.len());
        for (t, s) in traj.steps.iter().enumerate() {
            model.q_into(s.obs, &s.features, &mut buf);
            q.push(buf[s.action as usize]);
            v.push(dot(&pi[t * na..(t + 1) * na], &buf));
        }
        qs.push(q);
        vs.push(v);
    }
    (qs, vs)
}

/// Per-trajectory `V(s_0)` of a model fitted once on `data`.
pub(crate) fn terms(
    data: &Dataset,
    policy: &Policy,
    pass: &PolicyPass,
    cfg: &OpeConfig,
) -> Result<Terms> {
    let model = fit(data, policy, pass, cfg)?;
    let (_, v) = step_values(data, pass, &model);
    Ok(Terms::Mean {
        values: v.iter().map(|v| v[0]).collect(),
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::data::{Activation, DenseLayer, DomainKind, NetworkPolicy, Step, Trajectory};
    use crate::ope::weights::tests::{pi_08, step, tiny};
    use crate::ope::{Estimator, contributions};

    /// `tiny()` plus trajectory 2: (s0, a0, r 0, behaviour 0.8/0.2) -> (s2, a1, r 3).
    /// With pi = 0.8/0.2: Q(s1,a1) = 1, Q(s2,a1) = 3, V(s1) = 0.2, V(s2) = 0.6,
    /// Q(s0,a0) = mean(0.2, 0.6) = 0.4, Q(s0,a1) = 2, V(s0) = 0.8 * 0.4 + 0.2 * 2 = 0.72.
    pub(crate) fn three() -> Dataset {
        let mut d = tiny();
        d.trajectories.push(Trajectory {
            id: 2,
            steps: vec![step(0, 0, 0.0, [0.8, 0.2]), step(2, 1, 3.0, [0.5, 0.5])],
        });
        d
    }

    /// The tabular sweeps as they were before `V(s')` was shared per observation.
    fn fit_table_per_transition(
        data: &Dataset,
        pass: &PolicyPass,
        n_obs: usize,
        cfg: &OpeConfig,
    ) -> Vec<f64> {
        let na = pass.n_actions;
        let mut count = vec![0usize; n_obs * na];
        for t in &data.trajectories {
            for s in &t.steps {
                count[s.obs as usize * na + s.action as usize] += 1;
            }
        }
        let mut q = vec![0.0; n_obs * na];
        let mut next = vec![0.0; n_obs * na];
        for _ in 0..cfg.fqe_iterations {
            next.iter_mut().for_each(|x| *x = 0.0);
            for (traj, pi) in data.trajectories.iter().zip(&pass.pi) {
                for (t, s) in traj.steps.iter().enumerate() {
                    let mut y = s.reward;
                    if let Some(s2) = traj.steps.get(t + 1) {
                        let o2 = s2.obs as usize * na;
                        y += cfg.gamma * dot(&pi[(t + 1) * na..(t + 2) * na], &q[o2..o2 + na]);
                    }
                    next[s.obs as usize * na + s.action as usize] += y;
                }
            }
            let mut delta = 0.0f64;
            for ((n, c), old) in next.iter_mut().zip(&count).zip(&q) {
                if *c > 0 {
                    *n /= *c as f64;
                }
                delta = delta.max((*n - old).abs());
            }
            std::mem::swap(&mut q, &mut next);
            if delta <= cfg.fqe_tolerance {
                break;
            }
        }
        q
    }

    #[test]
    fn shared_next_values_are_bit_identical_to_per_transition_sweeps() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(1);
        // 300 trajectories of up to 13 steps over 40 of the 144 observations.
        let trajectories = (0..300u32)
            .map(|id| Trajectory {
                id,
                steps: (0..rng.random_range(1..14usize))
                    .map(|_| Step {
                        obs: rng.random_range(0..40u32) * 3,
                        features: vec![],
                        action: rng.random_range(0..8u32),
                        reward: if rng.random::<f64>() < 0.2 {
                            rng.random::<f64>() * 2.0 - 1.0
                        } else {
                            0.0
                        },
                        behavior: vec![0.125; 8],
                        full_state: None,
                    })
                    .collect(),
            })
            .collect();
        let data = Dataset {
            domain: DomainKind::SepsisPomdp,
            trajectories,
        };
        let mut probs: Vec<f64> = (0..144 * 8).map(|_| rng.random::<f64>()).collect();
        for row in probs.chunks_mut(8) {
            let s: f64 = row.iter().sum();
            row.iter_mut().for_each(|p| *p /= s);
        }
        let pi = Policy::Table {
            n_obs: 144,
            n_actions: 8,
            probs,
        };
        let pass = crate::ope::weights::policy_pass(&data, &pi, (1e-16, 1e3)).unwrap();
        for gamma in [1.0, 0.9] {
            for iterations in [1, 7, 200] {
                let cfg = OpeConfig {
                    gamma,
                    fqe_iterations: iterations,
                    ..OpeConfig::default()
                };
                let QModel::Table { q, .. } = fit_table(&data, &pass, 144, &cfg) else {
                    panic!("table model expected");
                };
                let reference = fit_table_per_transition(&data, &pass, 144, &cfg);
                assert!(q.iter().any(|v| *v != 0.0));
                assert_eq!(
                    q.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    reference.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "gamma {gamma}, {iterations} sweeps"
                );
            }
        }
    }

    #[test]
    fn tabular_by_hand() {
        let cfg = OpeConfig::default();
        let c = contributions(Estimator::Fqe, &three(), &pi_08(), &cfg).unwrap();
        assert!((c.estimate() - 0.72).abs() < 1e-12, "{}", c.estimate());
        assert_eq!(c.estimate_on(&[0, 1, 2]), c.estimate());
        // gamma = 0.5: Q(s0,a0) = 0.5 * 0.4 = 0.2, V(s0) = 0.16 + 0.4 = 0.56.
        let cfg = OpeConfig {
            gamma: 0.5,
            ..OpeConfig::default()
        };
        let c = contributions(Estimator::Fqe, &three(), &pi_08(), &cfg).unwrap();
        assert!((c.estimate() - 0.56).abs() < 1e-12);
        // One sweep only sees one-step targets: Q(s0,a0) = 0, V(s0) = 0.4.
        let cfg = OpeConfig {
            fqe_iterations: 1,
            ..OpeConfig::default()
        };
        let c = contributions(Estimator::Fqe, &three(), &pi_08(), &cfg).unwrap();
        assert!((c.estimate() - 0.4).abs() < 1e-12);
    }

    fn uniform_net(inp: usize) -> Policy {
        Policy::Network(NetworkPolicy {
            layers: vec![DenseLayer {
                inp,
                out: 3,
                w: vec![0.0; 3 * inp],
                b: vec![0.0; 3],
            }],
            activation: Activation::Relu,
            temperature: 1.0,
        })
    }

    fn tstep(x: f64, action: u32, reward: f64) -> Step {
        Step {
            obs: 0,
            features: vec![x],
            action,
            reward,
            behavior: vec![1.0 / 3.0; 3],
            full_state: None,
        }
    }

    #[test]
    fn linear_by_hand() {
        // One-step trajectories x = 0, 1, 2 with action 0 and reward 2x + 1, and one
        // two-step trajectory (x 3, a1, r 0) -> (x 0, a0, r 1). Uniform pi over 3 actions.
        // Q(x, a0) = 2x + 1 exactly; Q(x, a2) = 0 (never logged). The single a1 sample gets
        // the minimum-norm fit theta_1 = c [3, 1] with Q(3, a1) = 10c = V(0) = (1 + c) / 3,
        // so c = 1/29 and Q(x, a1) = (3x + 1) / 29. V(x) = (2x + 1 + (3x + 1)/29) / 3:
        // 30/87, 91/87, 152/87, 213/87; mean 486/348 = 81/58.
        let mut trajectories: Vec<Trajectory> = (0..3)
            .map(|i| Trajectory {
                id: i,
                steps: vec![tstep(i as f64, 0, 2.0 * i as f64 + 1.0)],
            })
            .collect();
        trajectories.push(Trajectory {
            id: 3,
            steps: vec![tstep(3.0, 1, 0.0), tstep(0.0, 0, 1.0)],
        });
        let data = Dataset {
            domain: DomainKind::Tutorbot,
            trajectories,
        };
        let cfg = OpeConfig {
            fqe_ridge: 1e-10,
            ..OpeConfig::default()
        };
        let c = contributions(Estimator::Fqe, &data, &uniform_net(1), &cfg).unwrap();
        assert!(
            (c.estimate() - 81.0 / 58.0).abs() < 1e-6,
            "{}",
            c.estimate()
        );
        // Without ridge the never-logged action 2 makes the system singular.
        let cfg = OpeConfig {
            fqe_ridge: 0.0,
            ..OpeConfig::default()
        };
        assert!(contributions(Estimator::Fqe, &data, &uniform_net(1), &cfg).is_err());
    }

    #[test]
    fn behaviour_policy_on_sepsis_data() {
        // The POMDP behaviour policy depends on the observation only, so the logged rows
        // give its table. All weights are 1, so WDR = FQE + (1/n) sum of the Bellman
        // residuals r + V(s') - Q(s, a) over the data, which vanish at the tabular fixed
        // point: WDR must equal FQE. (FQE itself, -0.0587, is not the logged mean -0.105:
        // the observation process is not Markov.)
        let Some(data) = crate::ope::weights::tests::sepsis_200("fqe_behaviour_sepsis") else {
            return;
        };
        let mut probs = vec![1.0 / 8.0; 144 * 8];
        for t in &data.trajectories {
            for s in &t.steps {
                let o = s.obs as usize * 8;
                probs[o..o + 8].copy_from_slice(&s.behavior);
            }
        }
        let pi = Policy::Table {
            n_obs: 144,
            n_actions: 8,
            probs,
        };
        let cfg = OpeConfig::default();
        let est = |e| contributions(e, &data, &pi, &cfg).unwrap().estimate();
        let (fqe, wdr, wis) = (
            est(Estimator::Fqe),
            est(Estimator::Wdr),
            est(Estimator::Wis),
        );
        println!("fqe {fqe} wdr {wdr} wis {wis}");
        assert!((wis + 0.105).abs() < 1e-12);
        assert!((wdr - fqe).abs() < 1e-6);
        // Regression value measured with this code (not an independent reference).
        assert!((fqe + 0.0587).abs() < 1e-3);
    }

    /// `student_200_rand.csv` as a TutorBot dataset (features pre, anxiety, thinking,
    /// last_step), or `None` when the shared data are absent.
    fn tutorbot_200(test: &str) -> Option<Dataset> {
        let dir = crate::testutil::ssr_data(test)?;
        let mut rdr = csv::Reader::from_path(dir.join("student_200_rand.csv")).unwrap();
        let mut trajectories: Vec<Trajectory> = Vec::new();
        for rec in rdr.records() {
            let rec = rec.unwrap();
            let f: Vec<f64> = rec.iter().map(|x| x.parse().unwrap()).collect();
            let id = f[0] as u32;
            let step = Step {
                obs: 0,
                features: f[1..5].to_vec(),
                action: f[5] as u32,
                reward: f[6],
                behavior: f[7..10].to_vec(),
                full_state: None,
            };
            match trajectories.last_mut() {
                Some(t) if t.id == id => t.steps.push(step),
                _ => trajectories.push(Trajectory {
                    id,
                    steps: vec![step],
                }),
            }
        }
        Some(Dataset {
            domain: DomainKind::Tutorbot,
            trajectories,
        })
    }

    #[test]
    fn behaviour_policy_on_tutorbot_data() {
        let Some(data) = tutorbot_200("fqe_behaviour_tutorbot") else {
            return;
        };
        assert_eq!(data.trajectories.len(), 200);
        assert_eq!(data.transitions(), 987);
        let pi = uniform_net(4);
        let cfg = OpeConfig::default();
        let est = |e| contributions(e, &data, &pi, &cfg).unwrap().estimate();
        // FACTS.md section 3: mean return 1.246 under the uniform behaviour policy.
        let wis = est(Estimator::Wis);
        assert!((wis - 1.246).abs() < 5e-4, "{wis}");
        // All weights are 1 and each action's regression has an intercept, so its residuals
        // sum to zero at the fixed point (up to the ridge): WDR = FQE.
        let (fqe, wdr) = (est(Estimator::Fqe), est(Estimator::Wdr));
        assert!(
            fqe.is_finite() && (wdr - fqe).abs() < 1e-3,
            "fqe {fqe} wdr {wdr}"
        );
        println!("tutorbot behaviour: wis {wis} fqe {fqe} wdr {wdr}");
    }

    #[test]
    fn cholesky_solves() {
        let mut a = vec![4.0, 2.0, 2.0, 3.0];
        cholesky(&mut a, 2).unwrap();
        let mut b = vec![2.0, 1.0];
        cholesky_solve(&a, 2, &mut b);
        // [[4,2],[2,3]] x = [2,1] -> x = [0.5, 0].
        assert!((b[0] - 0.5).abs() < 1e-15 && b[1].abs() < 1e-15);
        assert!(cholesky(&mut [1.0, 2.0, 2.0, 1.0], 2).is_none());
    }
}
