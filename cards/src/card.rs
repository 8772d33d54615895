//! The one card every exported model carries (`card.json` beside `model.safetensors`): a
//! header common to every family — format, family and version, the producer (crate version +
//! git commit), the weights' SHA-256, the dataset it was trained on, the resolved config, its
//! metrics — and a body specific to the family (KINN, vision, force) with everything another
//! runtime needs to rebuild and use the network.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use unbolt_store::{ModelStore, Producer, printable, sha256_hex, write_atomic};

use crate::error::{Error, Result};

/// `header.format` of every card.
pub const CARD_FORMAT: &str = "unbolt-card";
/// Card schema version.
pub const CARD_VERSION: u32 = 2;
/// File name of the weights in a model directory.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// File name of the card in a model directory.
pub const CARD_FILE: &str = "card.json";

/// The model families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// A KINN encoder (pose → configuration or base pose).
    Kinn,
    /// The vision network (RGB image → screw pose and predicates).
    Vision,
    /// The force network (wrench trace → misalignment and predicates).
    Force,
}

impl ModelKind {
    /// Name in cards and reports.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Kinn => "kinn",
            ModelKind::Vision => "vision",
            ModelKind::Force => "force",
        }
    }
}

/// The dataset a model was trained on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetRef {
    /// Dataset directory.
    pub dir: String,
    /// SHA-256 of its manifest.
    pub manifest_sha256: String,
    /// Training samples used.
    pub train: usize,
    /// Validation samples used.
    pub val: usize,
    /// Test samples used.
    pub test: usize,
}

/// What every card says, whatever the family.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CardHeader {
    /// Always [`CARD_FORMAT`].
    pub format: String,
    /// Always [`CARD_VERSION`].
    pub card_version: u32,
    /// The family's kind of network.
    pub kind: ModelKind,
    /// Model family in the store (`kinn-sau-wbc`, `vision`).
    pub family: String,
    /// Version within the family (`v3`), filled in when published.
    pub version: String,
    /// The code that trained and exported it.
    pub producer: Producer,
    /// SHA-256 of `model.safetensors`, filled in when published.
    pub weights_sha256: String,
    /// The dataset it was trained on (`None` where training data is generated on the fly).
    pub dataset: Option<DatasetRef>,
    /// The resolved training config.
    pub config: serde_json::Value,
    /// Training and evaluation figures.
    pub metrics: serde_json::Value,
    /// The model it was trained from, for incremental training.
    pub init_from: Option<String>,
}

/// A family's card body.
pub trait CardBody: Serialize + DeserializeOwned + Clone {
    /// The family it describes.
    const KIND: ModelKind;
}

/// `card.json`: the common header and the family's body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Card<B> {
    /// What every card says.
    pub header: CardHeader,
    /// What this family's runtime needs.
    pub body: B,
}

impl<B: CardBody> Card<B> {
    /// A card for a model not yet published (version and weights hash empty), made by
    /// [`Producer::current`].
    pub fn new(
        family: impl Into<String>,
        body: B,
        config: serde_json::Value,
        metrics: serde_json::Value,
        dataset: Option<DatasetRef>,
    ) -> Self {
        Self {
            header: CardHeader {
                format: CARD_FORMAT.to_string(),
                card_version: CARD_VERSION,
                kind: B::KIND,
                family: family.into(),
                version: String::new(),
                producer: Producer::current(),
                weights_sha256: String::new(),
                dataset,
                config,
                metrics,
                init_from: None,
            },
            body,
        }
    }

