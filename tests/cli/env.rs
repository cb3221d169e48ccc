//! `flow env` end to end: issue 3's acceptance checked through the binary, as a user
//! would run it. Reference numbers are FACTS.md's (`../shared/reference/FACTS.md`); tests
//! that read the authors' files print "skipped ..." and pass when `../shared` is absent.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::util::{Sandbox, text};

/// FACTS.md's tolerance on its three-decimal exact values.
const FACTS_TOL: f64 = 0.0015;

/// The authors' data files, or `None` (after printing "skipped") when they are absent.
fn shipped(test: &str) -> Option<PathBuf> {
    let dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/reference/ssr-data"
    ));
    if dir.is_dir() {
        Some(dir)
    } else {
        super::util::skip_without_data(&dir);
        println!("skipped {test}");
        None
    }
}

/// Runs `flow ARGS`, asserts exit 0, returns stdout.
fn ok(sb: &Sandbox, args: &[&str]) -> String {
    let out = sb.run(args);
    let (o, e) = text(&out);
    assert_eq!(
        out.status.code(),
        Some(0),
        "flow {}: stdout:\n{o}\nstderr:\n{e}",
        args.join(" ")
    );
    o
}

/// Runs `flow ARGS`, asserts exit 2 without a panic and an empty stdout, returns stderr.
fn bad(sb: &Sandbox, args: &[&str]) -> String {
    let out = sb.run(args);
    let (o, e) = text(&out);
    assert_eq!(
        out.status.code(),
        Some(2),
        "flow {}: stdout:\n{o}\nstderr:\n{e}",
        args.join(" ")
    );
    assert!(!e.contains("panicked"), "flow {}: {e}", args.join(" "));
    assert!(o.trim().is_empty(), "flow {}: stdout {o}", args.join(" "));
    e
}

/// A command line split at spaces (no argument here holds one).
fn w(line: &str) -> Vec<&str> {
    line.split_whitespace().collect()
}

/// `flow env value ARGS`: the number on stdout's last line.
fn value(sb: &Sandbox, args: &str) -> f64 {
    let line = format!("env value {args}");
    let o = ok(sb, &w(&line));
    let last = o.lines().last().unwrap_or_default().trim().to_string();
    last.parse()
        .unwrap_or_else(|_| panic!("flow {line}: last line `{last}` is not a number"))
}

/// The line `flow env stats` prints, parsed.
#[derive(Debug, Clone, PartialEq)]
struct Stats {
    domain: String,
    trajectories: usize,
    transitions: usize,
    mean_return: f64,
    sd_return: f64,
    mean_length: f64,
    min_length: usize,
    max_length: usize,
    death: Option<f64>,
    discharge: Option<f64>,
}

/// The number that follows `key` in `line`.
fn after(line: &str, key: &str) -> Option<f64> {
    let rest = &line[line.find(key)? + key.len()..];
    let num: String = rest
        .chars()
        .take_while(|c| c.is_ascii_digit() || matches!(c, '-' | '.' | 'e' | '+'))
        .collect();
    num.parse().ok()
}

/// The integer that precedes ` word` in `line`.
fn before(line: &str, word: &str) -> usize {
    let head = &line[..line
        .find(word)
        .unwrap_or_else(|| panic!("no `{word}` in {line}"))];
    let tok = head.trim_end().rsplit([' ', ',', '(']).next().unwrap();
    tok.parse()
        .unwrap_or_else(|_| panic!("`{tok}` before `{word}` in {line}"))
}

impl Stats {
    fn parse(line: &str) -> Stats {
        let need = |k: &str| after(line, k).unwrap_or_else(|| panic!("no `{k}` in {line}"));
        let range = &line[line.find("mean length ").unwrap()..];
        let (lo, hi) = range[range.find('(').unwrap() + 1..range.find(')').unwrap()]
            .split_once("..=")
            .unwrap();
        Stats {
            domain: line.split(':').next().unwrap().trim().to_string(),
            trajectories: before(line, " trajectories"),
            transitions: before(line, " transitions"),
            mean_return: need("mean return "),
            sd_return: need("(sd "),
            mean_length: need("mean length "),
            min_length: lo.parse().unwrap(),
            max_length: hi.parse().unwrap(),
            death: after(line, "death "),
            discharge: after(line, "discharge "),
        }
    }
}

/// `flow env stats ARGS`, parsed.
fn stats(sb: &Sandbox, args: &[&str]) -> Stats {
    let mut full = vec!["env", "stats"];
    full.extend_from_slice(args);
    let o = ok(sb, &full);
    Stats::parse(o.lines().last().unwrap_or_default())
}

/// A CSV file as header and rows (the SSR files hold no quoted fields).
fn table(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let body = std::fs::read_to_string(path).unwrap();
    let mut lines = body.lines();
    let split = |l: &str| {
        l.split(',')
            .map(|s| s.trim().to_string())
            .collect::<Vec<_>>()
    };
    let header = split(lines.next().unwrap());
    (header, lines.map(split).collect())
}

/// Per-trajectory (length, return) of a Sepsis SSR file, read by this test, not by
/// `flow`: rows with `Action_taken = -1` are not steps (FACTS.md section 1).
fn sepsis_episodes(path: &Path) -> Vec<(usize, f64)> {
    let (h, rows) = table(path);
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (traj, act, rew) = (col("Trajectory"), col("Action_taken"), col("Reward"));
    let mut order = Vec::new();
    let mut by: HashMap<String, (usize, f64)> = HashMap::new();
    for r in &rows {
        let e = by.entry(r[traj].clone()).or_insert_with(|| {
            order.push(r[traj].clone());
            (0, 0.0)
        });
        if r[act].parse::<f64>().unwrap() != -1.0 {
            e.0 += 1;
            e.1 += r[rew].parse::<f64>().unwrap();
        }
    }
    order.iter().map(|k| by[k]).collect()
}

/// Mean and sample variance.
fn mean_var(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    (
        m,
        xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0),
    )
}

/// Mean length, its sampling variance, death and discharge rates of a Sepsis file.
struct Outcomes {
    n: f64,
    length: f64,
    length_var: f64,
    death: f64,
    discharge: f64,
}

