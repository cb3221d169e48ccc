//! Issue 25's accounting: the work of each expensive training kernel against the core's
//! peak, on one RRS train half of Sepsis-POMDP N=1000 (500 trajectories).
//!
//! Run (release profile, from the workspace root):
//!
//! ```text
//! cargo bench -p flow-stages --bench kernels -- [--runs N] [--csv PATH] --peak GFLOPS [--only NAME] [--repeat N]
//! ```
//!
//! What it prints:
//! 1. The core's f64 peak as `bench/peak.sh` measured it (`--peak`, in Gflop/s).
//! 2. Per kernel, one training of a mid-grid AH pair (and its widest variant): the
//!    floating-point operations and operand bytes the network kernels do (counted by
//!    `flow_stages::nn::count`, exact for forward, backward and Adam), the median wall time
//!    of `--runs` trainings in CPU seconds of the thread, the achieved rate and its share of the f64 vector peak. Work
//!    outside the counted kernels (losses, softmaxes, the objective, random draws, MOPO's
//!    table rollouts) is in the time but not in the count, so the rate is a lower bound of
//!    the counted kernels' own rate; the `counted calls` column shows how many kernel calls
//!    the time is spread over.
//!
//! `--only NAME --repeat N` runs one kernel's training N times and nothing else, for a
//! profiler (`perf record -g`).
//!
//! Data: the authors' `marginalized_sepsis_1000_w_noise_05.csv` as in `train_times`
//! (`--csv`, `$SSR_DATA`, `../shared/reference/ssr-data/`), else a simulated draw of the same
//! behaviour policy (the bench says so).

use std::error::Error as StdError;
use std::path::PathBuf;

use flow_stages::algo::{AlgoConfig, train_from};
use flow_stages::data::csv::{Format, read};
use flow_stages::data::{Dataset, DomainKind};
use flow_stages::nn::count;
use flow_stages::sim::{NamedPolicy, sample};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha20Rng;
use serde_json::{Map, Value, json};

type Res<T> = std::result::Result<T, Box<dyn StdError>>;

const CSV_NAME: &str = "marginalized_sepsis_1000_w_noise_05.csv";

/// One measured training: a pair's pretraining (BC or G fit) or its training from it.
struct Kernel {
    name: &'static str,
    algo: &'static str,
    params: Value,
    /// Time the pretraining fit alone (true) or the training from a fitted start (false).
    pretrain: bool,
}

fn kernels() -> Vec<Kernel> {
    let k = |name, algo, params, pretrain| Kernel {
        name,
        algo,
        params,
        pretrain,
    };
    vec![
        k(
            "mini-pois-64",
            "bc_mini_pois",
            json!({"hidden": [64, 64], "epochs": 20, "safety": 0.01, "ess_penalty": 0.01}),
            false,
        ),
        k(
            "mini-pois-128",
            "bc_mini_pois",
            json!({"hidden": [128, 128], "epochs": 25, "safety": 0.01, "ess_penalty": 0.01}),
            false,
        ),
        k(
            "mbsqi-q-64",
            "mbsqi",
            json!({"hidden": 64, "epochs": 20, "threshold": 0.3, "beta": 2.0}),
            false,
        ),
        k(
            "mbsqi-q-128",
            "mbsqi",
            json!({"hidden": 128, "epochs": 25, "threshold": 0.3, "beta": 2.0}),
            false,
        ),
        k(
            "bc-fit-64",
            "bc_mini_pois",
            json!({"hidden": [64, 64], "epochs": 20}),
            true,
        ),
        k(
            "g-fit-64",
            "mbsqi",
            json!({"hidden": 64, "epochs": 20}),
            true,
        ),
        k(
            "g-fit-128",
            "mbsqi",
            json!({"hidden": 128, "epochs": 25}),
            true,
        ),
        k(
            "mopo",
            "mopo",
            json!({"iterations": 2000, "ensembles": 4, "lambda": 0.1}),
            false,
        ),
    ]
}

struct Args {
    runs: usize,
    csv: Option<PathBuf>,
    only: Option<String>,
    repeat: usize,
    /// The f64 peak in Gflop/s, as `bench/peak.sh` printed it.
    peak: Option<f64>,
}

