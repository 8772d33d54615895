//! One module per area; each parses its arguments and calls into its library crate.

pub mod kinematics;
pub mod progress;