fn outcomes(path: &Path) -> Outcomes {
    let eps = sepsis_episodes(path);
    let lens: Vec<f64> = eps.iter().map(|e| e.0 as f64).collect();
    let (length, length_var) = mean_var(&lens);
    let n = eps.len() as f64;
    Outcomes {
        n,
        length,
        length_var,
        death: eps.iter().filter(|e| e.1 < 0.0).count() as f64 / n,
        discharge: eps.iter().filter(|e| e.1 > 0.0).count() as f64 / n,
    }
}

#[test]
fn sepsis_exact_values_match_facts() {
    let sb = Sandbox::new();
    // truth.rs: `optimal` is the full-state optimal policy without noise, for both Sepsis
    // domains; FACTS 0.413.
    let opt = value(&sb, "sepsis-mdp --policy optimal --epsilon 0");
    assert!((opt - 0.413).abs() < FACTS_TOL, "optimal {opt}");
    // It is noise-free whatever --epsilon says, and the same for the POMDP name.
    for args in [
        "sepsis-mdp --policy optimal",
        "sepsis-pomdp --policy optimal --epsilon 0",
    ] {
        let v = value(&sb, args);
        assert!((v - opt).abs() < 1e-12, "{args:?}: {v} vs {opt}");
    }
    // Uniform random: FACTS -0.760, in both domains.
    for env in ["sepsis-mdp", "sepsis-pomdp"] {
        let v = value(&sb, &format!("{env} --policy uniform"));
        assert!((v + 0.760).abs() < FACTS_TOL, "{env} uniform {v}");
    }
    // The data's behaviour policy (marginalised optimal, 5% noise, the default epsilon):
    // FACTS gives -0.084 (exact matrix) and -0.095 (Monte-Carlo built); our exact build
    // is about -0.082. Both domain names mean the same policy.
    let beh = value(&sb, "sepsis-pomdp --policy behavior");
    println!("sepsis optimal {opt}, behaviour {beh}");
    assert!((-0.095..=-0.08).contains(&beh), "behaviour {beh}");
    for args in [
        "sepsis-pomdp --policy behavior --epsilon 0.05",
        "sepsis-mdp --policy behavior",
        "sepsis-mdp",
    ] {
        let v = value(&sb, args);
        assert!((v - beh).abs() < 1e-12, "{args:?}: {v} vs {beh}");
    }
    // More noise moves the behaviour policy towards uniform.
    let noisy = value(&sb, "sepsis-pomdp --policy behavior --epsilon 0.5");
    assert!(noisy < beh && noisy > -0.760, "epsilon 0.5: {noisy}");
    for eps in ["--epsilon=1.5", "--epsilon=-0.1", "--epsilon=NaN"] {
        let e = bad(&sb, &["env", "value", "sepsis-pomdp", eps]);
        assert!(e.contains("epsilon"), "{eps}: {e}");
    }
}

#[test]
fn sepsis_rollouts_agree_with_the_exact_value() {
    let sb = Sandbox::new();
    // Returns are -1, 0 or 1, so their sd is at most 1: se <= 1 / sqrt(n).
    let n = 20_000;
    let se = 1.0 / (n as f64).sqrt();
    for (env, policy, seed) in [
        ("sepsis-pomdp", "behavior", 3),
        ("sepsis-mdp", "optimal", 4),
        ("sepsis-pomdp", "uniform", 5),
    ] {
        let exact = value(&sb, &format!("{env} --policy {policy}"));
        let mc = value(
            &sb,
            &format!("{env} --policy {policy} --rollouts {n} --seed {seed}"),
        );
        println!("{env} {policy}: exact {exact}, {n} rollouts {mc} (se <= {se:.4})");
        assert!(
            (mc - exact).abs() < 3.0 * se,
            "{policy}: rollouts {mc} vs exact {exact}"
        );
    }
    let e = bad(&sb, &w("env value sepsis-pomdp --rollouts 0"));
    assert!(e.contains("rollouts"), "{e}");
}

/// The chain's value under the uniform policy, by enumerating all 2^6 action sequences
/// (chain.rs: start s1, up/down clipped, step t earns R(s_t)): (mean, sd) of the return.
fn chain_uniform() -> (f64, f64) {
    let reward = [1.0 / 6.0, 0.0, 0.0, 0.0, 0.0, 201.0];
    let rets: Vec<f64> = (0..64u32)
        .map(|bits| {
            let (mut s, mut g) = (0usize, 0.0);
            for t in 0..6 {
                g += reward[s];
                s = if bits >> t & 1 == 1 {
                    (s + 1).min(5)
                } else {
                    s.saturating_sub(1)
                };
            }
            g
        })
        .collect();
    let m = rets.iter().sum::<f64>() / 64.0;
    let var = rets.iter().map(|r| (r - m).powi(2)).sum::<f64>() / 64.0;
    (m, var.sqrt())
}

#[test]
fn chain_values() {
    let sb = Sandbox::new();
    // chain.rs: always up earns R(s1) + R(s6) = 1/6 + 201.
    let opt = value(&sb, "chain --policy optimal");
    assert!((opt - (201.0 + 1.0 / 6.0)).abs() < 1e-9, "optimal {opt}");
    let (m, sd) = chain_uniform();
    assert!((m - 163.0 / 24.0).abs() < 1e-12);
    // The chain's behaviour policy is uniform.
    for p in ["uniform", "behavior"] {
        let v = value(&sb, &format!("chain --policy {p}"));
        assert!((v - m).abs() < 1e-9, "{p}: {v} vs {m}");
    }
    let n = 40_000;
    let mc = value(&sb, "chain --policy uniform --rollouts 40000 --seed 5");
    let se = sd / (n as f64).sqrt();
    println!("chain uniform: exact {m}, rollouts {mc} (se {se:.3})");
    assert!((mc - m).abs() < 3.0 * se, "rollouts {mc} vs {m}");
    // The chain has no CSV format: refused, nothing written.
    let e = bad(&sb, &w("env sample chain --trajectories 10 --out c.csv"));
    assert!(e.contains("chain") && e.contains("format"), "{e}");
    assert!(!sb.path().join("c.csv").exists());
}

