//! `flow env` end to end.
