//! Seconds per training of every algorithm on one RRS train half of Sepsis-POMDP N=1000
//! (500 trajectories), and the projected wall time of the paper's 540-pair grid.
//!
//! Run (release profile, from the workspace root):
//!
//! ```text
//! cargo bench -p flow-stages --bench train_times -- [--runs N] [--grid-runs N] [--no-grid] [--csv PATH]
//! ```
//!
//! Data: the authors' `marginalized_sepsis_1000_w_noise_05.csv` when it is readable
//! (`--csv`, else `$SSR_DATA/...`, else `../shared/reference/ssr-data/...` beside the repository); when it is
//! absent the bench says "skipped csv" and simulates 1000 trajectories of the same
//! behaviour policy instead, so it always runs. The train half is a seeded 50/50 split.
//!
//! Two measurements:
//! 1. Per algorithm, the default parameters and the slowest grid point: median of
//!    `--runs` (default 3) trainings, each from the same seed. The size scaling below
//!    uses the same number of runs.
//! 2. The grid projection: `--grid-runs` (default 1) trainings of every one of the 540 AH
//!    pairs on the train half, and of each algorithm's default point at 500, 800 (a 5-fold
//!    CV train set) and 1000 trajectories (retrain on all). A pair's time on a subset of n trajectories is its
//!    500-trajectory time times its algorithm's ratio t(n)/t(500); the sum over the 16
//!    subsets (K = 5) or 26 subsets (K = 10) and the 540 pairs, divided by 2 cores, is the
//!    projected wall time of the grid's training tasks.
//!
//! The grid's dimensions are split into those expected to change the amount of work
//! (`cost`: widths, epochs, iterations, ensembles) and the rest (`free`); the "slowest
//! point" of the first table is the last value of every cost dimension, and the grid
//! table reports the measured spread over the free dimensions.

use std::error::Error as StdError;
use std::path::PathBuf;
use std::time::Instant;

use flow_stages::algo::{AlgoConfig, train};
use flow_stages::data::csv::{Format, read};
use flow_stages::data::{Dataset, DomainKind};
use flow_stages::sim::{NamedPolicy, sample};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha20Rng;
use serde_json::{Map, Value, json};

type Res<T> = std::result::Result<T, Box<dyn StdError>>;

const CSV_NAME: &str = "marginalized_sepsis_1000_w_noise_05.csv";
const SEED: u64 = 0;