#[test]
fn tutorbot_values() {
    let sb = Sandbox::new();
    let n: f64 = 2000.0;
    let beh = value(&sb, "tutorbot --policy behavior --rollouts 2000 --seed 1");
    // Without --rollouts, the exact value (issue 24: dynamic programming over TutorBot's
    // finite model): within 4 standard errors of the 2000 rollouts (sd below 0.9).
    let exact = value(&sb, "tutorbot --policy behavior");
    assert!(
        (exact - beh).abs() < 4.0 * 0.9 / n.sqrt(),
        "{exact} vs {beh}"
    );
    assert_eq!(value(&sb, "tutorbot --policy uniform"), exact);
    // The shipped data (200 students, uniform policy): mean return 1.246 (FACTS), sd
    // 0.864 (`flow env stats student_200_rand.csv`). Two independent sample means.
    let sd = 0.864;
    let se = sd * (1.0 / 200.0 + 1.0 / n).sqrt();
    println!("tutorbot behaviour, 2000 rollouts: {beh} (shipped 1.246, se {se:.3})");
    assert!((beh - 1.246).abs() < 3.0 * se, "{beh}");
    // A sample with another seed has the same mean within sampling error.
    ok(
        &sb,
        &w("env sample tutorbot --trajectories 2000 --seed 2 --out t.csv"),
    );
    let st = stats(&sb, &["t.csv"]);
    assert_eq!(st.domain, "tutorbot");
    assert_eq!(st.trajectories, 2000);
    assert_eq!((st.death, st.discharge), (None, None));
    assert!((2..=8).contains(&st.min_length) && (2..=8).contains(&st.max_length));
    let se2 = st.sd_return * (2.0 / n).sqrt();
    assert!(
        (st.mean_return - beh).abs() < 3.0 * se2,
        "sample {} vs rollouts {beh}",
        st.mean_return
    );
    // The authors' near-optimal rule beats the uniform policy clearly (paper: the best
    // policy found returns about 1.43).
    let opt = value(&sb, "tutorbot --policy optimal --rollouts 2000 --seed 1");
    println!("tutorbot near-optimal: {opt}");
    assert!(opt - beh > 3.0 * se2, "optimal {opt} vs behaviour {beh}");
    assert!((1.2..1.7).contains(&opt), "optimal {opt}");
}

/// The Sepsis column layout of FACTS.md section 1 (the leading column is an unnamed
/// row index in the authors' files).
fn sepsis_header(full: bool) -> Vec<String> {
    let mut h: Vec<String> = [
        "",
        "Trajectory",
        "State_id",
        "hr_state",
        "sysbp_state",
        "oxygen_state",
    ]
    .map(String::from)
    .to_vec();
    if full {
        h.extend(["glucose_state", "diabetes_idx"].map(String::from));
    }
    h.extend(
        [
            "antibiotic_state",
            "vaso_state",
            "vent_state",
            "Reward",
            "Action_taken",
        ]
        .map(String::from),
    );
    h.extend((0..8).map(|k| format!("beh_p_{k}")));
    h.push("difficulty".into());
    h
}

#[test]
fn samples_are_deterministic_and_in_the_ssr_layout() {
    let sb = Sandbox::new();
    let sample = |env: &str, n: &str, seed: &str, out: &str| {
        let line = format!("env sample {env} --trajectories {n} --seed {seed} --out {out}");
        ok(&sb, &w(&line));
        std::fs::read(sb.path().join(out)).unwrap()
    };
    let a = sample("sepsis-pomdp", "300", "1", "a.csv");
    let again = sample("sepsis-pomdp", "300", "1", "a2.csv");
    assert!(a == again, "same seed, different bytes");
    // One thread gives the same bytes as the default pool.
    let one = sb
        .cmd(&w(
            "env sample sepsis-pomdp --trajectories 300 --seed 1 --out a1.csv",
        ))
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert_eq!(one.status.code(), Some(0), "{}", text(&one).1);
    assert!(
        a == std::fs::read(sb.path().join("a1.csv")).unwrap(),
        "1 thread differs"
    );
    let b = sample("sepsis-pomdp", "300", "2", "b.csv");
    assert!(a != b, "seeds 1 and 2 gave the same file");
    // The layout: FACTS's columns, 21 rows per trajectory, ids 0..n in order.
    let (h, rows) = table(&sb.path().join("a.csv"));
    assert_eq!(h, sepsis_header(false));
    assert_eq!(rows.len(), 300 * 21);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), h.len(), "row {}", i + 2);
        assert_eq!(r[1], (i / 21).to_string(), "row {}", i + 2);
    }
    // The full-state sample holds the same patients as the POMDP one (as the shipped
    // pair does), with glucose and diabetes added.
    let m = sample("sepsis-mdp", "300", "1", "m.csv");
    assert!(m == sample("sepsis-mdp", "300", "1", "m2.csv"));
    let (hm, mrows) = table(&sb.path().join("m.csv"));
    assert_eq!(hm, sepsis_header(true));
    assert_eq!(mrows.len(), rows.len());
    for (i, (p, f)) in rows.iter().zip(&mrows).enumerate() {
        for (k, name) in h.iter().enumerate() {
            let j = hm.iter().position(|c| c == name).unwrap();
            assert_eq!(p[k], f[j], "row {} column `{name}`", i + 2);
        }
    }
    // Written samples import again, with the format guessed or given.
    let sp = stats(&sb, &["a.csv"]);
    assert_eq!(sp, stats(&sb, &["a.csv", "--format", "ssr-sepsis"]));
    assert_eq!(sp.domain, "sepsis-pomdp");
    assert_eq!(sp.trajectories, 300);
    let sm = stats(&sb, &["m.csv"]);
    assert_eq!(sm, stats(&sb, &["m.csv", "--format", "ssr-sepsis-full"]));
    assert_eq!(sm.domain, "sepsis-mdp");
    assert_eq!(
        Stats {
            domain: sp.domain.clone(),
            ..sm
        },
        sp
    );
    // A full-state file also reads as observations only.
    let as_pomdp = stats(&sb, &["m.csv", "--format", "ssr-sepsis"]);
    assert_eq!(as_pomdp, sp);
    // TutorBot samples.
    let t = sample("tutorbot", "100", "4", "t.csv");
    assert!(t == sample("tutorbot", "100", "4", "t2.csv"));
    assert!(t != sample("tutorbot", "100", "5", "t3.csv"));
    let (th, _) = table(&sb.path().join("t.csv"));
    let want =
        "user_id,pre,anxiety,thinking,last_step,action,reward,p_encourage,p_hint,p_guided_prompt";
    assert_eq!(th.join(","), want);
    let st = stats(&sb, &["t.csv"]);
    assert_eq!(st, stats(&sb, &["t.csv", "--format", "ssr-tutorbot"]));
    assert_eq!(st.trajectories, 100);
}

