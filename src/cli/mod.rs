//! One module per area; each parses its arguments and calls into its library crate.

pub mod bench;
pub mod eval;
pub mod kinematics;
pub mod progress;
pub mod train;
