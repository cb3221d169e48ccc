//! Writing to the terminal's stderr, which every part of the binary shares.

use std::io::Write;

/// Writes to stderr, ignoring failure: a closed stderr (`flow run 2>&1 | head`) must not
/// turn a message into a panic, and there is nowhere left to report it.
pub fn emit_err(text: &str) {
    let mut err = std::io::stderr().lock();
    let _ = err.write_all(text.as_bytes()).and_then(|_| err.flush());
}