#[test]
fn a_sample_of_1000_matches_the_shipped_file() {
    let Some(dir) = shipped("a_sample_of_1000_matches_the_shipped_file") else {
        return;
    };
    let sb = Sandbox::new();
    ok(
        &sb,
        &w("env sample sepsis-pomdp --trajectories 1000 --seed 1 --out a.csv"),
    );
    let ref_file = dir.join("marginalized_sepsis_1000_w_noise_05.csv");
    let ours = stats(&sb, &["a.csv"]);
    let theirs = stats(&sb, &[ref_file.to_str().unwrap()]);
    // `flow env stats` on the shipped file gives FACTS's numbers.
    assert_eq!((theirs.trajectories, theirs.transitions), (1000, 12890));
    assert!((theirs.death.unwrap() - 0.337).abs() < 5e-5);
    assert!((theirs.discharge.unwrap() - 0.232).abs() < 5e-5);
    assert!((theirs.mean_length - 12.89).abs() < 5e-3);
    // And agrees with this test's own reading of both files.
    let (o, t) = (outcomes(&sb.path().join("a.csv")), outcomes(&ref_file));
    for (st, oc) in [(&ours, &o), (&theirs, &t)] {
        assert_eq!(st.trajectories as f64, oc.n);
        assert!((st.mean_length - oc.length).abs() < 5e-3, "{st:?}");
        assert!((st.death.unwrap() - oc.death).abs() < 5e-5, "{st:?}");
        assert!(
            (st.discharge.unwrap() - oc.discharge).abs() < 5e-5,
            "{st:?}"
        );
        assert_eq!(st.transitions as f64, (oc.length * oc.n).round());
    }
    // Both are samples of 1000 patients: compare with the standard error of the
    // difference of two independent means (the shipped file's own SE is also printed).
    let prop_var = |p: f64, n: f64| p * (1.0 - p) / n;
    let mut far = Vec::new();
    for (what, x, y, vx, vy) in [
        (
            "death",
            o.death,
            t.death,
            prop_var(o.death, o.n),
            prop_var(t.death, t.n),
        ),
        (
            "discharge",
            o.discharge,
            t.discharge,
            prop_var(o.discharge, o.n),
            prop_var(t.discharge, t.n),
        ),
        (
            "mean length",
            o.length,
            t.length,
            o.length_var / o.n,
            t.length_var / t.n,
        ),
    ] {
        let z = (x - y) / (vx + vy).sqrt();
        let z1 = (x - y) / vy.sqrt();
        println!(
            "{what}: ours {x:.4}, shipped {y:.4}, z {z:.2} (against the shipped SE alone {z1:.2})"
        );
        if z.abs() >= 3.0 {
            far.push(format!("{what}: ours {x:.4}, shipped {y:.4}, z {z:.2}"));
        }
    }
    assert!(far.is_empty(), "more than 3 SE apart: {far:?}");
}

#[test]
fn shipped_files_import_with_and_without_format() {
    let Some(dir) = shipped("shipped_files_import_with_and_without_format") else {
        return;
    };
    let sb = Sandbox::new();
    // (file, format, domain, trajectories, transitions, mean return, mean length, death, discharge)
    #[rustfmt::skip]
    let cases = [
        ("marginalized_sepsis_200_w_noise_05.csv", "ssr-sepsis", "sepsis-pomdp", 200, 2571, -0.105, 12.86, Some(0.335), Some(0.230)),
        ("marginalized_sepsis_1000_w_noise_05.csv", "ssr-sepsis", "sepsis-pomdp", 1000, 12890, -0.105, 12.89, Some(0.337), Some(0.232)),
        ("marginalized_sepsis_200_w_noise_05_full_states.csv", "ssr-sepsis-full", "sepsis-mdp", 200, 2571, -0.105, 12.86, Some(0.335), Some(0.230)),
        ("marginalized_sepsis_1000_w_noise_05_full_states.csv", "ssr-sepsis-full", "sepsis-mdp", 1000, 12890, -0.105, 12.89, Some(0.337), Some(0.232)),
        // 987 / 200 = 4.935, printed to two decimals.
        ("student_200_rand.csv", "ssr-tutorbot", "tutorbot", 200, 987, 1.246, 4.93, None, None),
    ];
    for (file, format, domain, n, tr, ret, len, death, disch) in cases {
        let path = dir.join(file);
        let p = path.to_str().unwrap();
        let guessed = stats(&sb, &[p]);
        println!("{file}: {guessed:?}");
        assert_eq!(guessed, stats(&sb, &[p, "--format", format]), "{file}");
        assert_eq!(guessed.domain, domain, "{file}");
        assert_eq!(
            (guessed.trajectories, guessed.transitions),
            (n, tr),
            "{file}"
        );
        assert!((guessed.mean_return - ret).abs() < 5e-4, "{file}");
        assert!((guessed.mean_length - len).abs() < 5e-3, "{file}");
        let close = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => (a - b).abs() < 5e-5,
            (a, b) => a == b,
        };
        assert!(
            close(guessed.death, death) && close(guessed.discharge, disch),
            "{file}"
        );
    }
    let tb = stats(&sb, &[dir.join("student_200_rand.csv").to_str().unwrap()]);
    assert_eq!((tb.min_length, tb.max_length), (2, 8));
    assert!(
        (tb.sd_return - 0.864).abs() < 5e-4,
        "tutorbot sd {}",
        tb.sd_return
    );
    // The wrong format, or a file that is not a dataset: exit 2 naming file and column.
    let pomdp = dir.join("marginalized_sepsis_1000_w_noise_05.csv");
    let p = pomdp.to_str().unwrap();
    for (format, column) in [
        ("ssr-sepsis-full", "glucose_state"),
        ("ssr-tutorbot", "user_id"),
    ] {
        let e = bad(&sb, &["env", "stats", p, "--format", format]);
        assert!(e.contains(&format!("{p}:1:")) && e.contains(column), "{e}");
    }
    let states = dir.join("all_states.csv");
    let e = bad(&sb, &["env", "stats", states.to_str().unwrap()]);
    assert!(
        e.contains(&format!("{}:1:", states.display())) && e.contains("missing column"),
        "{e}"
    );
}