fn parse_args() -> Res<Args> {
    let mut a = Args {
        runs: 5,
        csv: None,
        only: None,
        repeat: 20,
        peak: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(x) = it.next() {
        match x.as_str() {
            "--runs" => a.runs = it.next().ok_or("--runs needs a value")?.parse()?,
            "--csv" => a.csv = Some(it.next().ok_or("--csv needs a path")?.into()),
            "--only" => a.only = Some(it.next().ok_or("--only needs a kernel name")?),
            "--repeat" => a.repeat = it.next().ok_or("--repeat needs a value")?.parse()?,
            "--peak" => a.peak = Some(it.next().ok_or("--peak needs Gflop/s")?.parse()?),
            // `cargo bench` passes `--bench`; other harness flags are ignored too.
            _ => {}
        }
    }
    if a.runs == 0 || a.repeat == 0 {
        return Err("--runs and --repeat must be at least 1".into());
    }
    Ok(a)
}

fn load_data(csv: Option<&PathBuf>) -> Res<(Dataset, String)> {
    let mut candidates: Vec<PathBuf> = csv.into_iter().cloned().collect();
    if candidates.is_empty() {
        if let Ok(dir) = std::env::var("SSR_DATA") {
            candidates.push(PathBuf::from(dir).join(CSV_NAME));
        }
        let shared = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../shared/reference/ssr-data"
        );
        candidates.push(PathBuf::from(shared).join(CSV_NAME));
    }
    if let Some(p) = candidates.iter().find(|p| p.is_file()) {
        return Ok((
            read(p, Format::SsrSepsis)?,
            format!("authors' file {CSV_NAME}"),
        ));
    }
    println!("skipped csv: {CSV_NAME} not found; simulating instead");
    let d = sample(
        DomainKind::SepsisPomdp,
        NamedPolicy::Behavior,
        0.05,
        1000,
        0,
    )?;
    Ok((d, "simulated: 1000 trajectories, seed 0".into()))
}

/// The first RRS-like train half: ids shuffled by seed 0, the first half kept.
fn train_half(data: &Dataset) -> Dataset {
    let mut ids: Vec<u32> = data.trajectories.iter().map(|t| t.id).collect();
    ids.shuffle(&mut ChaCha20Rng::seed_from_u64(0));
    let mut keep = ids[..ids.len() / 2].to_vec();
    keep.sort_unstable();
    data.subset(&keep)
}

/// A prepared kernel: its config and, for trainings from a fit, the fitted start.
struct Ready {
    cfg: AlgoConfig,
    start: Option<flow_stages::nn::Mlp>,
}

fn prepare(k: &Kernel, data: &Dataset) -> Res<Ready> {
    let params: Map<String, Value> = k.params.as_object().cloned().ok_or("params")?;
    let cfg = AlgoConfig::from_params(k.algo, &params)?;
    let start = match (&k.pretrain, cfg.pretraining(0)) {
        (false, Some(p)) => Some(p.fit(data, &mut ChaCha20Rng::seed_from_u64(1))?),
        _ => None,
    };
    Ok(Ready { cfg, start })
}

/// One run of the kernel: seconds and the counted work.
fn run_once(k: &Kernel, r: &Ready, data: &Dataset) -> Res<(f64, count::Counts)> {
    let mut rng = ChaCha20Rng::seed_from_u64(2);
    count::take();
    let t = cpu_seconds();
    if k.pretrain {
        let p = r.cfg.pretraining(0).ok_or("no pretraining")?;
        std::hint::black_box(p.fit(data, &mut rng)?);
    } else {
        std::hint::black_box(train_from(&r.cfg, data, r.start.clone(), &mut rng)?);
    }
    Ok((cpu_seconds() - t, count::take()))
}

