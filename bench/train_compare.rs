//! flow's side of `bench/compare.sh`: the BC / POIS family trainings of the lean PyTorch
//! reference (`../shared/bench/torch_ssr.py`), with matched configurations, on the same
//! train half, as JSON lines.
//!
//! ```text
//! cargo bench -p flow-stages --bench train_compare -- --csv PATH --train-ids FILE [--runs N]
//! ```
//!
//! `--train-ids`: the trajectory ids of the train half, one per line (compare.sh writes
//! the half `torch_ssr.py` draws: numpy `RandomState(0).choice(ids, N // 2)`). Every case
//! prints one line `{"case", "algo", "params", "times", "median_s", "steps", ...}`; times
//! are wall-clock (`Instant`) around `flow_stages::algo::train` only, each run from the
//! same seed, after one untimed warm-up training.

use std::error::Error as StdError;
use std::path::PathBuf;
use std::time::Instant;

use flow_stages::algo::{AlgoConfig, train};
use flow_stages::data::Dataset;
use flow_stages::data::csv::{Format, read};
use rand::SeedableRng;
use rand_chacha::ChaCha20Rng;
use serde_json::{Map, Value, json};

type Res<T> = std::result::Result<T, Box<dyn StdError>>;

struct Args {
    csv: PathBuf,
    train_ids: PathBuf,
    runs: usize,
    cases: Option<Vec<String>>,
}

fn parse_args() -> Res<Args> {
    let mut csv = None;
    let mut train_ids = None;
    let mut runs = 3;
    let mut cases = None;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--csv" => csv = it.next().map(PathBuf::from),
            "--train-ids" => train_ids = it.next().map(PathBuf::from),
            "--runs" => runs = it.next().ok_or("--runs needs a value")?.parse()?,
            "--cases" => {
                cases = it
                    .next()
                    .map(|s| s.split(',').map(str::to_string).collect())
            }
            "--bench" => {}
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    Ok(Args {
        csv: csv.ok_or("--csv PATH is required")?,
        train_ids: train_ids.ok_or("--train-ids FILE is required")?,
        runs: runs.max(1),
        cases,
    })
}

fn config(algo: &str, params: &Value) -> Res<AlgoConfig> {
    let map: Map<String, Value> = params.as_object().cloned().unwrap_or_default();
    Ok(AlgoConfig::from_params(algo, &map)?)
}

fn time_once(cfg: &AlgoConfig, data: &Dataset) -> Res<f64> {
    let t = Instant::now();
    let p = train(cfg, data, &mut ChaCha20Rng::seed_from_u64(1))?;
    let s = t.elapsed().as_secs_f64();
    std::hint::black_box(p);
    Ok(s)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// One matched case: its name in `torch_ssr.py`, flow's algorithm and parameters, and the
/// optimiser steps flow takes (for per-step ratios).
struct Case {
    name: String,
    algo: &'static str,
    params: Value,
    steps: usize,
}

fn cases(n_rows: usize, n_trajs: usize) -> Vec<Case> {
    let per_epoch = |batch: usize| n_rows.div_ceil(batch);
    let mut out = Vec::new();
    for h in [32usize, 64, 128] {
        for ep in [15usize, 25] {
            out.push(Case {
                name: format!("bc [{h},{h}] {ep}"),
                algo: "bc",
                params: json!({"hidden": [h, h], "epochs": ep, "safety": 0.0, "lr": 1e-3, "batch": 16}),
                steps: ep * per_epoch(16),
            });
        }
    }
    out.push(Case {
        name: "pois [64,64] 15".into(),
        algo: "pois",
        params: json!({"hidden": [64, 64], "epochs": 15, "safety": 0.0, "lr": 1e-4, "batch": 0, "ess_penalty": 4.0}),
        steps: 15,
    });
    // BC+POIS: flow's BC phase takes minibatches of 64 at the POIS learning rate.
    out.push(Case {
        name: "bc_pois [64,64] 15+15".into(),
        algo: "bc_pois",
        params: json!({"hidden": [64, 64], "epochs": 15, "safety": 0.0, "lr": 1e-4, "batch": 0, "ess_penalty": 4.0}),
        steps: 15 * per_epoch(64) + 15,
    });
    // BC+mini-POIS, and its BC phase alone (the same `fit` call), to split the two.
    out.push(Case {
        name: "bc_mini_pois [64,64] 15+15".into(),
        algo: "bc_mini_pois",
        params: json!({"hidden": [64, 64], "epochs": 15, "safety": 0.01, "lr": 3e-4, "batch": 4, "ess_penalty": 0.01}),
        steps: 15 * per_epoch(64) + 15 * n_trajs.div_ceil(4),
    });
    out.push(Case {
        name: "bc_mini_pois bc phase".into(),
        algo: "bc",
        params: json!({"hidden": [64, 64], "epochs": 15, "safety": 0.01, "lr": 3e-4, "batch": 64}),
        steps: 15 * per_epoch(64),
    });
    out
}

fn main() -> Res<()> {
    let args = parse_args()?;
    let all = read(&args.csv, Format::SsrSepsis)?;
    let ids: Vec<u32> = std::fs::read_to_string(&args.train_ids)?
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.trim().parse::<u32>())
        .collect::<Result<_, _>>()?;
    let half = all.subset(&ids);
    let (n_rows, n_trajs) = (half.transitions(), half.trajectories.len());
    println!(
        "{}",
        json!({"meta": {"train_trajectories": n_trajs, "train_transitions": n_rows, "runs": args.runs}})
    );
    // Untimed warm-up (page faults, allocator).
    time_once(&config("bc", &json!({"epochs": 1}))?, &half)?;
    for case in cases(n_rows, n_trajs) {
        if let Some(keep) = &args.cases
            && !keep.iter().any(|k| case.name.starts_with(k.as_str()))
        {
            continue;
        }
        let cfg = config(case.algo, &case.params)?;
        let times = (0..args.runs)
            .map(|_| time_once(&cfg, &half))
            .collect::<Res<Vec<f64>>>()?;
        let med = median(times.clone());
        println!(
            "{}",
            json!({
                "case": case.name,
                "algo": case.algo,
                "params": case.params,
                "times": times,
                "median_s": med,
                "steps": case.steps,
            })
        );
    }
    Ok(())
}
