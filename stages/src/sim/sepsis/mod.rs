//! The Sepsis simulator of Oberst & Sontag (2019) with diabetes, as the SSR paper used it:
//! states and encodings ([`State`]), the rule dynamics and their exact sparse model
//! ([`SepsisModel`]), the optimal and behaviour policies, exact values and seeded data.

mod dynamics;
mod generate;
mod model;
mod planning;
mod state;
mod sums;
mod table;
mod value;

pub use generate::{generate, sample_initial};
pub use model::SepsisModel;
pub use planning::{
    EPSILON, GAMMA, full_state_behavior, no_treatment, optimal_actions, policy_iteration,
    pomdp_behavior,
};
pub use state::{
    Action, HORIZON, N_ACTIONS, N_FULL, N_OBS, P_DIABETIC, State, initial_distribution,
};
pub use table::full_state_table;
pub use value::{exact_outcomes, exact_value, exact_value_table, rollout_value};

/// Applies `action` (index `4 * abx + 2 * vent + vaso`) to `state` with the rule
/// simulator, drawing every random event from `rng`.
pub fn step<R: rand::Rng>(state: &State, action: usize, rng: &mut R) -> State {
    dynamics::step(
        state,
        Action::from_index(action),
        &mut dynamics::RngDraw(rng),
    )
}

#[cfg(test)]
mod tests;