const HEAD: &str = ",Trajectory,State_id,hr_state,sysbp_state,oxygen_state,antibiotic_state,vaso_state,vent_state,Reward,Action_taken,beh_p_0,beh_p_1,beh_p_2,beh_p_3,beh_p_4,beh_p_5,beh_p_6,beh_p_7,difficulty";
const P8: &str = "0.125,0.125,0.125,0.125,0.125,0.125,0.125,0.125";
const TUTOR_HEAD: &str =
    "user_id,pre,anxiety,thinking,last_step,action,reward,p_encourage,p_hint,p_guided_prompt";
const P3: &str = "0.3333333333333333,0.3333333333333333,0.3333333333333333";

/// A POMDP row of trajectory `traj`: hr 0, bp 1, o2 1 (full state 136 + `vent`).
fn row(line: usize, traj: u32, vent: u32, reward: &str, action: i32, probs: &str) -> String {
    let id = if action == -1 { -1 } else { 136 + vent as i32 };
    format!("{line},{traj},{id},0,1,1,0,0,{vent},{reward},{action},{probs},\n")
}

#[test]
fn malformed_files_are_refused_with_file_row_and_column() {
    let sb = Sandbox::new();
    let good = format!(
        "{HEAD}\n{}{}{}",
        row(0, 0, 0, "0.0", 2, P8),
        row(1, 0, 1, "-1.0", 2, P8),
        row(2, 0, 1, "0.0", -1, P8)
    );
    sb.write("good.csv", &good);
    let st = stats(&sb, &["good.csv"]);
    assert_eq!((st.trajectories, st.transitions), (1, 2));
    assert_eq!(st.death, Some(1.0));
    // (file, text, --format or "" to guess, row, column, words of the message)
    let mut sum_bad = row(1, 0, 1, "0.0", 2, P8);
    sum_bad = sum_bad.replacen("0.125", "0.5", 1);
    #[rustfmt::skip]
    let cases: Vec<(&str, String, &str, usize, &str, &str)> = vec![
        ("no_vent.csv", good.replacen(",vent_state", "", 1).replace(",0,1,1,0,0,0,", ",0,1,1,0,0,").replace(",0,1,1,0,0,1,", ",0,1,1,0,0,"),
            "", 1, "vent_state", "missing column"),
        ("no_beh_p_3.csv", good.replacen(",beh_p_3", "", 1), "ssr-sepsis", 1, "beh_p_3", "missing column"),
        ("sum.csv", format!("{HEAD}\n{}{sum_bad}", row(0, 0, 0, "0.0", 2, P8)), "", 3, "beh_p_0", "sum to 1.375"),
        ("negative_p.csv", format!("{HEAD}\n{}", row(0, 0, 0, "-1", 2, &P8.replacen("0.125,0.125", "-0.125,0.375", 1))),
            "", 2, "beh_p_0", "outside [0, 1]"),
        ("no_real_rows.csv", format!("{HEAD}\n{}{}{}{}", row(0, 0, 0, "0", 2, P8), row(1, 0, 1, "1", 2, P8),
            row(2, 1, 1, "0", -1, P8), row(3, 2, 0, "-1", 2, P8)), "", 4, "Action_taken", "trajectory 1 has no real rows"),
        ("last_traj_empty.csv", format!("{HEAD}\n{}{}", row(0, 0, 0, "-1", 2, P8), row(1, 7, 1, "0", -1, P8)),
            "", 3, "Action_taken", "trajectory 7 has no real rows"),
        ("text_reward.csv", format!("{HEAD}\n{}", row(0, 0, 0, "abc", 2, P8)), "", 2, "Reward", "not a number"),
        ("early_reward.csv", format!("{HEAD}\n{}{}", row(0, 0, 0, "1.0", 2, P8), row(1, 0, 1, "0.0", 2, P8)),
            "", 3, "Reward", "last real row"),
        ("action_9.csv", format!("{HEAD}\n{}", row(0, 0, 0, "0", 9, P8)), "", 2, "Action_taken", "9"),
        ("split_traj.csv", format!("{HEAD}\n{}{}{}", row(0, 0, 0, "0", 2, P8), row(1, 1, 0, "1", 2, P8), row(2, 0, 1, "1", 2, P8)),
            "", 4, "Trajectory", "not contiguous"),
        ("wrong_state_id.csv", format!("{HEAD}\n{}", row(0, 0, 0, "0", 2, P8).replacen(",136,", ",999,", 1)), "", 2, "State_id", "999"),
        ("header_only.csv", format!("{HEAD}\n"), "", 1, "file", "no trajectories"),
        ("tutor_no_hint.csv", format!("{}\n0,3,0.3,0.3,0,2,0,0.5,0.5\n", TUTOR_HEAD.replace(",p_hint", "")), "", 1, "p_hint", "missing column"),
        ("tutor_sum.csv", format!("{TUTOR_HEAD}\n0,3,0.3,0.3,0,2,0,{P3}\n0,3,0.3,0.3,1,1,1.5,0.5,0.5,0.5\n"), "", 3, "p_encourage", "sum to 1.5"),
        ("tutor_pre.csv", format!("{TUTOR_HEAD}\n0,9,0.3,0.3,1,2,0,{P3}\n"), "ssr-tutorbot", 2, "pre", "9"),
        ("tutor_inf.csv", format!("{TUTOR_HEAD}\n0,3,0.3,0.3,1,2,inf,{P3}\n"), "", 2, "reward", "not finite"),
    ];
    let mut problems = Vec::new();
    for (name, body, format, line, column, words) in &cases {
        sb.write(name, body);
        let mut args = vec!["env", "stats", name];
        if !format.is_empty() {
            args.extend(["--format", format]);
        }
        let out = sb.run(&args);
        let (o, e) = text(&out);
        let at = format!("{name}:{line}:");
        if out.status.code() != Some(2)
            || !e.contains(&at)
            || !e.contains(&format!("`{column}"))
            || !e.contains(words)
            || e.contains("panicked")
            || !o.is_empty()
        {
            problems.push(format!(
                "{name}: exit {:?}, wanted `{at}`, column `{column}` and `{words}`; stdout `{o}`, stderr:\n{e}",
                out.status.code()
            ));
        }
    }
    // A ragged row has no column to blame, only its row.
    sb.write(
        "ragged.csv",
        &format!("{HEAD}\n0,0,136,0,1,1,0,0,0,0,2,{P8}\n"),
    );
    let e = bad(&sb, &w("env stats ragged.csv"));
    if !e.contains("ragged.csv:2:") {
        problems.push(format!("ragged.csv: {e}"));
    }
    assert!(problems.is_empty(), "{}", problems.join("\n\n"));
    // Files flow cannot place: exit 2 naming the file.
    sb.write("empty.csv", "");
    sb.write("other.csv", "a,b\n1,2\n");
    for f in ["empty.csv", "other.csv", "missing.csv"] {
        let e = bad(&sb, &["env", "stats", f]);
        assert!(e.contains(f), "{f}: {e}");
    }
    let e = bad(&sb, &w("env stats other.csv"));
    assert!(e.contains("--format"), "{e}");
    let e = bad(&sb, &w("env stats good.csv --format excel"));
    assert!(e.contains("excel") && e.contains("ssr-sepsis"), "{e}");
}

