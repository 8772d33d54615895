//! `unbolt bench runtime`: the wall time of whole two-robot episodes (rendering, every
//! network's inference, planning, checks and MCAP logging) and the MCAP writer's throughput,
//! against the runtime's goals (≤ 10 s per 24-screw episode, ≥ 100 MB/s).

use serde::Serialize;

/// Goal: wall seconds per 24-screw two-robot episode.
pub const EPISODE_GOAL_S: f64 = 10.0;
/// Goal: MCAP writing, MB/s.
pub const MCAP_GOAL_MB_S: f64 = 100.0;

/// What `unbolt bench runtime` measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RuntimeBench {
    /// The command that measured it.
    pub command: String,
    /// Build profile of the binary.
    pub profile: String,
    /// CPU model.
    pub cpu: String,
    /// Screws per pack.
    pub screws: usize,
    /// Readings (`networks` or `paper_precision`).
    pub readings: String,
    /// Wall seconds of each episode (planning, simulating, inference, logging).
    pub episode_s: Vec<f64>,
    /// Primitives of each episode.
    pub primitives: Vec<usize>,
    /// Frames rendered and read, force explorations simulated and read, configurations sent.
    pub frames: u64,
    /// Force explorations.
    pub explorations: u64,
    /// Configurations sent.
    pub configurations: u64,
    /// Whether each episode reached its goal.
    pub success: Vec<bool>,
    /// Bytes of the episode logs.
    pub log_bytes: u64,
    /// Messages in them.
    pub messages: u64,
    /// Of those, messages encoded from the runtime's typed messages (the rest from JSON
    /// values, as the runtime builds them).
    pub typed_messages: u64,
    /// zstd level of the chunks.
    pub zstd_level: u32,
    /// Target uncompressed chunk size, bytes.
    pub chunk_bytes: u64,
    /// Seconds of each pass encoding every log again through the logger, in memory.
    pub encode_s: Vec<f64>,
    /// Seconds of each pass encoding and durably writing every log (temporary file, fsync,
    /// rename, directory fsync).
    pub write_s: Vec<f64>,
}

impl RuntimeBench {
    /// Median of a sample.
    fn median(v: &[f64]) -> f64 {
        unbolt_store::quantile(v, 0.5)
    }

    /// Median episode wall time, seconds.
    pub fn median_episode_s(&self) -> f64 {
        Self::median(&self.episode_s)
    }

    /// Median wall time per primitive, milliseconds.
    pub fn median_primitive_ms(&self) -> f64 {
        let per: Vec<f64> = self
            .episode_s
            .iter()
            .zip(&self.primitives)
            .map(|(s, &p)| 1e3 * s / p.max(1) as f64)
            .collect();
        Self::median(&per)
    }

    /// Median MCAP encoding throughput (in memory), MB/s: the goal's measure.
    pub fn mcap_mb_s(&self) -> f64 {
        self.log_bytes as f64 / 1e6 / Self::median(&self.encode_s)
    }

    /// Median throughput of encoding and the durable write, MB/s.
    pub fn durable_mb_s(&self) -> f64 {
        self.log_bytes as f64 / 1e6 / Self::median(&self.write_s)
    }
}

/// The report's Markdown.
pub fn runtime_bench_markdown(b: &RuntimeBench) -> String {
    let verdict = |met: bool| if met { "met" } else { "**not met**" };
    let episode = b.median_episode_s();
    let mcap = b.mcap_mb_s();
    let spread = |v: &[f64]| {
        let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        format!("{lo:.2}–{hi:.2}")
    };
    format!(
        "# Runtime throughput\n\n\
         Measured by `{}` ({} build, {}): {} episodes of a {}-screw two-robot pack (the \
         `rusted` family: the SAU cuts, the MAU removes; disturbances on; {} readings), each \
         whole: planning, rendering every frame, simulating every force exploration, every \
         network's inference, every configuration solved and verified, every message logged to \
         MCAP. Then every log encoded again through the logger ({} passes over {} messages, \
         {} of them typed as the runtime writes them, the rest JSON values; {:.2} MB, {:.2} MB \
         per episode): JSON encoding, zstd chunks (level {}, {} KiB), indexes and summary in \
         memory, and again with each file's durable write (temporary file, fsync, rename, \
         directory fsync).\n\n\
         | measure | ours | goal | |\n|---|---:|---:|---|\n\
         | episode wall time, median (range) | {:.2} s ({} s) | ≤ {:.0} s | {} |\n\
         | per primitive, median | {:.1} ms | | |\n\
         | MCAP writing (encoding) | {:.1} MB/s | ≥ {:.0} MB/s | {} |\n\
         | MCAP writing with the durable write | {:.1} MB/s | | |\n\n\
         Per episode: {:.1} primitives on average; over all: {} frames, {} force explorations, \
         {} configurations sent; goal reached in {} of {} episodes.\n",
        b.command,
        b.profile,
        b.cpu,
        b.episode_s.len(),
        b.screws,
        b.readings,
        b.write_s.len(),
        b.messages,
        b.typed_messages,
        b.log_bytes as f64 / 1e6,
        b.log_bytes as f64 / 1e6 / b.episode_s.len().max(1) as f64,
        b.zstd_level,
        b.chunk_bytes >> 10,
        episode,
        spread(&b.episode_s),
        EPISODE_GOAL_S,
        verdict(episode <= EPISODE_GOAL_S),
        b.median_primitive_ms(),
        mcap,
        MCAP_GOAL_MB_S,
        verdict(mcap >= MCAP_GOAL_MB_S),
        b.durable_mb_s(),
        b.primitives.iter().sum::<usize>() as f64 / b.primitives.len().max(1) as f64,
        b.frames,
        b.explorations,
        b.configurations,
        b.success.iter().filter(|s| **s).count(),
        b.success.len(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_report_states_each_goal_with_its_verdict() {
        let b = RuntimeBench {
            command: "unbolt bench runtime".into(),
            profile: "release".into(),
            cpu: "cpu".into(),
            screws: 24,
            readings: "networks".into(),
            episode_s: vec![4.0, 12.0, 6.0],
            primitives: vec![100, 100, 100],
            frames: 10,
            explorations: 5,
            configurations: 300,
            success: vec![true, false, true],
            log_bytes: 50_000_000,
            messages: 1000,
            typed_messages: 700,
            zstd_level: 1,
            chunk_bytes: 1 << 20,
            encode_s: vec![0.25, 0.5, 1.0],
            write_s: vec![1.0, 2.0, 4.0],
        };
        let md = runtime_bench_markdown(&b);
        assert!(
            md.contains("| 6.00 s (4.00–12.00 s) | ≤ 10 s | met |"),
            "{md}"
        );
        assert!(md.contains("| 100.0 MB/s | ≥ 100 MB/s | met |"), "{md}");
        assert!(md.contains("durable write | 25.0 MB/s |"), "{md}");
        assert!(md.contains("| 60.0 ms |"), "{md}");
        assert!(md.contains("2 of 3 episodes"), "{md}");
        assert!(md.contains("700 of them typed"), "{md}");
        assert!(md.contains("16.67 MB per episode"), "{md}");
        assert!(md.contains("(level 1, 1024 KiB)"), "{md}");
    }
}
