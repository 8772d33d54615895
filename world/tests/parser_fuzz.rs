//! Seeded mutation fuzzing of the PDDL readers: the shipped domain and a generated problem,
//! damaged by character flips, deletions, duplicated spans and inserted tokens. Every case
//! must parse or give an error naming the file, never panic. `UNBOLT_FUZZ_CASES` sets the cases
//! per reader (default and CI: 10 000; a long run: 1 000 000).

#![allow(clippy::unwrap_used)]

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use unbolt_world::{DISASSEMBLY_DOMAIN, Domain, PackSpec, Problem};

fn cases() -> usize {
    std::env::var("UNBOLT_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000)
}

/// Tokens a damaged PDDL file plausibly contains.
const TOKENS: [&str; 12] = [
    "(",
    ")",
    "?s",
    "-",
    ":action",
    ":parameters",
    "(and",
    "(not",
    "screw",
    ":init",
    "\"",
    ";",
];

fn mutate(text: &str, rng: &mut StdRng) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    for _ in 0..rng.random_range(1..4) {
        if chars.is_empty() {
            break;
        }
        let at = rng.random_range(0..chars.len());
        match rng.random_range(0..5) {
            0 => {
                chars.remove(at);
            }
            1 => chars[at] = char::from(rng.random_range(0x20u8..0x7f)),
            2 => {
                let end = (at + rng.random_range(1..80)).min(chars.len());
                let span: Vec<char> = chars[at..end].to_vec();
                chars.splice(at..at, span);
            }
            3 => {
                let end = (at + rng.random_range(1..200)).min(chars.len());
                chars.drain(at..end);
            }
            _ => {
                let token = TOKENS[rng.random_range(0..TOKENS.len())];
                chars.splice(at..at, token.chars());
            }
        }
    }
    chars.into_iter().collect()
}

#[test]
fn the_domain_reader_survives_mutated_domains() {
    let mut rng = StdRng::seed_from_u64(0xd0_3a1e);
    let (mut ok, mut refused) = (0, 0);
    for case in 0..cases() {
        let text = mutate(DISASSEMBLY_DOMAIN, &mut rng);
        match std::panic::catch_unwind(|| Domain::parse(&text, "mutated.pddl")) {
            Ok(Ok(_)) => ok += 1,
            Ok(Err(e)) => {
                assert!(e.to_string().contains("mutated.pddl"), "case {case}: {e}");
                refused += 1;
            }
            Err(_) => panic!("case {case}: the domain reader panicked on:\n{text}"),
        }
    }
    assert!(refused > 0 && ok + refused == cases());
}

#[test]
fn the_problem_reader_survives_mutated_problems() {
    let domain = Domain::parse(DISASSEMBLY_DOMAIN, "disassembly.pddl").unwrap();
    let spec = PackSpec {
        screws: 4,
        rusted: 1,
        obstacles: 1,
        mismatched: 1,
        seed: 3,
        ..PackSpec::default()
    };
    let original = spec.to_pddl(&domain).unwrap();
    let mut rng = StdRng::seed_from_u64(0x9b_0b1e);
    let (mut ok, mut refused) = (0, 0);
    for case in 0..cases() {
        let text = mutate(&original, &mut rng);
        match std::panic::catch_unwind(|| Problem::parse(&text, "mutated.pddl", &domain)) {
            Ok(Ok(_)) => ok += 1,
            Ok(Err(e)) => {
                assert!(e.to_string().contains("mutated.pddl"), "case {case}: {e}");
                refused += 1;
            }
            Err(_) => panic!("case {case}: the problem reader panicked on:\n{text}"),
        }
    }
    assert!(refused > 0 && ok + refused == cases());
}
