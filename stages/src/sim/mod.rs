//! Simulators (Sepsis, TutorBot, chain), exact true values and data import/export.
//! Not implemented yet.
