//! Episodes of the contingency scenario, logged to MCAP and read back: what the logs hold,
//! that they are deterministic, and that damage is reported with the file and the place.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use unbolt_runtime::Error;
use unbolt_runtime::episode::{
    ContingencyRun, EpisodeOutcome, METADATA_NAME, SIM_EPOCH_NS, WORLD_TOPICS, read_episode,
    run_contingency,
};

fn settings(episodes: usize, seed: u64) -> ContingencyRun {
    ContingencyRun {
        episodes,
        seed,
        screws: (1, 3),
        ..ContingencyRun::default()
    }
}

fn outcome(dir: &Path, i: usize) -> EpisodeOutcome {
    let text = std::fs::read_to_string(dir.join(format!("episode-{i:04}.json"))).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn every_episode_log_holds_its_symbols_commands_decisions_rule_checks_and_outcome() {
    let dir = tempfile::tempdir().unwrap();
    let summary = run_contingency(&settings(3, 4), dir.path(), &mut |_, _| {}).unwrap();
    assert_eq!(summary.episodes.len(), 3);
    for (i, e) in summary.episodes.iter().enumerate() {
        assert_eq!(&outcome(dir.path(), i), e);
        let record = read_episode(&dir.path().join(&e.log)).unwrap();
        assert_eq!(record.messages.len() as u64, e.messages);
        assert_eq!(record.metadata["seed"], e.seed.to_string());
        assert_eq!(record.metadata["scenario"], "contingency");
        assert!(record.metadata.contains_key("producer"), "{METADATA_NAME}");
        for topic in WORLD_TOPICS {
            assert!(
                record.topic(topic.name).next().is_some(),
                "episode {i}: nothing on {}",
                topic.name
            );
        }
        // The outcome is the last message, and agrees with the episode's JSON.
        let last = record.messages.last().unwrap();
        assert_eq!(last.topic, "/episode/outcome");
        assert_eq!(last.data["success"], e.success);
        assert_eq!(last.data["replans"], e.replans);
        assert_eq!(last.data["dispatched"], e.primitives);
        assert!((last.sim_ns as f64 / 1e9 - e.sim_time_s).abs() < 1e-9);
        // One primitive command per dispatched primitive; the rule checks add up.
        let primitives = record
            .topic("/world/commands")
            .filter(|m| m.data["command"] == "primitive")
            .count();
        assert_eq!(primitives, e.primitives);
        let checks: u64 = record
            .topic("/world/rule_checks")
            .flat_map(|m| m.data["rules"].as_array().unwrap().clone())
            .map(|r| r["checked"].as_u64().unwrap())
            .sum();
        assert_eq!(checks, e.rule_checks);
        // Simulated time moves forward and starts at the epoch.
        assert_eq!(record.messages[0].sim_ns, 0);
        assert!(
            record
                .messages
                .windows(2)
                .all(|w| w[0].sim_ns <= w[1].sim_ns)
        );
        let tf = record.topic("/tf").next().unwrap();
        let stamp = &tf.data["transforms"][0]["timestamp"];
        assert_eq!(
            stamp["sec"].as_u64().unwrap() * 1_000_000_000 + stamp["nsec"].as_u64().unwrap(),
            SIM_EPOCH_NS + tf.sim_ns
        );
    }
    // The run's success rate is the episodes'.
    let reached = summary.episodes.iter().filter(|e| e.success).count();
    assert!((summary.success_pct - 100.0 * reached as f64 / 3.0).abs() < 1e-9);
}

#[test]
fn the_same_settings_and_seed_write_the_same_logs_and_another_seed_does_not() {
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    run_contingency(&settings(2, 9), a.path(), &mut |_, _| {}).unwrap();
    run_contingency(&settings(2, 9), b.path(), &mut |_, _| {}).unwrap();
    run_contingency(&settings(2, 10), c.path(), &mut |_, _| {}).unwrap();
    for i in 0..2 {
        let name = format!("episode-{i:04}.mcap");
        let (x, y, z) = (
            std::fs::read(a.path().join(&name)).unwrap(),
            std::fs::read(b.path().join(&name)).unwrap(),
            std::fs::read(c.path().join(&name)).unwrap(),
        );
        assert!(x == y, "{name} differs between two runs of the same seed");
        assert!(x != z, "{name} is the same for another seed");
    }
}

#[test]
fn a_truncated_or_damaged_log_is_refused_with_the_file_and_the_place() {
    let dir = tempfile::tempdir().unwrap();
    run_contingency(&settings(1, 2), dir.path(), &mut |_, _| {}).unwrap();
    let path = dir.path().join("episode-0000.mcap");
    let bytes = std::fs::read(&path).unwrap();

    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = read_episode(&cut).unwrap_err().to_string();
    assert!(
        err.contains("cut.mcap") && err.contains("truncated"),
        "{err}"
    );

    // A flipped byte inside the first chunk's compressed data.
    let damaged = dir.path().join("damaged.mcap");
    let mut flipped = bytes.clone();
    let at = flipped
        .windows(4)
        .position(|w| w == b"zstd")
        .expect("a zstd chunk")
        + 40;
    flipped[at] ^= 0xff;
    std::fs::write(&damaged, &flipped).unwrap();
    let err = read_episode(&damaged).unwrap_err().to_string();
    assert!(
        err.contains("damaged.mcap") && err.contains("byte"),
        "{err}"
    );
}

#[test]
fn settings_out_of_range_are_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    for (bad, key) in [
        (
            ContingencyRun {
                proposer: "gpt".to_string(),
                ..settings(1, 0)
            },
            "proposer",
        ),
        (
            ContingencyRun {
                screws: (3, 2),
                ..settings(1, 0)
            },
            "screws",
        ),
        (settings(0, 0), "episodes"),
    ] {
        match run_contingency(&bad, &out, &mut |_, _| {}) {
            Err(Error::InvalidSetting { key: k, .. }) => assert_eq!(k, key),
            other => panic!("{key}: {other:?}"),
        }
    }
    assert!(!out.exists());
}

