//! Simulators (Sepsis, TutorBot, chain), exact true values and data generation.

pub mod sepsis;
pub mod tutorbot;
