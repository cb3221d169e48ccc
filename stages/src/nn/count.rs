//! Floating-point operations and bytes of the network kernels, counted per thread.
//!
//! Issue 25 asks for the achieved rate of each training kernel against the core's peak;
//! that needs the work a training does, not its wall time. [`Mlp::forward`],
//! [`Mlp::backward`] and [`Adam::step`] add what they compute here: one multiply-add is 2
//! floating-point operations, a bias add, activation or Adam update counts what its
//! formula does, and bytes are the compulsory traffic of the operands (each read and
//! written once, 8 bytes a value). The cost is one thread-local add per layer call, well
//! below a microsecond against the kernels' tens of microseconds. `bench/kernels.rs` reads
//! the counts with [`take`] around one training.
//!
//! [`Mlp::forward`]: super::Mlp::forward
//! [`Mlp::backward`]: super::Mlp::backward
//! [`Adam::step`]: super::Adam::step

use std::cell::Cell;

/// Work counted since the last [`take`] on this thread.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Floating-point operations (a fused multiply-add is two).
    pub flops: u64,
    /// Bytes of operands read and written, each once.
    pub bytes: u64,
    /// Calls of the counted kernels (layer passes and optimiser steps).
    pub calls: u64,
}

thread_local! {
    static COUNTS: Cell<Counts> = const { Cell::new(Counts { flops: 0, bytes: 0, calls: 0 }) };
}

/// Adds one kernel call's work.
#[inline]
pub(crate) fn add(flops: usize, bytes: usize) {
    COUNTS.with(|c| {
        let mut v = c.get();
        v.flops += flops as u64;
        v.bytes += bytes as u64;
        v.calls += 1;
        c.set(v);
    });
}

/// The work counted on this thread since the last call, and a fresh start.
pub fn take() -> Counts {
    COUNTS.with(|c| c.replace(Counts::default()))
}