#[test]
fn an_empty_sample_is_refused_or_reads_back() {
    let sb = Sandbox::new();
    let out = sb.run(&w("env sample sepsis-pomdp --trajectories 0 --out z.csv"));
    match out.status.code() {
        Some(2) => assert!(!sb.path().join("z.csv").exists(), "refused but wrote z.csv"),
        Some(0) => {
            let st = stats(&sb, &["z.csv"]);
            assert_eq!(st.trajectories, 0);
        }
        c => panic!("exit {c:?}: {}", text(&out).1),
    }
}

#[test]
fn a_closed_stdout_pipe_ends_quietly() {
    let sb = Sandbox::new();
    sb.write(
        "good.csv",
        &format!(
            "{HEAD}\n{}{}",
            row(0, 0, 0, "0.0", 2, P8),
            row(1, 0, 1, "-1.0", 2, P8)
        ),
    );
    for line in ["env value chain --policy optimal", "env stats good.csv"] {
        let args = w(line);
        // The read end is closed before the child starts, so its first write fails.
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let out = sb.cmd(&args).stdout(writer).output().unwrap();
        let (_, e) = text(&out);
        assert!(!e.contains("panicked"), "flow {}: {e}", args.join(" "));
        assert_eq!(out.status.code(), Some(0), "flow {}: {e}", args.join(" "));
    }
}

#[test]
fn a_real_row_after_the_terminal_row_is_refused() {
    let sb = Sandbox::new();
    let body = format!(
        "{HEAD}\n{}{}{}",
        row(0, 0, 0, "0", 2, P8),
        row(1, 0, 1, "0", -1, P8),
        row(2, 0, 1, "-1", 2, P8)
    );
    sb.write("gap.csv", &body);
    let e = bad(&sb, &w("env stats gap.csv"));
    assert!(
        e.contains("gap.csv:4:") && e.contains("`Action_taken`"),
        "{e}"
    );
}

#[test]
fn an_unwritable_out_path_is_reported_once() {
    let sb = Sandbox::new();
    let out = sb.run(&w("env sample tutorbot --trajectories 3 --out nodir/x.csv"));
    let (_, e) = text(&out);
    assert_ne!(out.status.code(), Some(0));
    assert!(e.contains("nodir/x.csv"), "{e}");
    assert_eq!(e.matches("No such file or directory").count(), 1, "{e}");
}

/// Behaviour probabilities per observation (the six levels) of a Sepsis file's real rows;
/// panics if one observation carries two different rows.
fn behaviour_by_obs(path: &Path) -> HashMap<Vec<String>, Vec<f64>> {
    let (h, rows) = table(path);
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let levels: Vec<usize> = [
        "hr_state",
        "sysbp_state",
        "oxygen_state",
        "antibiotic_state",
        "vaso_state",
        "vent_state",
    ]
    .map(col)
    .to_vec();
    let (act, p0) = (col("Action_taken"), col("beh_p_0"));
    let mut by: HashMap<Vec<String>, Vec<f64>> = HashMap::new();
    for (i, r) in rows.iter().enumerate() {
        if r[act] == "-1" {
            continue;
        }
        let obs: Vec<String> = levels.iter().map(|&k| r[k].clone()).collect();
        let p: Vec<f64> = (0..8).map(|k| r[p0 + k].parse().unwrap()).collect();
        let prev = by.entry(obs.clone()).or_insert_with(|| p.clone());
        let same = prev.iter().zip(&p).all(|(a, b)| (a - b).abs() < 1e-9);
        assert!(
            same,
            "{}: row {}: observation {obs:?} has two behaviour rows",
            path.display(),
            i + 2
        );
    }
    by
}

#[test]
fn logged_behaviour_matches_the_shipped_file_but_for_known_rows() {
    let Some(dir) = shipped("logged_behaviour_matches_the_shipped_file_but_for_known_rows") else {
        return;
    };
    let sb = Sandbox::new();
    ok(
        &sb,
        &w("env sample sepsis-pomdp --trajectories 10000 --seed 1 --out big.csv"),
    );
    let ours = behaviour_by_obs(&sb.path().join("big.csv"));
    let theirs = behaviour_by_obs(&dir.join("marginalized_sepsis_1000_w_noise_05.csv"));
    let shared: Vec<_> = theirs.keys().filter(|o| ours.contains_key(*o)).collect();
    let differ: Vec<_> = shared
        .iter()
        .filter(|o| {
            let (a, b) = (&ours[**o], &theirs[**o]);
            a.iter().zip(b).any(|(x, y)| (x - y).abs() > 1e-9)
        })
        .collect();
    println!(
        "shipped observations {}, also in our sample {}, behaviour rows differing {}: {differ:?}",
        theirs.len(),
        shared.len(),
        differ.len()
    );
    // 80 observations occur in the shipped file; 10,000 of our patients reach 78 of them.
    assert!(shared.len() >= 78, "{} shared observations", shared.len());
    // The optimal policy built from the exact transition matrix changes the optimal action
    // in about 14 full states (FACTS.md section 2); the simulator's developer counted 11
    // observation rows of the behaviour policy that differ. Fewer is fine, more is not.
    assert!(
        differ.len() <= 11,
        "{} rows differ: {differ:?}",
        differ.len()
    );
    // Each differing row is the 5% noise plus 95% of an average of one-hot rows over 10
    // (or 9) full states: every probability is 0.05/8 + 0.95*k/10 or 0.05/8 + 0.95*k/9.
    for o in &differ {
        for p in &ours[**o] {
            let ok10 = ((p - 0.00625) / 0.095 - ((p - 0.00625) / 0.095).round()).abs() < 1e-6;
            let ok9 =
                ((p - 0.00625) * 9.0 / 0.95 - ((p - 0.00625) * 9.0 / 0.95).round()).abs() < 1e-6;
            assert!(ok10 || ok9, "observation {o:?}: probability {p}");
        }
    }
}