/// Seconds this thread has run on a CPU (`/proc/thread-self/schedstat`): on a shared
/// machine the wall time would count other processes' slices.
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns / 1e9)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Res<()> {
    let args = parse_args()?;
    let (all, origin) = load_data(args.csv.as_ref())?;
    let half = train_half(&all);
    let list = kernels();
    if let Some(name) = &args.only {
        let k = list
            .iter()
            .find(|k| k.name == name)
            .ok_or_else(|| format!("no kernel `{name}`"))?;
        let r = prepare(k, &half)?;
        for _ in 0..args.repeat {
            run_once(k, &r, &half)?;
        }
        return Ok(());
    }
    println!(
        "data: {origin}; train half {} trajectories, {} transitions",
        half.trajectories.len(),
        half.transitions()
    );
    println!("load average at start: {}", loadavg());
    let pd = peak_f64(args.peak)?;
    println!();
    println!(
        "| kernel | algo | Mflop | MB | flop/byte | counted calls | median CPU s | Gflop/s | % of f64 peak |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|");
    for k in &list {
        let r = prepare(k, &half)?;
        let mut times = Vec::with_capacity(args.runs);
        let mut c = count::Counts::default();
        for _ in 0..args.runs {
            let (t, got) = run_once(k, &r, &half)?;
            times.push(t);
            c = got;
        }
        let s = median(times);
        let rate = c.flops as f64 / s;
        println!(
            "| {} | {} | {:.1} | {:.1} | {:.2} | {} | {:.4} | {:.2} | {:.1} |",
            k.name,
            k.algo,
            c.flops as f64 / 1e6,
            c.bytes as f64 / 1e6,
            c.flops as f64 / c.bytes.max(1) as f64,
            c.calls,
            s,
            rate / 1e9,
            100.0 * rate / pd
        );
    }
    adam_table(args.runs);
    println!("load average at end: {}", loadavg());
    Ok(())
}

/// Adam's step against the element-wise `Zip` form it had before issue 25 (the same
/// operations, so the same bits: `nn::adam`'s test checks that), same window, 5,000 steps
/// on each of the grid's widths.
fn adam_table(runs: usize) {
    use flow_stages::data::Activation;
    use flow_stages::nn::{Adam, Mlp};
    println!();
    println!("| Adam, 5,000 steps | params | zip form CPU s | slice + pulp CPU s | ratio |");
    println!("|---|---:|---:|---:|---:|");
    for width in [32, 64, 128] {
        let mut rng = ChaCha20Rng::seed_from_u64(4);
        let net = Mlp::new(6, &[width, width], 8, Activation::Relu, &mut rng);
        let mut g = net.zeros_like();
        for l in &mut g.layers {
            l.w.fill(1e-3);
            l.b.fill(-1e-3);
        }
        let params: usize = net.layers.iter().map(|d| d.w.len() + d.b.len()).sum();
        // CPU seconds of 5,000 steps of one form from a fresh optimiser.
        let time = |step: fn(&mut Adam, &mut Mlp, &Mlp)| {
            let mut p = net.clone();
            let mut adam = Adam::new(&p, 1e-3);
            let t0 = cpu_seconds();
            for _ in 0..5000 {
                step(&mut adam, &mut p, &g);
            }
            std::hint::black_box(p);
            cpu_seconds() - t0
        };
        let a = median((0..runs).map(|_| time(Adam::step_elementwise)).collect());
        let b = median((0..runs).map(|_| time(Adam::step)).collect());
        println!(
            "| [{width}, {width}] | {params} | {a:.4} | {b:.4} | {:.2} |",
            a / b
        );
    }
}

/// The f64 peak in flop/s: `--peak`, else `$FLOW_PEAK_F64` (both in Gflop/s, as
/// `bench/peak.sh` prints them). The FMA loop lives there, compiled for the host CPU,
/// because this workspace forbids the `unsafe` that `#[target_feature]` needs.
fn peak_f64(arg: Option<f64>) -> Res<f64> {
    let g = match arg {
        Some(g) => g,
        None => std::env::var("FLOW_PEAK_F64")
            .map_err(|_| "give the f64 peak: --peak GFLOPS (run bench/peak.sh)")?
            .parse()?,
    };
    println!("f64 peak, one thread: {g:.1} Gflop/s (bench/peak.sh)");
    Ok(g * 1e9)
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unavailable".into())
}
