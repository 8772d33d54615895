//! Byte mutations of a valid KINN `card.json` — the card a runtime reads before it trusts a
//! model — are read back as a card (which the solver then accepts or refuses) or refused with
//! one line naming the file, never a panic.
//!
//! Cases per run: `PROPTEST_CASES` when set, else 10 000. The long run (10⁶ cases):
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
                // Before a letter, an escape: a damaged key may decode to a control character.
                Just(b'\\'),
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
        .unwrap_or(10_000)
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

/// Every JSON path of `value` that is an object, with its keys' path from the root.
fn object_paths(value: &serde_json::Value, at: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match value {
        serde_json::Value::Object(map) => {
            out.push(at.clone());
            for (key, child) in map {
                at.push(key.clone());
                object_paths(child, at, out);
                at.pop();
            }
        }
        serde_json::Value::Array(items) => {
            for (i, child) in items.iter().enumerate() {
                at.push(i.to_string());
                object_paths(child, at, out);
                at.pop();
            }
        }
        _ => {}
    }
}

fn object_at<'a>(
    value: &'a mut serde_json::Value,
    at: &[String],
) -> &'a mut serde_json::Map<String, serde_json::Value> {
    let mut node = value;
    for key in at {
        node = match node {
            serde_json::Value::Array(items) => &mut items[key.parse::<usize>().unwrap()],
            other => &mut other[key.as_str()],
        };
    }
    node.as_object_mut().unwrap()
}

/// A key the card format does not have, added to any object of a card (the architecture, the
/// output head and each of its entries, the robot, …), is refused with an error naming the
/// key; only the free-form training config and metrics take any key. An obstacle's shape is
/// an externally tagged enum (`{"box": {…}}`): a second key there is refused at its line and
/// column, as serde reports it.
#[test]
fn an_unknown_key_anywhere_in_a_card_is_refused_naming_it() {
    let path = Path::new("models/kinn-mau-wbc/v1/card.json");
    let card: serde_json::Value = serde_json::from_slice(&valid_card()).unwrap();
    let mut objects = Vec::new();
    object_paths(&card, &mut Vec::new(), &mut objects);
    let (mut accepted, mut unnamed) = (Vec::new(), Vec::new());
    for at in &objects {
        let mut edited = card.clone();
        object_at(&mut edited, at).insert("zz_unknown".into(), serde_json::json!(1));
        let bytes = serde_json::to_vec_pretty(&edited).unwrap();
        match Card::<KinnCard>::parse(path, &bytes) {
            Ok(_) => accepted.push(at.join(".")),
            Err(e) => {
                let msg = e.to_string();
                assert!(
                    msg.starts_with("models/kinn-mau-wbc/v1/card.json: ") && msg.contains(" line "),
                    "{msg}"
                );
                assert_eq!(msg.lines().count(), 1, "{msg}");
                if !msg.contains("unknown field `zz_unknown`") {
                    unnamed.push(at.join("."));
                }
            }
        }
    }
    assert!(objects.len() > 40, "{} objects", objects.len());
    assert_eq!(accepted, ["header.config", "header.metrics"]);
    assert!(
        !unnamed.is_empty() && unnamed.iter().all(|p| p.ends_with(".shape")),
        "{unnamed:?}"
    );
}
