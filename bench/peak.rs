//! The core's floating-point peak: independent fused multiply-add chains, enough of them
//! to cover the FMA latency on every FMA port, in f64 and f32, on one thread.
//!
//! Compiled by `bench/peak.sh` with `rustc -C target-cpu=native`, outside the workspace
//! (whose lints forbid the `unsafe` a `#[target_feature]` function needs), so the loop
//! uses the widest FMA the host has. Prints Gflop/s per second of the thread's CPU time, best of 5.

/// Seconds this thread has run on a CPU (`/proc/thread-self/schedstat`), so a loaded
/// machine's time slicing does not count against the loop.
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").expect("schedstat");
    let ns: f64 = s.split_whitespace().next().expect("field").parse().expect("number");
    ns / 1e9
}

const CHAINS: usize = 12;
const ITERS: usize = 50_000_000;

macro_rules! peak {
    ($name:ident, $t:ty, $lanes:expr) => {
        fn $name() -> f64 {
            let mut best = 0.0f64;
            for _ in 0..5 {
                let seed: $t = std::hint::black_box(1.0);
                let (a, b): ($t, $t) = (std::hint::black_box(0.999_999), std::hint::black_box(1e-7));
                let mut acc = [[seed; $lanes]; CHAINS];
                let t = cpu_seconds();
                for _ in 0..ITERS / $lanes {
                    for c in acc.iter_mut() {
                        for x in c.iter_mut() {
                            *x = x.mul_add(a, b);
                        }
                    }
                }
                let s = cpu_seconds() - t;
                std::hint::black_box(acc);
                best = best.max(2.0 * (CHAINS * (ITERS / $lanes) * $lanes) as f64 / s);
            }
            best / 1e9
        }
    };
}
peak!(f64_4, f64, 4);
peak!(f32_8, f32, 8);

fn main() {
    println!("f64 vector (4 lanes): {:.1} Gflop/s", f64_4());
    println!("f32 vector (8 lanes): {:.1} Gflop/s", f32_8());
}