/// One algorithm's paper grid, split into the dimensions that change the work
/// (`cost`) and those assumed not to (`free`, with their number of values).
struct AlgoGrid {
    algo: &'static str,
    cost: Vec<(&'static str, Vec<Value>)>,
    free: Vec<(&'static str, Vec<Value>)>,
}

fn widths() -> Vec<Value> {
    vec![json!([32, 32]), json!([64, 64]), json!([128, 128])]
}
fn epochs() -> Vec<Value> {
    vec![json!(15), json!(20), json!(25)]
}
fn vals(v: &[f64]) -> Vec<Value> {
    v.iter().map(|x| json!(x)).collect()
}

/// The 540-pair Sepsis-POMDP grid of `pipelines/paper/sepsis-pomdp-1000.yaml`.
fn paper_grids() -> Vec<AlgoGrid> {
    let pois = |algo| AlgoGrid {
        algo,
        cost: vec![("hidden", widths()), ("epochs", epochs())],
        free: vec![
            ("safety", vals(&[0.0, 0.01, 0.05])),
            ("ess_penalty", vals(&[0.0, 0.01, 0.05])),
        ],
    };
    vec![
        AlgoGrid {
            algo: "bc",
            cost: vec![("hidden", widths()), ("epochs", epochs())],
            free: vec![("safety", vals(&[0.0, 0.01, 0.05]))],
        },
        AlgoGrid {
            algo: "bcq",
            cost: vec![("hidden", widths()), ("epochs", epochs())],
            free: vec![("threshold", vals(&[0.1, 0.3, 0.5]))],
        },
        AlgoGrid {
            algo: "mbsqi",
            cost: vec![("hidden", widths()), ("epochs", epochs())],
            free: vec![
                ("threshold", vals(&[0.1, 0.3, 0.5])),
                ("beta", vals(&[1.0, 2.0, 4.0])),
            ],
        },
        pois("pois"),
        pois("bc_pois"),
        pois("bc_mini_pois"),
        AlgoGrid {
            algo: "pmdp",
            cost: vec![
                ("iterations", vec![json!(1000), json!(5000), json!(10000)]),
                ("ensembles", vec![json!(3), json!(5), json!(7)]),
            ],
            free: vec![
                ("beta", vals(&[0.0, 0.1, 0.5])),
                ("temperature", vals(&[0.05, 0.1, 0.2])),
            ],
        },
        AlgoGrid {
            algo: "mopo",
            cost: vec![
                ("hidden", widths()),
                ("iterations", vec![json!(1000), json!(2000), json!(3000)]),
                ("ensembles", vec![json!(3), json!(4), json!(5)]),
            ],
            free: vec![("lambda", vals(&[0.0, 0.1, 0.2]))],
        },
    ]
}

/// The cross product of named value lists, in row-major order (one empty point for none).
fn cross(dims: &[(&'static str, Vec<Value>)]) -> Vec<Map<String, Value>> {
    let mut pts = vec![Map::new()];
    for (k, vs) in dims {
        pts = pts
            .into_iter()
            .flat_map(|p| {
                vs.iter().map(move |v| {
                    let mut q = p.clone();
                    q.insert((*k).to_string(), v.clone());
                    q
                })
            })
            .collect();
    }
    pts
}

impl AlgoGrid {
    /// Every point of the cost grid, in row-major order.
    fn cost_points(&self) -> Vec<Map<String, Value>> {
        cross(&self.cost)
    }

    /// Every point of the free dimensions, in row-major order.
    fn free_points(&self) -> Vec<Map<String, Value>> {
        cross(&self.free)
    }

    /// The grid point with the most work: the last value of every cost dimension.
    fn slowest(&self) -> Map<String, Value> {
        self.cost
            .iter()
            .filter_map(|(k, vs)| vs.last().map(|v| ((*k).to_string(), v.clone())))
            .collect()
    }
}

struct Args {
    runs: usize,
    grid_runs: usize,
    grid: bool,
    csv: Option<PathBuf>,
}

fn parse_args() -> Res<Args> {
    let mut a = Args {
        runs: 3,
        grid_runs: 1,
        grid: true,
        csv: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(x) = it.next() {
        match x.as_str() {
            "--runs" => a.runs = it.next().ok_or("--runs needs a value")?.parse()?,
            "--grid-runs" => a.grid_runs = it.next().ok_or("--grid-runs needs a value")?.parse()?,
            "--no-grid" => a.grid = false,
            "--csv" => a.csv = Some(it.next().ok_or("--csv needs a path")?.into()),
            // `cargo bench` passes `--bench`; other harness flags are ignored too.
            _ => {}
        }
    }
    if a.runs == 0 || a.grid_runs == 0 {
        return Err("--runs and --grid-runs must be at least 1".into());
    }
    Ok(a)
}

fn load_data(args: &Args) -> Res<(Dataset, String)> {
    let candidates: Vec<PathBuf> = match &args.csv {
        Some(p) => vec![p.clone()],
        None => {
            let mut v = Vec::new();
            if let Ok(dir) = std::env::var("SSR_DATA") {
                v.push(PathBuf::from(dir).join(CSV_NAME));
            }
            // The workplace's shared folder beside the repository root.
            v.push(
                PathBuf::from(concat!(
                    env!("CARGO_MANIFEST_DIR"),
                    "/../../shared/reference/ssr-data"
                ))
                .join(CSV_NAME),
            );
            v
        }
    };
    for p in &candidates {
        if p.is_file() {
            let d = read(p, Format::SsrSepsis)?;
            return Ok((d, format!("authors' file {}", p.display())));
        }
    }
    println!(
        "skipped csv: {CSV_NAME} not found (looked in {}); simulating instead",
        candidates
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let d = sample(
        DomainKind::SepsisPomdp,
        NamedPolicy::Behavior,
        0.05,
        1000,
        SEED,
    )?;
    Ok((
        d,
        "simulated: 1000 trajectories, behaviour eps 0.05, seed 0".into(),
    ))
}

/// A seeded random subset of `n` trajectories (the first RRS train half for n = N/2).
fn subset(data: &Dataset, n: usize) -> Dataset {
    let mut ids: Vec<u32> = data.trajectories.iter().map(|t| t.id).collect();
    ids.shuffle(&mut ChaCha20Rng::seed_from_u64(SEED));
    let mut keep = ids[..n.min(ids.len())].to_vec();
    keep.sort_unstable();
    data.subset(&keep)
}

/// Seconds of one training.
fn time_once(cfg: &AlgoConfig, data: &Dataset) -> Res<f64> {
    let mut rng = ChaCha20Rng::seed_from_u64(SEED);
    let t = Instant::now();
    let p = train(cfg, data, &mut rng)?;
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
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn time_median(cfg: &AlgoConfig, data: &Dataset, runs: usize) -> Res<(f64, f64, f64)> {
    let mut v = Vec::with_capacity(runs);
    for _ in 0..runs {
        v.push(time_once(cfg, data)?);
    }
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(0.0, f64::max);
    Ok((median(v), lo, hi))
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unavailable".into())
}

fn label(m: &Map<String, Value>) -> String {
    if m.is_empty() {
        return "default".into();
    }
    m.iter()
        .map(|(k, v)| format!("{k}={}", v.to_string().replace(' ', "")))
        .collect::<Vec<_>>()
        .join(",")
}

fn main() -> Res<()> {
    let args = parse_args()?;
    let (all, origin) = load_data(&args)?;
    let half = subset(&all, all.trajectories.len() / 2);
    println!("data: {origin}");
    println!(
        "train half: {} trajectories, {} transitions; runs per median: {}",
        half.trajectories.len(),
        half.transitions(),
        args.runs
    );
    println!("load average at start: {}", loadavg());
    let grids = paper_grids();

    println!();
    println!("| algorithm | point | median s | min s | max s |");
    println!("|---|---|---:|---:|---:|");
    for g in &grids {
        for point in [Map::new(), g.slowest()] {
            let cfg = AlgoConfig::from_params(g.algo, &point)?;
            let (med, lo, hi) = time_median(&cfg, &half, args.runs)?;
            println!(
                "| {} | {} | {med:.3} | {lo:.3} | {hi:.3} |",
                g.algo,
                label(&point)
            );
        }
    }
    println!("load average after per-algorithm table: {}", loadavg());

    if !args.grid {
        return Ok(());
    }

    // Size scaling of the default point: subsets of 800 (5-fold CV train) and 1000 (all).
    let n = all.trajectories.len();
    let sizes = [n / 2, n * 4 / 5, n];
    let sets: Vec<Dataset> = sizes.iter().map(|&k| subset(&all, k)).collect();
    println!();
    println!(
        "| algorithm | s at {} | s at {} | s at {} | ratio {} | ratio {} |",
        sizes[0], sizes[1], sizes[2], sizes[1], sizes[2]
    );
    println!("|---|---:|---:|---:|---:|---:|");
    let mut ratios = Vec::new();
    for g in &grids {
        let cfg = AlgoConfig::from_params(g.algo, &Map::new())?;
        let t: Vec<f64> = sets
            .iter()
            .map(|d| time_median(&cfg, d, args.runs).map(|t| t.0))
            .collect::<Res<_>>()?;
        let r = (t[1] / t[0], t[2] / t[0]);
        println!(
            "| {} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2} |",
            g.algo, t[0], t[1], t[2], r.0, r.1
        );
        ratios.push(r);
    }

    // Every AH pair of the grid, on the train half.
    println!();
    println!("grid: median of {} run(s) per AH pair", args.grid_runs);
    println!("| algorithm | cost point | AH pairs | min s | median s | max s |");
    println!("|---|---|---:|---:|---:|---:|");
    let mut total_pairs = 0;
    let mut sum_half = 0.0; // seconds, one training of every AH pair on 500 trajectories
    let mut sum_16 = 0.0; // K = 5: 10 halves + 5 CV trains + 1 retrain
    let mut sum_26 = 0.0; // K = 10: 20 halves + 5 CV trains + 1 retrain
    let mut per_algo = Vec::new();
    for (g, &(r800, r1000)) in grids.iter().zip(&ratios) {
        let mut algo_sum = 0.0;
        let mut pairs = 0;
        let mut slowest = (0.0, String::new());
        for cost in g.cost_points() {
            let mut times = Vec::new();
            for free in g.free_points() {
                let mut point = cost.clone();
                point.extend(free);
                let cfg = AlgoConfig::from_params(g.algo, &point)?;
                let t = time_median(&cfg, &half, args.grid_runs)?.0;
                if t > slowest.0 {
                    slowest = (t, label(&point));
                }
                times.push(t);
            }
            let lo = times.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = times.iter().copied().fold(0.0, f64::max);
            algo_sum += times.iter().sum::<f64>();
            pairs += times.len();
            println!(
                "| {} | {} | {} | {lo:.3} | {:.3} | {hi:.3} |",
                g.algo,
                label(&cost),
                times.len(),
                median(times.clone())
            );
        }
        total_pairs += pairs;
        sum_half += algo_sum;
        sum_16 += algo_sum * (10.0 + 5.0 * r800 + r1000);
        sum_26 += algo_sum * (20.0 + 5.0 * r800 + r1000);
        per_algo.push((g.algo, pairs, algo_sum, r800, r1000, slowest));
    }
    println!();
    println!(
        "| algorithm | AH pairs | s, one training of each pair (500 traj.) | core-hours, 16 subsets | core-hours, 26 subsets | slowest pair measured |"
    );
    println!("|---|---:|---:|---:|---:|---|");
    for (a, k, s, r800, r1000, (ts, tl)) in &per_algo {
        println!(
            "| {a} | {k} | {s:.1} | {:.3} | {:.3} | {tl}: {ts:.3} s |",
            s * (10.0 + 5.0 * r800 + r1000) / 3600.0,
            s * (20.0 + 5.0 * r800 + r1000) / 3600.0
        );
    }
    println!();
    println!("AH pairs: {total_pairs}");
    println!(
        "one training of every pair on 500 trajectories: {:.0} s = {:.2} core-hours",
        sum_half,
        sum_half / 3600.0
    );
    println!(
        "projected, 16 subsets per pair (K=5: 5 RRS + 5 swaps + 5 CV folds + all): {:.2} core-hours = {:.2} h on 2 cores",
        sum_16 / 3600.0,
        sum_16 / 3600.0 / 2.0
    );
    println!(
        "projected, 26 subsets per pair (K=10, as in pipelines/paper): {:.2} core-hours = {:.2} h on 2 cores",
        sum_26 / 3600.0,
        sum_26 / 3600.0 / 2.0
    );
    println!(
        "projected with time linear in trajectories (ratios 1.6, 2.0 instead of measured): \
         16 subsets {:.2} h, 26 subsets {:.2} h on 2 cores",
        sum_half * 20.0 / 3600.0 / 2.0,
        sum_half * 30.0 / 3600.0 / 2.0
    );
    println!("load average at end: {}", loadavg());
    Ok(())
}
