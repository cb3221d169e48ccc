//! Reference numbers of FACTS.md section 2 for the exact values and the generated data.

use super::*;
use crate::data::{DomainKind, Policy};

const TOL: f64 = 0.0015;

fn check(name: &str, got: f64, want: f64) {
    println!("{name}: {got:.5} (FACTS {want})");
    assert!((got - want).abs() < TOL, "{name}: {got} vs {want}");
}

#[test]
fn exact_values_match_facts() {
    check(
        "optimal",
        exact_value(&full_state_behavior(0.0)).unwrap(),
        0.413,
    );
    check(
        "optimal 5%",
        exact_value(&full_state_behavior(0.05)).unwrap(),
        0.324,
    );
    // POMDP behaviour: we compute -0.08193, FACTS says -0.084; the Monte-Carlo-built
    // counterpart (FACTS -0.095) evaluates to -0.09299 here. Both sit 0.002 above FACTS,
    // and uniform (below) 0.0012 above, while the deterministic rows agree to 0.0002.
    // The gap is not ours, as far as could be checked (Dec 2026):
    // - our exact rows agree with the original's Monte-Carlo matrix
    //   (`diab_txr_mats-replication.pkl`, 10,000 draws per row): same support, largest
    //   |z| 4.6 over 108,238 entries, chi-square / df 1.004;
    // - our policy iteration run on that pkl matrix reproduces the shipped `beh_p_*` of
    //   all 421 full states (97 observations) of the N = 5000 file, so the construction,
    //   tie-breaking included, is the original's; its exact value is -0.09299;
    // - breaking the 56 exact ties (actions 6 and 7 at Q = 0) by the last index instead
    //   gives -0.0706 (exact-built) and -0.0824 (MC-built) and contradicts 229 shipped
    //   rows; an exact policy solve gives -0.0751 / -0.0866: both move away from FACTS;
    // - the value is linear in the initial diabetic share q: FACTS's POMDP number needs
    //   q in [0.175, 0.181], its uniform number q in [0.194, 0.202] (ours 0.1897);
    //   horizons 19 / 21 shift every row by 0.002 to 0.014; the 1438/1439 averaging
    //   quirk moves the value by 7e-6 (both states are deaths);
    // - 24 million rule-simulator patients give exact - 0.000003 (se 0.00015) here, and
    //   8 million exact + (0.0001 +- 0.0002) for uniform (`pomdp_rollouts_pin_exact_value`).
    // The authors' own true values are 5000-patient Monte-Carlo means (seed 1998,
    // standard error about 0.011 here), and FACTS's table is not taken from the paper; a
    // single large Monte-Carlo run fits its pattern (one run of 10^6 patients, seed 99,
    // gave -0.0830 and -0.7600), but FACTS calls the table exact, so this is a guess.
    // Hence the pinned exact value and a wider FACTS tolerance for this entry.
    let v = exact_value(&pomdp_behavior(0.05)).unwrap();
    println!("pomdp behaviour: {v:.5} (FACTS -0.084)");
    assert!((v + 0.08193).abs() < 5e-5, "pomdp behaviour {v}");
    assert!((v + 0.084).abs() < 0.0025, "pomdp behaviour {v}");
    check(
        "uniform",
        exact_value(&Policy::uniform_table(N_OBS, N_ACTIONS)).unwrap(),
        -0.760,
    );
    check(
        "no treatment",
        exact_value(&no_treatment()).unwrap(),
        -0.809,
    );
}

/// Policy iteration reaches a fixed point: no state's action can be improved by more
/// than the evaluation error, and the optimal actions are cached.
#[test]
fn optimal_policy_is_greedy_for_its_own_value() {
    let m = SepsisModel::cached();
    let (pi, v) = policy_iteration(m);
    assert_eq!(pi.as_slice(), optimal_actions());
    for (s, &a_opt) in pi.iter().enumerate() {
        let q = |a: usize| -> f64 {
            let (next, prob) = m.row(s, a);
            next.iter()
                .zip(prob)
                .map(|(&j, &p)| p * (m.reward[j as usize] + GAMMA * v[j as usize]))
                .sum()
        };
        let best = (0..N_ACTIONS).map(q).fold(f64::NEG_INFINITY, f64::max);
        assert!(q(a_opt) >= best - 1e-9, "state {s}");
    }
}

