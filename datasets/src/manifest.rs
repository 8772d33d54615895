//! The dataset manifest: `data/<dataset>/manifest.json` lists every Parquet file of the
//! dataset with its row count, size and SHA-256. Files are written once; appending writes new
//! files and then a new manifest (atomically), so a reader sees the old dataset or the new one.

use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::distribution::{Distribution, SampleKind, SplitFractions};
use crate::error::{Error, Result};
use unbolt_store::{sha256_hex, write_atomic};

/// File name of the manifest inside a dataset directory.
pub const MANIFEST_FILE: &str = "manifest.json";
/// The `format` field of every manifest.
pub const MANIFEST_FORMAT: &str = "unbolt-dataset";
/// The manifest format version this crate writes; it reads this one and version 1 (which had
/// no generator settings).
pub const MANIFEST_VERSION: u32 = 2;

/// Row counts per split.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitCounts {
    /// Training rows.
    pub train: u64,
    /// Validation rows.
    pub val: u64,
    /// Test rows.
    pub test: u64,
}

impl SplitCounts {
    /// All rows (`u64::MAX` where the counts overflow: a damaged manifest's, which
    /// [`Manifest::read`] refuses).
    pub fn total(&self) -> u64 {
        self.checked_total().unwrap_or(u64::MAX)
    }

    fn checked_total(&self) -> Option<u64> {
        self.train.checked_add(self.val)?.checked_add(self.test)
    }
}

/// How a file's samples were generated, so that any of them can be regenerated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneratorBlock {
    /// The distribution.
    pub distribution: Distribution,
    /// The seed.
    pub seed: u64,
    /// Index of the file's first sample.
    pub first_index: u64,
    /// Number of samples (indices `first_index..first_index + count`).
    pub count: u64,
}

/// Every generator setting that shapes a sample besides its distribution, seed and index
/// (those are per file, in [`GeneratorBlock`]): appending generated samples must repeat them,
/// or one dataset would hold samples of two kinds of generator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneratorSettings {
    /// The simulator and its revision (a change of what it renders or simulates bumps it).
    pub simulator: String,
    /// Image side (px).
    pub image_px: u32,
    /// Whether vision samples carry a depth image.
    pub depth: bool,
    /// The depth unit (m), when they do.
    pub depth_unit_m: Option<f64>,
    /// Steps per force trace.
    pub force_steps: usize,
    /// Split fractions (a sample's split is a function of them).
    pub splits: SplitFractions,
}

impl GeneratorSettings {
    /// The first setting that differs from `other`: its name, this value and the other's.
    pub fn first_difference(&self, other: &Self) -> Option<(&'static str, String, String)> {
        let fields = [
            ("simulator", self.simulator.clone(), other.simulator.clone()),
            (
                "image_px",
                self.image_px.to_string(),
                other.image_px.to_string(),
            ),
            ("depth", self.depth.to_string(), other.depth.to_string()),
            (
                "depth_unit_m",
                format!("{:?}", self.depth_unit_m),
                format!("{:?}", other.depth_unit_m),
            ),
            (
                "force_steps",
                self.force_steps.to_string(),
                other.force_steps.to_string(),
            ),
            ("splits", self.splits.to_string(), other.splits.to_string()),
        ];
        fields.into_iter().find(|(_, a, b)| a != b)
    }
}

/// One Parquet file of a dataset.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestFile {
    /// Path relative to the dataset directory.
    pub path: String,
    /// Vision or force samples.
    pub kind: SampleKind,
    /// Number of rows.
    pub rows: u64,
    /// Size in bytes.
    pub bytes: u64,
    /// SHA-256 of the file's content (hex).
    pub sha256: String,
    /// Where its samples came from (`synthetic:lab`, `relabel`, …).
    pub source: String,
    /// Runs its samples were taken from (empty for synthetic data).
    pub source_runs: Vec<String>,
    /// Rows per split.
    pub splits: SplitCounts,
    /// The generator block, for synthetic files.
    pub generator: Option<GeneratorBlock>,
}

/// A dataset's manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always [`MANIFEST_FORMAT`].
    pub format: String,
    /// Format version ([`MANIFEST_VERSION`]).
    pub format_version: u32,
    /// The dataset's name (its directory name when created).
    pub dataset: String,
    /// Number of times the manifest has been written (every new file rewrites it).
    pub revision: u64,
    /// The files, in the order they were added.
    pub files: Vec<ManifestFile>,
    /// The settings its generated files were made with (`None` before format version 2, and
    /// for datasets that hold no generated files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator_settings: Option<GeneratorSettings>,
}

impl Manifest {
    /// An empty manifest for a new dataset.
    pub fn new(dataset: impl Into<String>) -> Self {
        Self {
            format: MANIFEST_FORMAT.to_string(),
            format_version: MANIFEST_VERSION,
            dataset: dataset.into(),
            revision: 0,
            files: Vec::new(),
            generator_settings: None,
        }
    }

