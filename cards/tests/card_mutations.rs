//! Byte mutations of a valid KINN `card.json` — the card a runtime reads before it trusts a
//! model — are read back as a card (which the solver then accepts or refuses) or refused with
//! one line naming the file, never a panic.
//!
//! Cases per run: `PROPTEST_CASES` when set, else 2 000. The long run:
//! `PROPTEST_CASES=1000000 cargo test --release -p unbolt-cards --test card_mutations`.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;

use proptest::prelude::*;
use unbolt_cards::Card;
use unbolt_cards::kinn::{KinnCard, KinnSolver, PackScene, Scenario};

/// One byte-level edit of a file.
#[derive(Debug, Clone)]
enum Mutation {
    Flip { at: usize, bit: u8 },
    Truncate { at: usize },
    Insert { at: usize, byte: u8 },
    Delete { at: usize, len: usize },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Mutation::Flip { at, bit }),
        any::<usize>().prop_map(|at| Mutation::Truncate { at }),
        // Mostly bytes that mean something to JSON.
        (
            any::<usize>(),
            prop_oneof![
                Just(b'"'),
                Just(b'9'),
                Just(b'-'),
                Just(b','),
                Just(b'}'),
                Just(b']'),
                Just(b'e'),
                any::<u8>()
            ]
        )
            .prop_map(|(at, byte)| Mutation::Insert { at, byte }),
        (any::<usize>(), 1usize..16).prop_map(|(at, len)| Mutation::Delete { at, len }),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let n = bytes.len();
    match *m {
        Mutation::Flip { at, bit } if n > 0 => bytes[at % n] ^= 1 << bit,
        Mutation::Truncate { at } => bytes.truncate(at % (n + 1)),
        Mutation::Insert { at, byte } => bytes.insert(at % (n + 1), byte),
        Mutation::Delete { at, len } if n > 0 => {
            let start = at % n;
            bytes.drain(start..(start + len).min(n));
        }
        _ => {}
    }
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000)
}

/// A published-looking card of the MAU whole-body scenario, as JSON bytes.
fn valid_card() -> Vec<u8> {
    let scene = PackScene::default();
    let robot = scene.robot();
    let mut card = Card::new(
        "kinn-mau-wbc",
        common::card(Scenario::MauWbc, &scene, &robot),
        serde_json::json!({ "seed": 1 }),
        serde_json::json!({ "success_coarse": 0.9 }),
        None,
    );
    card.header.version = "v1".to_string();
    card.header.weights_sha256 = "0".repeat(64);
    card.to_json().unwrap().into_bytes()
}

#[test]
fn the_unmutated_card_reads_and_solves() {
    let path = Path::new("models/kinn-mau-wbc/v1/card.json");
    let card = Card::<KinnCard>::parse(path, &valid_card()).unwrap();
    let solver = KinnSolver::from_card(&card.body, path).unwrap();
    let (inputs, _) = solver.inputs(&[unbolt_kinematics::Pose::identity()]);
    assert_eq!(inputs.len(), solver.spec().inputs);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn card_mutations_never_panic(edits in proptest::collection::vec(mutation(), 1..5)) {
        let mut bytes = valid_card();
        for e in &edits {
            apply(&mut bytes, e);
        }
        let path = Path::new("models/kinn-mau-wbc/v1/card.json");
        let refusal = match Card::<KinnCard>::parse(path, &bytes) {
            Ok(card) => match KinnSolver::from_card(&card.body, path) {
                Ok(solver) => {
                    // What the solver accepted can encode a target.
                    let (inputs, _) = solver.inputs(&[unbolt_kinematics::Pose::identity()]);
                    prop_assert_eq!(inputs.len(), solver.spec().inputs);
                    None
                }
                Err(e) => Some(e.to_string()),
            },
            Err(e) => Some(e.to_string()),
        };
        if let Some(msg) = refusal {
            prop_assert!(msg.starts_with("models/kinn-mau-wbc/v1/card.json: "), "{}", msg);
            prop_assert_eq!(msg.lines().count(), 1, "{}", msg);
        }
    }
}
