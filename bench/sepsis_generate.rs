//! Seconds to simulate Sepsis trajectories (issue 3: 5000 trajectories in well under a
//! second). Run: `cargo bench -p flow-stages --bench sepsis_generate`.
//!
//! The exact model and the optimal policy are built once per process (about 0.4 s) and
//! are timed separately from generation.

use std::time::Instant;

use flow_stages::data::DomainKind;
use flow_stages::sim::{NamedPolicy, sample};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let t = Instant::now();
    let warm =
        sample(DomainKind::SepsisPomdp, NamedPolicy::Behavior, 0.05, 10, 0).expect("simulate");
    println!(
        "model + optimal policy + 10 trajectories (once per process): {:.3} s",
        t.elapsed().as_secs_f64()
    );
    assert_eq!(warm.trajectories.len(), 10);
    for (domain, n) in [
        (DomainKind::SepsisPomdp, 1000),
        (DomainKind::SepsisPomdp, 5000),
        (DomainKind::SepsisMdp, 5000),
    ] {
        let times: Vec<f64> = (0..7)
            .map(|seed| {
                let t = Instant::now();
                let d = sample(domain, NamedPolicy::Behavior, 0.05, n, seed).expect("simulate");
                assert_eq!(d.trajectories.len(), n);
                t.elapsed().as_secs_f64()
            })
            .collect();
        println!(
            "{:<13} {n:>5} trajectories: median {:.4} s over 7 runs",
            domain.name(),
            median(times)
        );
    }
}