    /// Reads the card of a model directory, checking its format and family.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(CARD_FILE);
        let bytes = std::fs::read(&path).map_err(Error::io(&path))?;
        Self::parse(&path, &bytes)
    }

    /// Parses the bytes of a `card.json` (`path` names it in errors), checking its format and
    /// family as [`Card::read`] does.
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Self> {
        parse_card(path, card_text(path, bytes)?)
    }

    /// Reads the card and the weights of a model directory, checking the weights against the
    /// card's SHA-256.
    pub fn read_with_weights(dir: &Path) -> Result<(Self, Vec<u8>)> {
        let card = Self::read(dir)?;
        let path = dir.join(WEIGHTS_FILE);
        let bytes = std::fs::read(&path).map_err(Error::io(&path))?;
        let found = sha256_hex(&bytes);
        if found != card.header.weights_sha256 {
            return Err(Error::Weights {
                path,
                reason: format!(
                    "SHA-256 {found} differs from the card's {}: the weights were changed or \
                     truncated",
                    card.header.weights_sha256
                ),
            });
        }
        Ok((card, bytes))
    }

    /// The card as pretty JSON.
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|e| Error::Card {
            path: PathBuf::from(CARD_FILE),
            reason: format!("serialising: {e}"),
        })
    }

    /// Writes a new version of the card's family into `store`: weights, then the card with
    /// version and weights hash filled in, committed together under the next version name.
    /// Returns the version directory and the card as written.
    pub fn publish(mut self, store: &ModelStore, weights: &[u8]) -> Result<(PathBuf, Self)> {
        let staging = store.begin(&self.header.family)?;
        self.header.version = staging.version().to_string();
        self.header.weights_sha256 = sha256_hex(weights);
        write_atomic(&staging.dir().join(WEIGHTS_FILE), weights)?;
        write_atomic(&staging.dir().join(CARD_FILE), self.to_json()?.as_bytes())?;
        let dir = staging.commit()?;
        tracing::info!(model = %dir.display(), "published");
        Ok((dir, self))
    }
}

/// Reads only the header of a model directory's card, whatever its family.
pub fn read_header(dir: &Path) -> Result<CardHeader> {
    let path = dir.join(CARD_FILE);
    let bytes = std::fs::read(&path).map_err(Error::io(&path))?;
    let text = card_text(&path, &bytes)?;
    check_format(&path, text)?;
    /// The header of a card of any family (the body is skipped, not checked).
    #[derive(Deserialize)]
    struct HeaderOnly {
        header: CardHeader,
        #[serde(rename = "body")]
        _body: serde::de::IgnoredAny,
    }
    // Parsed from the text (not from the checked value) so that an error says where: serde
    // names the line and column of the text, never of a value tree.
    serde_json::from_str::<HeaderOnly>(text)
        .map(|card| card.header)
        .map_err(|e| Error::Card {
            path,
            reason: printable(&e.to_string()),
        })
}

/// The card's bytes as text; bytes that are not UTF-8 are an error naming their offset.
fn card_text<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str> {
    std::str::from_utf8(bytes).map_err(|e| Error::Card {
        path: path.to_path_buf(),
        reason: format!("not UTF-8 at byte {}", e.valid_up_to()),
    })
}

fn parse_card<B: CardBody>(path: &Path, text: &str) -> Result<Card<B>> {
    let value = check_format(path, text)?;
    // A missing or malformed `kind` is left to the parser below, which says where.
    if let Some(kind) = value["header"]["kind"].as_str()
        && kind != B::KIND.name()
    {
        return Err(Error::Card {
            path: path.to_path_buf(),
            reason: format!(
                "a {} model, expected a {} model",
                printable(kind),
                B::KIND.name()
            ),
        });
    }
    serde_json::from_str(text).map_err(|e| Error::Card {
        path: path.to_path_buf(),
        reason: printable(&e.to_string()),
    })
}