    /// Path of the manifest of the dataset in `dir`.
    pub fn path(dir: &Path) -> PathBuf {
        dir.join(MANIFEST_FILE)
    }

    /// Whether `dir` holds a dataset.
    pub fn exists(dir: &Path) -> bool {
        Self::path(dir).is_file()
    }

    /// Reads and checks the manifest of the dataset in `dir`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = Self::path(dir);
        let bytes = fs::read(&path).map_err(Error::io(&path))?;
        Self::from_bytes(&path, &bytes)
    }

    fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self> {
        let manifest: Manifest = serde_json::from_slice(bytes).map_err(|source| Error::Json {
            path: path.to_path_buf(),
            source,
        })?;
        let corrupt = |reason: String| Error::Corrupt {
            path: path.to_path_buf(),
            reason,
        };
        if manifest.format != MANIFEST_FORMAT {
            return Err(corrupt(format!(
                "format is `{}`, expected `{MANIFEST_FORMAT}`",
                manifest.format
            )));
        }
        if !(1..=MANIFEST_VERSION).contains(&manifest.format_version) {
            return Err(corrupt(format!(
                "format version {} is not supported (this build reads {MANIFEST_VERSION})",
                manifest.format_version
            )));
        }
        let mut seen = std::collections::BTreeSet::new();
        for f in &manifest.files {
            if f.path.contains('/') || f.path.contains('\\') || f.path.starts_with('.') {
                return Err(corrupt(format!(
                    "file path `{}` must be a plain file name inside the dataset directory",
                    f.path
                )));
            }
            if !seen.insert(f.path.as_str()) {
                return Err(corrupt(format!("file `{}` is listed twice", f.path)));
            }
            if f.splits.checked_total() != Some(f.rows) {
                return Err(corrupt(format!(
                    "file `{}`: split counts add up to {}, rows are {}",
                    f.path,
                    f.splits.total(),
                    f.rows
                )));
            }
            if let Some(g) = f.generator
                && g.first_index.checked_add(g.count).is_none()
            {
                return Err(corrupt(format!(
                    "file `{}`: generator indices {} + {} overflow",
                    f.path, g.first_index, g.count
                )));
            }
            if f.sha256.len() != 64 || !f.sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
                return Err(corrupt(format!(
                    "file `{}`: `{}` is not a SHA-256",
                    f.path, f.sha256
                )));
            }
        }
        Ok(manifest)
    }

    /// The manifest's canonical JSON (what is written to disk).
    pub fn to_json(&self) -> Vec<u8> {
        let mut bytes = serde_json::to_vec_pretty(self).unwrap_or_default();
        bytes.push(b'\n');
        bytes
    }

    /// SHA-256 of the manifest's canonical JSON: the dataset's identity in model cards.
    pub fn sha256(&self) -> String {
        sha256_hex(&self.to_json())
    }

    /// Writes `dir/manifest.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        Ok(write_atomic(&Self::path(dir), &self.to_json())?)
    }

    /// Files of one kind, in order.
    pub fn files_of(&self, kind: SampleKind) -> impl Iterator<Item = &ManifestFile> {
        self.files.iter().filter(move |f| f.kind == kind)
    }

    /// Total rows of one kind (saturating: a count a manifest cannot really hold).
    pub fn rows(&self, kind: SampleKind) -> u64 {
        self.files_of(kind)
            .fold(0u64, |acc, f| acc.saturating_add(f.rows))
    }

    /// Rows per split of one kind.
    pub fn split_counts(&self, kind: SampleKind) -> SplitCounts {
        self.files_of(kind)
            .fold(SplitCounts::default(), |acc, f| SplitCounts {
                train: acc.train.saturating_add(f.splits.train),
                val: acc.val.saturating_add(f.splits.val),
                test: acc.test.saturating_add(f.splits.test),
            })
    }

    /// The first generator index not yet used by `distribution` and `seed` in files of `kind`.
    pub fn next_index(&self, kind: SampleKind, distribution: Distribution, seed: u64) -> u64 {
        self.files_of(kind)
            .filter_map(|f| f.generator)
            .filter(|g| g.distribution == distribution && g.seed == seed)
            .map(|g| g.first_index.saturating_add(g.count))
            .max()
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manifest_round_trips_and_rejects_bad_paths() {
        let mut m = Manifest::new("t");
        m.files.push(ManifestFile {
            path: "vision-00000.parquet".to_string(),
            kind: SampleKind::Vision,
            rows: 3,
            bytes: 10,
            sha256: "0".repeat(64),
            source: "synthetic:lab".to_string(),
            source_runs: vec![],
            splits: SplitCounts {
                train: 2,
                val: 1,
                test: 0,
            },
            generator: Some(GeneratorBlock {
                distribution: Distribution::Lab,
                seed: 1,
                first_index: 0,
                count: 3,
            }),
        });
        let json = m.to_json();
        let back = Manifest::from_bytes(Path::new("m.json"), &json).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.next_index(SampleKind::Vision, Distribution::Lab, 1), 3);
        assert_eq!(
            back.next_index(SampleKind::Vision, Distribution::Line, 1),
            0
        );
        m.files[0].path = "../x.parquet".to_string();
        let err = Manifest::from_bytes(Path::new("m.json"), &m.to_json()).unwrap_err();
        assert!(err.to_string().contains("m.json"), "{err}");
    }

    /// A manifest of two files, as `unbolt gen` writes one.
    fn two_file_manifest() -> Manifest {
        let mut m = Manifest::new("lab");
        for (k, kind) in [SampleKind::Vision, SampleKind::Force]
            .into_iter()
            .enumerate()
        {
            m.files.push(ManifestFile {
                path: format!("{}-00001.parquet", kind.name()),
                kind,
                rows: 5,
                bytes: 4096 + k as u64,
                sha256: "ab".repeat(32),
                source: "synthetic:lab".to_string(),
                source_runs: vec!["run-1".to_string()],
                splits: SplitCounts {
                    train: 3,
                    val: 1,
                    test: 1,
                },
                generator: Some(GeneratorBlock {
                    distribution: Distribution::Lab,
                    seed: 7,
                    first_index: 0,
                    count: 5,
                }),
            });
        }
        m.generator_settings = Some(GeneratorSettings {
            simulator: "unbolt-sim/2".to_string(),
            image_px: 96,
            depth: true,
            depth_unit_m: Some(1e-4),
            force_steps: 300,
            splits: SplitFractions::default(),
        });
        m.revision = 2;
        m
    }

    #[test]
    fn counts_that_overflow_are_refused_naming_the_file() {
        let mut m = two_file_manifest();
        m.files[0].splits.train = u64::MAX;
        m.files[0].rows = 4;
        let err = Manifest::from_bytes(Path::new("m.json"), &m.to_json()).unwrap_err();
        assert!(
            err.to_string().contains("vision-00001.parquet") && err.to_string().contains("split"),
            "{err}"
        );
        let mut m = two_file_manifest();
        m.files[1].generator = Some(GeneratorBlock {
            distribution: Distribution::Lab,
            seed: 7,
            first_index: u64::MAX,
            count: 5,
        });
        let err = Manifest::from_bytes(Path::new("m.json"), &m.to_json()).unwrap_err();
        assert!(
            err.to_string().contains("force-00001.parquet") && err.to_string().contains("overflow"),
            "{err}"
        );
        // The accessors saturate instead of overflowing on a manifest built in code.
        let mut m = two_file_manifest();
        m.files[0].rows = u64::MAX;
        m.files.push(m.files[0].clone());
        assert_eq!(m.rows(SampleKind::Vision), u64::MAX);
        m.files[0].splits.train = u64::MAX;
        assert_eq!(m.split_counts(SampleKind::Vision).train, u64::MAX);
    }

    /// One byte-level edit of a file.
    #[derive(Debug, Clone)]
    enum Mutation {
        Flip { at: usize, bit: u8 },
        Truncate { at: usize },
        Insert { at: usize, byte: u8 },
        Delete { at: usize, len: usize },
    }

    fn mutation() -> impl proptest::strategy::Strategy<Value = Mutation> {
        use proptest::prelude::*;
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
                    Just(b'['),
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

    /// Cases per run: `PROPTEST_CASES` when set, else 10 000 (well under a second).
    fn cases() -> u32 {
        std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(10_000)
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(cases()))]

        /// Byte mutations (flip, truncate, insert, delete) of a valid manifest read back as a
        /// manifest or as an error naming the file, never a panic; what reads back is usable.
        /// The long run: `PROPTEST_CASES=1000000 cargo test --release -p unbolt-datasets
        /// manifest_mutations`.
        #[test]
        fn manifest_mutations_never_panic(
            edits in proptest::collection::vec(mutation(), 1..5)
        ) {
            let mut bytes = two_file_manifest().to_json();
            for e in &edits {
                apply(&mut bytes, e);
            }
            match Manifest::from_bytes(Path::new("data/lab/manifest.json"), &bytes) {
                Ok(m) => {
                    for kind in [SampleKind::Vision, SampleKind::Force] {
                        let _ = (m.rows(kind), m.split_counts(kind).total());
                        let _ = m.next_index(kind, Distribution::Lab, 7);
                    }
                    let _ = m.sha256();
                }
                Err(e) => {
                    let msg = e.to_string();
                    proptest::prop_assert!(msg.starts_with("data/lab/manifest.json: "), "{}", msg);
                    proptest::prop_assert_eq!(msg.lines().count(), 1, "{}", msg);
                }
            }
        }
    }
}
