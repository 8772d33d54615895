//! The runtime side of unbolt: the exported networks rebuilt in candle from a model directory
//! alone (`card.json` + `model.safetensors`, the weights' SHA-256 checked against the card),
//! with no burn and no training code. [`KinnNet`] answers target poses with verified
//! configurations through the card's solve pipeline; [`VisionNet`] and [`ForceNet`] turn
//! normalised images and wrench series into the heads the predicate table reads.
//!
//! [`episode`] runs monitored disassembly episodes against a simulated cell and logs each to
//! MCAP.
//!
//! The burn-vs-candle parity tests (the binary's `tests/it/`) compare these with the burn
//! models the trainers produced.

pub mod episode;
mod error;
mod force;
mod kinn;
mod lstm;
mod perception;
mod vision;
mod weights;

pub use error::{Error, Result};
pub use force::ForceNet;
pub use kinn::KinnNet;
pub use perception::{ForceReading, ModelRef, Perception, PoseEstimate, VisionReading};
pub use vision::VisionNet;

/// The thread count candle's CPU kernels use (its own choice: `RAYON_NUM_THREADS` when set,
/// else the CPUs this process may run on).
///
/// candle asks for it on every CPU matrix product and, without `RAYON_NUM_THREADS`, finds it
/// by reading the process's CPU mask and `/proc/cpuinfo` each time; a program that sets the
/// variable to this value once, before it starts any thread, keeps candle's choice and drops
/// those reads (the `unbolt` binary does).
pub fn inference_threads() -> usize {
    candle_core::utils::get_num_threads()
}
