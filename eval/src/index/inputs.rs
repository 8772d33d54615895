//! The report's inputs: which JSON file each artefact reads, the command that writes it, and
//! reading one with its producer stamp. Nothing here recomputes a figure.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use unbolt_store::Producer;

use crate::error::{Error, Result};

/// One paper artefact (or one of ours without a paper counterpart) that the report has a
/// section for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum Artefact {
    /// Fig. 8 (§5.2): KINN and the baselines.
    Fig8,
    /// Table 2: the planning agents.
    Table2,
    /// Table 3: continual learning.
    Table3,
    /// §5.4: the deployment task families.
    Deploy,
    /// Appendix B: the 24 rules, RCR and RRCR.
    AppB,
    /// Table C.4: the perception modalities.
    C4,
    /// Table C.5: vision pose error against training size.
    C5,
    /// Table C.6: force pose error against training size.
    C6,
    /// Our IK solvers side by side (no paper figure).
    Ik,
    /// The demo of every stage (no paper figure).
    Demo,
}

impl Artefact {
    /// Every artefact, in the order of the report.
    pub const ALL: [Artefact; 10] = [
        Artefact::Fig8,
        Artefact::Table2,
        Artefact::Table3,
        Artefact::Deploy,
        Artefact::AppB,
        Artefact::C4,
        Artefact::C5,
        Artefact::C6,
        Artefact::Ik,
        Artefact::Demo,
    ];

    /// The name `--only` takes.
    pub fn name(self) -> &'static str {
        match self {
            Artefact::Fig8 => "fig8",
            Artefact::Table2 => "table2",
            Artefact::Table3 => "table3",
            Artefact::Deploy => "deploy",
            Artefact::AppB => "appb",
            Artefact::C4 => "c4",
            Artefact::C5 => "c5",
            Artefact::C6 => "c6",
            Artefact::Ik => "ik",
            Artefact::Demo => "demo",
        }
    }

    /// The section heading.
    pub fn title(self) -> &'static str {
        match self {
            Artefact::Fig8 => "Fig. 8: KINN and the baselines",
            Artefact::Table2 => "Table 2: planning agents",
            Artefact::Table3 => "Table 3: continual learning",
            Artefact::Deploy => "§5.4: deployment task families",
            Artefact::AppB => "Appendix B: the 24 rules, RCR and RRCR",
            Artefact::C4 => "Table C.4: perception modalities",
            Artefact::C5 => "Table C.5: vision pose error against training size",
            Artefact::C6 => "Table C.6: force pose error against training size",
            Artefact::Ik => "Inverse kinematics solvers (ours, no paper figure)",
            Artefact::Demo => "The demo of every stage (ours, no paper figure)",
        }
    }
}

impl std::str::FromStr for Artefact {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        Artefact::ALL
            .into_iter()
            .find(|a| a.name() == s.trim())
            .ok_or_else(|| Error::UnknownArtefact {
                found: s.to_string(),
                expected: Artefact::ALL.map(Artefact::name).join(", "),
            })
    }
}

/// Where an artefact's data comes from: its JSON file and the command that writes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Source {
    /// File name under the reports directory (`fig8.json`).
    pub file: String,
    /// The command that writes it, as a user types it.
    pub command: &'static str,
}

fn source(file: &str, command: &'static str) -> Source {
    Source {
        file: file.to_string(),
        command,
    }
}

/// The inputs of `artefact` in `dir`: the files it reads, the first one required. Fig. 8
/// reads `fig8.json` and every `fig8-*.json` (other benchmark configs), in name order.
pub(crate) fn sources(artefact: Artefact, dir: &Path) -> Vec<Source> {
    match artefact {
        Artefact::Fig8 => {
            let mut variants: Vec<String> = std::fs::read_dir(dir)
                .into_iter()
                .flatten()
                .flatten()
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| n.starts_with("fig8-") && n.ends_with(".json"))
                .collect();
            variants.sort();
            std::iter::once(source(
                "fig8.json",
                "unbolt bench kinn --config experiments/kinn/fig8.toml",
            ))
            .chain(variants.into_iter().map(|n| {
                source(
                    &n,
                    "unbolt bench kinn --config experiments/kinn/<name>.toml --name <name>",
                )
            }))
            .collect()
        }
        Artefact::Table2 | Artefact::AppB => vec![source("planning.json", "unbolt eval planning")],
        Artefact::C5 => vec![source(
            "c5.json",
            "unbolt eval predicates --config experiments/predicates/c5.toml",
        )],
        Artefact::C6 => vec![source(
            "c6.json",
            "unbolt eval predicates --config experiments/predicates/c6.toml",
        )],
        Artefact::Ik => vec![source(
            "ik_compare.json",
            "cargo bench -p unbolt-kinematics --bench ik_compare",
        )],
        Artefact::Demo => vec![source("demo.json", "unbolt demo")],
        Artefact::Table3 => vec![source(
            "table3.json",
            "unbolt eval continual --config experiments/continual.toml",
        )],
        Artefact::Deploy => vec![source("deployment.json", "unbolt eval deployment")],
        Artefact::C4 => vec![source("c4.json", "unbolt eval fusion")],
    }
}

/// The optional comparison of our A* with Fast Downward's, read when present.
pub(crate) fn fast_downward_source() -> Source {
    source(
        "astar_compare.json",
        "python3 world/scripts/astar_compare.py --json reports/astar_compare.json",
    )
}

/// One input file read from disk: its path, bytes and producer stamp.
#[derive(Debug, Clone)]
pub(crate) struct Input {
    pub path: PathBuf,
    pub file: String,
    pub command: &'static str,
    pub producer: Option<Producer>,
    bytes: Vec<u8>,
}

impl Input {
    /// Reads `source` from `dir`; `Ok(None)` when the file does not exist.
    pub(crate) fn read(dir: &Path, source: &Source) -> Result<Option<Input>> {
        let path = dir.join(&source.file);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(Error::Read { path, source }),
        };
        /// Only the stamp: every report JSON is an object that may carry one.
        #[derive(serde::Deserialize)]
        struct Stamp {
            #[serde(default)]
            producer: Option<Producer>,
        }
        let stamp: Stamp = parse(&path, &bytes)?;
        Ok(Some(Input {
            path,
            file: source.file.clone(),
            command: source.command,
            producer: stamp.producer,
            bytes,
        }))
    }

    /// The file as `T`; an error names the file, line and column.
    pub(crate) fn view<T: DeserializeOwned>(&self) -> Result<T> {
        parse(&self.path, &self.bytes)
    }

    /// The code that wrote it, or `unknown` (written before reports were stamped).
    pub(crate) fn version(&self) -> String {
        self.producer
            .as_ref()
            .map_or_else(|| "unknown (no producer stamp)".to_string(), Producer::id)
    }
}

fn parse<T: DeserializeOwned>(path: &Path, bytes: &[u8]) -> Result<T> {
    serde_json::from_slice(bytes).map_err(|source| Error::Parse {
        path: path.to_path_buf(),
        line: source.line(),
        column: source.column(),
        source,
    })
}

/// Whether two stamps name the same code: same version, same commit, same dirty state. An
/// input without a stamp or without a commit matches nothing.
pub(crate) fn same_code(a: Option<&Producer>, b: Option<&Producer>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => {
            a.commit.is_some()
                && a.commit == b.commit
                && a.version == b.version
                && a.dirty == b.dirty
        }
        _ => false,
    }
}
