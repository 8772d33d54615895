//! One module per subcommand: each parses its arguments, calls into a library crate and prints
//! or writes what it returns.

pub mod bench;
pub mod check;
pub mod eval;
pub mod fk;
pub mod r#gen;
pub mod ik;
pub mod kinn;
pub mod models;
pub mod nightly;
pub mod plan;
pub mod pose_csv;
pub mod predict;
pub mod relabel;
pub mod report;
pub mod retrain;
pub mod run;
pub mod train;
