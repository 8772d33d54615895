//! One module per area; each parses its arguments and calls into its library crate.

pub mod bench;
pub mod eval;
pub mod r#gen;
pub mod kinematics;
pub mod kinn;
pub mod predicates;
pub mod progress;
pub mod train;
pub mod world;