/// Seeded byte mutations of a real log: flips, truncations, insertions and overwritten
/// spans. The reader must return (a record or an error naming the file), never panic.
/// `UNBOLT_FUZZ_CASES` sets the number of cases (default and CI: 10 000; a long run:
/// 1 000 000).
#[test]
fn the_reader_survives_mutated_logs() {
    use rand::{RngExt, SeedableRng};
    let cases: usize = std::env::var("UNBOLT_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000);
    let dir = tempfile::tempdir().unwrap();
    run_contingency(&settings(1, 6), dir.path(), &mut |_, _| {}).unwrap();
    let original = std::fs::read(dir.path().join("episode-0000.mcap")).unwrap();
    let path = dir.path().join("mutated.mcap");
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x00f0_22ed);
    let (mut refused, mut read) = (0, 0);
    for case in 0..cases {
        let mut bytes = original.clone();
        for _ in 0..rng.random_range(1..4) {
            let at = rng.random_range(0..bytes.len());
            match rng.random_range(0..4) {
                0 => bytes[at] ^= 1 << rng.random_range(0..8),
                1 => bytes.truncate(at.max(1)),
                2 => {
                    let n = rng.random_range(1..16);
                    let junk: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                    bytes.splice(at..at, junk);
                }
                _ => {
                    let end = (at + rng.random_range(1..64)).min(bytes.len());
                    for b in &mut bytes[at..end] {
                        *b = rng.random();
                    }
                }
            }
        }
        std::fs::write(&path, &bytes).unwrap();
        let outcome = std::panic::catch_unwind(|| read_episode(&path));
        match outcome {
            Ok(Ok(_)) => read += 1,
            Ok(Err(e)) => {
                assert!(e.to_string().contains("mutated.mcap"), "case {case}: {e}");
                refused += 1;
            }
            Err(_) => panic!("case {case}: the reader panicked"),
        }
    }
    assert_eq!(read + refused, cases);
    assert!(refused > cases / 2, "{refused} of {cases} refused");
}
