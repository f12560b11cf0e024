//! Reference environments: small, fully documented, exact `reset_to`. Used by tests, the
//! conformance suite's fixtures and the book's tutorials.

mod predator_prey;

pub use predator_prey::{PredatorPrey, PredatorPreyConfig, PredatorPreyEncoder, N_ACTIONS};
