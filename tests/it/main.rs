//! End-to-end tests of the `unbolt` binary and the burn-vs-candle parity tests of every
//! exported model, in one test binary (heavy crates linked once).

mod bench;
mod common;
mod corrupt;
mod crash;
#[cfg(feature = "delta")]
mod delta;
#[cfg(not(feature = "delta"))]
mod delta_off;
mod demo;
mod determinism;
mod faults;
mod r#gen;
mod kinematics;
mod kinn;
mod kinn_parity;
mod line;
mod nightly;
mod predicates;
mod predicates_parity;
mod relabel;
mod report;
mod run;
mod world;