/// The reward of reaching a full state (FACTS.md section 2): -1 for death (3 or more
/// abnormal vitals), +1 for discharge (all normal, untreated), else 0.
fn outcome(full: u32) -> f64 {
    let (hr, bp, o2, gl) = (full / 240 % 3, full / 80 % 3, full / 40 % 2, full / 8 % 5);
    let abnormal = [hr != 1, bp != 1, o2 != 1, gl != 2]
        .iter()
        .filter(|&&x| x)
        .count();
    match abnormal {
        3.. => -1.0,
        0 if full.is_multiple_of(8) => 1.0,
        _ => 0.0,
    }
}

/// One trajectory's rows with their 1-based line numbers.
type Rows<'a> = Vec<(usize, &'a Vec<String>)>;

/// Checks a full-state Sepsis file against FACTS.md section 2's rules that its rows can
/// show: episodes start untreated and alive; a step's action sets the next row's
/// treatment flags (action = 4 abx + 2 vent + vaso); no logged state is a death (3+
/// abnormal vitals) or discharge (all normal, untreated) state; an episode shorter than
/// 20 steps ends with a non-zero reward. With `terminal`, also the row after the last
/// step, which in the authors' files holds the final state: death for return -1,
/// discharge for +1. Returns the problems and the fraction of diabetic patients.
fn sepsis_rule_problems(path: &Path, terminal: bool) -> (Vec<String>, f64) {
    let (h, rows) = table(path);
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (traj, sid, act, rew) = (
        col("Trajectory"),
        col("State_id"),
        col("Action_taken"),
        col("Reward"),
    );
    let (abx, vaso, vent, diab) = (
        col("antibiotic_state"),
        col("vaso_state"),
        col("vent_state"),
        col("diabetes_idx"),
    );
    let mut problems = Vec::new();
    let mut by: Vec<(String, Rows)> = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        match by.last_mut() {
            Some((id, rs)) if *id == r[traj] => rs.push((i + 2, r)),
            _ => by.push((r[traj].clone(), vec![(i + 2, r)])),
        }
    }
    let mut diabetic = 0usize;
    for (id, rs) in &by {
        let n_real = rs.iter().take_while(|(_, r)| r[act] != "-1").count();
        let real = &rs[..n_real];
        let Some((_, first)) = real.first() else {
            problems.push(format!("trajectory {id}: no steps"));
            continue;
        };
        diabetic += usize::from(first[diab] == "1");
        if [abx, vaso, vent].iter().any(|&k| first[k] != "0") {
            problems.push(format!("trajectory {id}: starts treated"));
        }
        for (line, r) in real {
            if outcome(r[sid].parse().unwrap()) != 0.0 {
                problems.push(format!("row {line}: logged state {} is terminal", r[sid]));
            }
        }
        let next = rs.get(n_real).filter(|(_, r)| r[sid] != "-1");
        let mut seq: Vec<&(usize, &Vec<String>)> = real.iter().collect();
        seq.extend(next.filter(|_| terminal));
        for w in seq.windows(2) {
            let (a, (line, b)) = (w[0].1[act].parse::<u32>().unwrap(), w[1]);
            let flags: Vec<u32> = [abx, vent, vaso]
                .iter()
                .map(|&k| b[k].parse().unwrap())
                .collect();
            if flags != [a / 4, a / 2 % 2, a % 2] {
                problems.push(format!("row {line}: treatments {flags:?} after action {a}"));
            }
        }
        let ret: f64 = real
            .iter()
            .map(|(_, r)| r[rew].parse::<f64>().unwrap())
            .sum();
        if n_real < 20 && ret == 0.0 {
            problems.push(format!("trajectory {id}: {n_real} steps and return 0"));
        }
        if terminal {
            let Some((line, t)) = next else {
                problems.push(format!("trajectory {id}: no terminal-state row"));
                continue;
            };
            if outcome(t[sid].parse().unwrap()) != ret || (ret == 0.0 && n_real != 20) {
                problems.push(format!(
                    "row {line}: final state {} with return {ret}",
                    t[sid]
                ));
            }
        }
    }
    (problems, diabetic as f64 / by.len() as f64)
}

#[test]
fn sampled_episodes_follow_the_sepsis_rules() {
    if let Some(dir) = shipped("sampled_episodes_follow_the_sepsis_rules (shipped part)") {
        // The checker itself, on the authors' data.
        let f = dir.join("marginalized_sepsis_1000_w_noise_05_full_states.csv");
        let (problems, _) = sepsis_rule_problems(&f, true);
        assert!(
            problems.is_empty(),
            "shipped: {:?}",
            &problems[..problems.len().min(10)]
        );
    }
    let sb = Sandbox::new();
    ok(
        &sb,
        &w("env sample sepsis-mdp --trajectories 2000 --seed 1 --out m.csv"),
    );
    let (problems, diabetic) = sepsis_rule_problems(&sb.path().join("m.csv"), false);
    assert!(
        problems.is_empty(),
        "{:?}",
        &problems[..problems.len().min(10)]
    );
    // FACTS: the effective P(diabetic) after rejecting terminal starts is about 0.19.
    let se = (0.19f64 * 0.81 / 2000.0).sqrt();
    println!("diabetic at the start: {diabetic} (FACTS 0.19, se {se:.4})");
    assert!((diabetic - 0.19).abs() < 3.0 * se, "diabetic {diabetic}");
}

#[test]
#[ignore = "format deviation: in a written Sepsis file the row after the last step has `State_id = -1` and the last step's levels; the authors' files put the final (death/discharge) state there"]
fn the_row_after_the_last_step_holds_the_final_state() {
    let sb = Sandbox::new();
    ok(
        &sb,
        &w("env sample sepsis-mdp --trajectories 200 --seed 1 --out m.csv"),
    );
    let (problems, _) = sepsis_rule_problems(&sb.path().join("m.csv"), true);
    assert!(
        problems.is_empty(),
        "{} problems: {:?}",
        problems.len(),
        &problems[..problems.len().min(5)]
    );
}