/// Death rate, discharge rate, mean length and the length's standard deviation.
fn outcome_stats(data: &crate::data::Dataset) -> (f64, f64, f64, f64) {
    let n = data.trajectories.len() as f64;
    let rets: Vec<f64> = data.trajectories.iter().map(|t| t.ret()).collect();
    let lens: Vec<f64> = data
        .trajectories
        .iter()
        .map(|t| t.steps.len() as f64)
        .collect();
    let death = rets.iter().filter(|&&r| r < 0.0).count() as f64 / n;
    let disch = rets.iter().filter(|&&r| r > 0.0).count() as f64 / n;
    let mean_len = lens.iter().sum::<f64>() / n;
    let sd_len = (lens.iter().map(|l| (l - mean_len).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    (death, disch, mean_len, sd_len)
}

fn within_3se(name: &str, got: f64, want: f64, se: f64) {
    println!(
        "{name}: {got:.4} vs {want:.4} ({:.1} se)",
        (got - want) / se
    );
    assert!(
        (got - want).abs() < 3.0 * se,
        "{name}: {got} vs {want}, se {se}"
    );
}

/// Behaviour data at N = 5000 against the exact outcome probabilities of the same policy
/// (death 0.3320, discharge 0.2501, length 12.75): each within 3 standard errors.
///
/// FACTS section 1 (data of the authors' Monte-Carlo-built policy: death 0.332,
/// discharge 0.2316, length 13.04) is compared through the exact outcomes, which carry
/// no sampling error: death agrees within 0.002; discharge is higher by 0.0185 and the
/// length shorter by 0.29 (about 3 standard errors at N = 5000 each) because 11 observation
/// rows of our exact-model policy differ from the shipped one, so those two are bounded at
/// 0.025 and 0.35.
#[test]
fn generated_behaviour_data_match_exact_and_facts_stats() {
    let policy = pomdp_behavior(EPSILON);
    let data = generate(DomainKind::SepsisPomdp, &policy, 5000, 11).unwrap();
    let n = data.trajectories.len() as f64;
    let (death, disch, len, sd_len) = outcome_stats(&data);
    let table = full_state_table(&policy).unwrap();
    let (x_death, x_disch, x_len) = exact_outcomes(SepsisModel::cached(), &table, HORIZON);
    let se = |p: f64| (p * (1.0 - p) / n).sqrt();
    within_3se("death vs exact", death, x_death, se(x_death));
    within_3se("discharge vs exact", disch, x_disch, se(x_disch));
    within_3se("length vs exact", len, x_len, sd_len / n.sqrt());
    println!(
        "exact vs FACTS: death {x_death:.4}/0.332 discharge {x_disch:.4}/0.2316 length {x_len:.3}/13.04"
    );
    assert!((x_death - 0.332).abs() < 0.002);
    assert!((x_disch - 0.2316).abs() < 0.025);
    assert!((x_len - 13.04).abs() < 0.35);
    // Every step carries the generating policy's row and the full state.
    let s = &data.trajectories[0].steps[0];
    assert_eq!(s.features.len(), 6);
    assert!(s.full_state.is_some());
    assert!((s.behavior.iter().sum::<f64>() - 1.0).abs() < 1e-12);
}

/// N = 1000 behaviour data against the shipped N = 1000 file, each statistic within 3
/// standard errors of the difference of two independent samples.
#[test]
fn generated_data_match_shipped_file_stats() {
    let Some(dir) = crate::testutil::ssr_data("generated_data_match_shipped_file_stats") else {
        return;
    };
    let shipped = crate::data::csv::read(
        &dir.join("marginalized_sepsis_1000_w_noise_05.csv"),
        crate::data::csv::Format::SsrSepsis,
    )
    .unwrap();
    let ours = generate(DomainKind::SepsisPomdp, &pomdp_behavior(EPSILON), 1000, 23).unwrap();
    let (a, b) = (outcome_stats(&ours), outcome_stats(&shipped));
    let se = |p: f64, q: f64| ((p * (1.0 - p) + q * (1.0 - q)) / 1000.0).sqrt();
    within_3se("death vs shipped", a.0, b.0, se(a.0, b.0));
    within_3se("discharge vs shipped", a.1, b.1, se(a.1, b.1));
    within_3se(
        "length vs shipped",
        a.2,
        b.2,
        ((a.3 * a.3 + b.3 * b.3) / 1000.0).sqrt(),
    );
}

/// The data do not depend on the thread count: one ChaCha stream per trajectory.
#[test]
fn generation_is_thread_count_independent() {
    let p = pomdp_behavior(EPSILON);
    let a = generate(DomainKind::SepsisMdp, &p, 300, 5).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = pool.install(|| generate(DomainKind::SepsisMdp, &p, 300, 5).unwrap());
    assert_eq!(a, b);
    let c = generate(DomainKind::SepsisMdp, &p, 300, 6).unwrap();
    assert_ne!(a, c);
    assert_eq!(a.trajectories[3].steps[0].features.len(), 8);
}

/// Monte-Carlo rollouts agree with the exact value (uniform policy, 20,000 patients,
/// standard error about 0.005).
#[test]
fn rollouts_agree_with_exact_value() {
    let p = Policy::uniform_table(N_OBS, N_ACTIONS);
    let mc = rollout_value(&p, 20_000, 3).unwrap();
    let exact = exact_value(&p).unwrap();
    println!("uniform: rollouts {mc:.4}, exact {exact:.4}");
    assert!((mc - exact).abs() < 0.02);
}

/// Rule-simulator rollouts of the POMDP behaviour pin its exact value more finely than
/// the 0.002 gap to FACTS: 2 million patients (standard error about 0.00054), within 3
/// standard errors. Guards the dynamic programme in [`exact_value_table`] (stop at the
/// first non-zero reward, 20 steps) and the initial redraw against the simulator.
/// This seed lands 2.5 standard errors low (-0.08328); 24 runs of 10^6 patients (seeds
/// 1000-1007, 2000-2015) average exact - 0.000003 (se 0.00015), so that is noise.
#[test]
fn pomdp_rollouts_pin_exact_value() {
    let p = pomdp_behavior(EPSILON);
    let exact = exact_value(&p).unwrap();
    let n = 2_000_000;
    let mc = rollout_value(&p, n, 1000).unwrap();
    let se = 0.76 / (n as f64).sqrt();
    println!("pomdp behaviour: rollouts {mc:.5}, exact {exact:.5}, se {se:.5}");
    assert!((mc - exact).abs() < 3.0 * se, "{mc} vs {exact}");
}

/// Our POMDP behaviour against the `beh_p_*` columns of the shipped file: the original
/// planned on a Monte-Carlo matrix, so some rows differ; 11 of the 80 observations seen.
/// The same policy iteration run on the original's Monte-Carlo matrix reproduces every
/// shipped row (421 full states of the N = 5000 file); the two matrices' optimal
/// actions differ in 14 non-terminal states, which the averaging spreads to these rows.
#[test]
fn pomdp_behavior_matches_most_shipped_rows() {
    let Some(dir) = crate::testutil::ssr_data("pomdp_behavior_matches_most_shipped_rows") else {
        return;
    };
    let data = crate::data::csv::read(
        &dir.join("marginalized_sepsis_1000_w_noise_05.csv"),
        crate::data::csv::Format::SsrSepsis,
    )
    .unwrap();
    let Policy::Table { probs, .. } = pomdp_behavior(0.05) else {
        unreachable!()
    };
    let mut seen = std::collections::BTreeMap::new();
    for t in &data.trajectories {
        for s in &t.steps {
            seen.insert(s.obs as usize, s.behavior.clone());
        }
    }
    let mut differ = 0;
    for (o, row) in &seen {
        let ours = &probs[*o * N_ACTIONS..(*o + 1) * N_ACTIONS];
        if row.iter().zip(ours).any(|(a, b)| (a - b).abs() > 1e-9) {
            differ += 1;
            let r = |v: &[f64]| {
                v.iter()
                    .map(|x| ((x - 0.00625) / 0.095).round() as i32)
                    .collect::<Vec<_>>()
            };
            println!("obs {o}: shipped {:?} ours {:?}", r(row), r(ours));
        }
    }
    println!(
        "{differ} of {} observations differ from the shipped behaviour",
        seen.len()
    );
    assert_eq!(seen.len(), 80);
    assert!(differ <= 11, "{differ} rows differ");
}

/// Our encoding is the one of the shipped `all_states.csv`, and every transition logged
/// in the shipped full-state file has positive probability under the exact model (the
/// rules reproduce the original simulator's support).
#[test]
fn shipped_states_and_transitions_fit_the_model() {
    let Some(dir) = crate::testutil::ssr_data("shipped_states_and_transitions_fit_the_model")
    else {
        return;
    };
    let mut rdr = ::csv::Reader::from_path(dir.join("all_states.csv")).unwrap();
    let mut n = 0;
    for rec in rdr.deserialize::<std::collections::HashMap<String, String>>() {
        let rec = rec.unwrap();
        let v = |k: &str| rec[k].parse::<u8>().unwrap();
        let s = State::from_full(rec[""].parse().unwrap());
        assert_eq!(
            (s.hr, s.bp, s.o2, s.gl, s.diab, s.abx, s.vaso, s.vent),
            (
                v("hr_state"),
                v("sysbp_state"),
                v("oxygen_state"),
                v("glucose_state"),
                v("diabetes_idx"),
                v("antibiotic_state"),
                v("vaso_state"),
                v("vent_state")
            )
        );
        n += 1;
    }
    assert_eq!(n, N_FULL);
    let data = crate::data::csv::read(
        &dir.join("marginalized_sepsis_1000_w_noise_05_full_states.csv"),
        crate::data::csv::Format::SsrSepsisFull,
    )
    .unwrap();
    let m = SepsisModel::cached();
    let mut checked = 0;
    for t in &data.trajectories {
        for w in t.steps.windows(2) {
            let (next, prob) = m.row(w[0].obs as usize, w[0].action as usize);
            let k = next.iter().position(|&j| j == w[1].obs);
            assert!(
                k.is_some_and(|k| prob[k] > 0.0),
                "{} -{}-> {}",
                w[0].obs,
                w[0].action,
                w[1].obs
            );
            checked += 1;
        }
        // Initial states are never absorbing; rewards match the model's on the last step.
        assert_eq!(m.reward[t.steps[0].obs as usize], 0.0);
    }
    assert_eq!(checked, 12890 - 1000);
}