/// Parses the JSON and checks the format tag; older formats are named in the error.
fn check_format(path: &Path, text: &str) -> Result<serde_json::Value> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| Error::Card {
        path: path.to_path_buf(),
        reason: format!("not JSON: {}", printable(&e.to_string())),
    })?;
    let expected = format!("{CARD_FORMAT} v{CARD_VERSION}");
    let header = &value["header"];
    let found = match (header["format"].as_str(), header["card_version"].as_u64()) {
        (Some(CARD_FORMAT), Some(v)) if v == u64::from(CARD_VERSION) => return Ok(value),
        (Some(f), Some(v)) => format!("{f} v{v}"),
        // Cards of version 1 had no header: a KINN card's `format` was
        // `unbolt-kinn-card/1`, a predicate card's `unbolt-model-card` with `card_version`.
        _ => match (value["format"].as_str(), value["card_version"].as_u64()) {
            (Some(f), Some(v)) => format!("{f} v{v}"),
            (Some(f), None) => f.to_string(),
            _ => "unknown (no format field)".to_string(),
        },
    };
    Err(Error::CardFormat {
        path: path.to_path_buf(),
        // Quoted from the file: a damaged format string may hold a control character.
        found: printable(&found),
        expected,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Body {
        width: usize,
    }

    impl CardBody for Body {
        const KIND: ModelKind = ModelKind::Force;
    }

    #[test]
    fn published_cards_read_back_and_check_their_weights() {
        let tmp = tempfile::tempdir().unwrap();
        let store = ModelStore::new(tmp.path());
        let card = Card::new(
            "force",
            Body { width: 8 },
            serde_json::json!({"seed": 1}),
            serde_json::json!({}),
            None,
        );
        let (dir, written) = card.publish(&store, b"weights").unwrap();
        assert_eq!(written.header.version, "v1");
        let (read, bytes) = Card::<Body>::read_with_weights(&dir).unwrap();
        assert_eq!(read, written);
        assert_eq!(bytes, b"weights");
        assert_eq!(read_header(&dir).unwrap().kind, ModelKind::Force);
        std::fs::write(dir.join(WEIGHTS_FILE), b"changed").unwrap();
        let err = Card::<Body>::read_with_weights(&dir)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("model.safetensors") && err.contains("SHA-256"),
            "{err}"
        );
    }

    #[test]
    fn older_and_foreign_cards_are_named_by_format() {
        let tmp = tempfile::tempdir().unwrap();
        for (text, found) in [
            (r#"{"format": "unbolt-kinn-card/1"}"#, "unbolt-kinn-card/1"),
            (
                r#"{"format": "unbolt-model-card", "card_version": 1}"#,
                "unbolt-model-card v1",
            ),
            ("{}", "unknown"),
            // Found by `card_mutations_never_panic`: a damaged format string with an escaped
            // line break made a two-line error.
            (
                r#"{"header": {"format": "unbolt-\ncard", "card_version": 2}}"#,
                "unbolt-\\ncard v2",
            ),
        ] {
            std::fs::write(tmp.path().join(CARD_FILE), text).unwrap();
            let err = Card::<Body>::read(tmp.path()).unwrap_err();
            assert!(matches!(err, Error::CardFormat { .. }), "{err}");
            assert!(err.to_string().contains(found), "{err}");
            assert!(err.to_string().contains("card.json"), "{err}");
            assert_eq!(err.to_string().lines().count(), 1, "{err}");
        }
        std::fs::write(tmp.path().join(CARD_FILE), "{not json").unwrap();
        assert!(Card::<Body>::read(tmp.path()).is_err());
    }

    /// A valid card's JSON with `edit` applied to its value.
    fn edited_card(edit: impl FnOnce(&mut serde_json::Value)) -> String {
        let card = Card::new(
            "force",
            Body { width: 8 },
            serde_json::json!({}),
            serde_json::json!({}),
            None,
        );
        let mut value: serde_json::Value = serde_json::from_str(&card.to_json().unwrap()).unwrap();
        edit(&mut value);
        serde_json::to_string_pretty(&value).unwrap()
    }

    #[test]
    fn a_bad_field_is_named_with_its_line_and_column() {
        let tmp = tempfile::tempdir().unwrap();
        type Edit = Box<dyn FnOnce(&mut serde_json::Value)>;
        let cases: [(&str, Edit, &str); 5] = [
            // An escaped line break in a key: serde quotes it, the error stays one line.
            (
                "unknown key with a control character",
                Box::new(|v| v["body"]["wid\nth"] = serde_json::json!(8)),
                "unknown field `wid\\nth`",
            ),
            (
                "wrong type",
                Box::new(|v| v["body"]["width"] = serde_json::json!("eight")),
                "invalid type",
            ),
            (
                "unknown key",
                Box::new(|v| v["body"]["widht"] = serde_json::json!(8)),
                "unknown field `widht`",
            ),
            (
                "unknown header key",
                Box::new(|v| v["header"]["familly"] = serde_json::json!("x")),
                "unknown field `familly`",
            ),
            (
                "missing kind",
                Box::new(|v| {
                    v["header"].as_object_mut().unwrap().remove("kind");
                }),
                "missing field `kind`",
            ),
        ];
        for (what, edit, expect) in cases {
            std::fs::write(tmp.path().join(CARD_FILE), edited_card(edit)).unwrap();
            let err = Card::<Body>::read(tmp.path()).unwrap_err().to_string();
            assert!(
                err.contains("card.json") && err.contains(expect) && err.contains(" line "),
                "{what}: {err}"
            );
            assert_eq!(err.lines().count(), 1, "{what}: {err}");
        }
        let header_typo = edited_card(|v| v["header"]["version"] = serde_json::json!(3));
        std::fs::write(tmp.path().join(CARD_FILE), header_typo).unwrap();
        let err = read_header(tmp.path()).unwrap_err().to_string();
        assert!(
            err.contains("card.json") && err.contains("invalid type") && err.contains(" column "),
            "{err}"
        );
    }
}