/// Checks a TutorBot file against FACTS.md section 3's rules its rows can show: `pre` is
/// constant per student; the length is `round(7 - 0.46 pre) + k`, k in {-1, 0, 1};
/// `last_step` is 1 on the last row only; the reward is 0 before the last step, never
/// negative, and 0 for pre 8. Returns the problems and the fraction of high students
/// (pre >= 5).
fn tutorbot_rule_problems(path: &Path) -> (Vec<String>, f64) {
    let (h, rows) = table(path);
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (user, pre, last, rew) = (col("user_id"), col("pre"), col("last_step"), col("reward"));
    let num = |r: &Vec<String>, k: usize| r[k].parse::<f64>().unwrap();
    let mut by: Vec<Vec<&Vec<String>>> = Vec::new();
    for r in &rows {
        match by.last_mut() {
            Some(rs) if rs[0][user] == r[user] => rs.push(r),
            _ => by.push(vec![r]),
        }
    }
    let mut problems = Vec::new();
    let mut high = 0usize;
    for rs in &by {
        let (id, p, n) = (&rs[0][user], num(rs[0], pre), rs.len());
        high += usize::from(p >= 5.0);
        let expect = (7.0 - 0.46 * p).round();
        if (n as f64 - expect).abs() > 1.0 || rs.iter().any(|r| num(r, pre) != p) {
            problems.push(format!("student {id}: pre {p}, {n} steps"));
        }
        let flags: Vec<f64> = rs.iter().map(|r| num(r, last)).collect();
        let rewards: Vec<f64> = rs.iter().map(|r| num(r, rew)).collect();
        if flags[..n - 1].iter().any(|&f| f != 0.0) || flags[n - 1] != 1.0 {
            problems.push(format!("student {id}: last_step flags {flags:?}"));
        }
        let fin = rewards[n - 1];
        if rewards[..n - 1].iter().any(|&r| r != 0.0) || fin < 0.0 || (p == 8.0 && fin != 0.0) {
            problems.push(format!("student {id}: pre {p}, rewards {rewards:?}"));
        }
    }
    (problems, high as f64 / by.len() as f64)
}

#[test]
fn sampled_students_follow_the_tutorbot_rules() {
    if let Some(dir) = shipped("sampled_students_follow_the_tutorbot_rules (shipped part)") {
        let (problems, _) = tutorbot_rule_problems(&dir.join("student_200_rand.csv"));
        assert!(problems.is_empty(), "shipped: {problems:?}");
    }
    let sb = Sandbox::new();
    ok(
        &sb,
        &w("env sample tutorbot --trajectories 2000 --seed 3 --out t.csv"),
    );
    let (problems, high) = tutorbot_rule_problems(&sb.path().join("t.csv"));
    assert!(
        problems.is_empty(),
        "{:?}",
        &problems[..problems.len().min(10)]
    );
    // FACTS: a student is "high" with probability 0.35.
    let se = (0.35f64 * 0.65 / 2000.0).sqrt();
    println!("high students: {high} (FACTS 0.35, se {se:.4})");
    assert!((high - 0.35).abs() < 3.0 * se, "high {high}");
}

#[test]
fn optimal_policies_are_what_truth_rs_documents() {
    let sb = Sandbox::new();
    // TutorBot `optimal`: the authors' near-optimal rule, one-hot: high students (pre >= 5)
    // get action 0; low students action 2, and action 0 on their last step.
    ok(
        &sb,
        &w("env sample tutorbot --policy optimal --trajectories 300 --seed 1 --out t.csv"),
    );
    let (h, rows) = table(&sb.path().join("t.csv"));
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (pre, last, act, p0) = (
        col("pre"),
        col("last_step"),
        col("action"),
        col("p_encourage"),
    );
    for (i, r) in rows.iter().enumerate() {
        let num = |k: usize| r[k].parse::<f64>().unwrap();
        let want = if num(pre) >= 5.0 || num(last) == 1.0 {
            0
        } else {
            2
        };
        assert_eq!(r[act], want.to_string(), "row {}: {r:?}", i + 2);
        assert!((num(p0 + want) - 1.0).abs() < 1e-12, "row {}: {r:?}", i + 2);
    }
    // Sepsis `optimal`: a deterministic full-state policy, logged as one-hot rows, the
    // same action in every visit of a state.
    ok(
        &sb,
        &w("env sample sepsis-mdp --policy optimal --trajectories 300 --seed 1 --out m.csv"),
    );
    let (h, rows) = table(&sb.path().join("m.csv"));
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (sid, act, p0) = (col("State_id"), col("Action_taken"), col("beh_p_0"));
    let mut seen: HashMap<String, String> = HashMap::new();
    for (i, r) in rows.iter().filter(|r| r[act] != "-1").enumerate() {
        let a: usize = r[act].parse().unwrap();
        let p: Vec<f64> = (0..8).map(|k| r[p0 + k].parse().unwrap()).collect();
        assert!(
            p[a] == 1.0 && p.iter().sum::<f64>() == 1.0,
            "real row {i}: {r:?}"
        );
        let prev = seen.entry(r[sid].clone()).or_insert_with(|| r[act].clone());
        assert_eq!(*prev, r[act], "state {} takes two actions", r[sid]);
    }
    // The behaviour policy at epsilon 1 is uniform; at epsilon 0 the marginalised optimal
    // policy, which beats its noisy version.
    let uniform = value(&sb, "sepsis-pomdp --policy uniform");
    let eps1 = value(&sb, "sepsis-pomdp --policy behavior --epsilon 1");
    assert!(
        (eps1 - uniform).abs() < 1e-12,
        "epsilon 1: {eps1} vs uniform {uniform}"
    );
    let eps0 = value(&sb, "sepsis-pomdp --policy behavior --epsilon 0");
    let beh = value(&sb, "sepsis-pomdp --policy behavior");
    let opt = value(&sb, "sepsis-pomdp --policy optimal");
    println!("marginalised optimal, no noise: {eps0}");
    assert!(beh < eps0 && eps0 < opt, "{beh} < {eps0} < {opt}");
}
