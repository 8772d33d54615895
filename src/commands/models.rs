//! `unbolt models`: the model store's versions, promotion log and rollback.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use unbolt_store::ModelStore;

/// What `unbolt models` can do.
#[derive(Debug, Subcommand)]
pub enum ModelsCommand {
    /// The versions of a family, the current one marked with `*`.
    List(FamilyArgs),
    /// The promotion log of a family (promotions, rejected candidates, rollbacks), oldest
    /// first, one JSON object per line.
    Log(FamilyArgs),
    /// Undo the latest promotion of a family: the `current` alias moves back (atomically) to
    /// the version that was current before it; the rollback is logged. Rolling back again
    /// undoes the promotion before that.
    Rollback(FamilyArgs),
}

/// A family of a model store.
#[derive(Debug, Args)]
pub struct FamilyArgs {
    /// The family (`vision`, `force`, `kinn-sau-wbc`).
    family: String,
    /// The model store.
    #[arg(long, default_value = "models")]
    models: PathBuf,
}

/// Runs one `unbolt models` command.
pub fn run(cmd: &ModelsCommand) -> Result<ExitCode> {
    match cmd {
        ModelsCommand::List(a) => {
            let store = ModelStore::new(&a.models);
            let current = store.current(&a.family)?;
            let versions = store
                .versions(&a.family)
                .with_context(|| format!("listing {}", a.models.join(&a.family).display()))?;
            for v in versions {
                let mark = if current.as_deref() == Some(v.as_str()) {
                    "*"
                } else {
                    " "
                };
                println!("{mark} {v}");
            }
        }
        ModelsCommand::Log(a) => {
            for record in ModelStore::new(&a.models).promotion_log(&a.family)? {
                println!("{}", serde_json::to_string(&record)?);
            }
        }
        ModelsCommand::Rollback(a) => {
            let store = ModelStore::new(&a.models);
            let before = store.current(&a.family)?;
            let now = store.rollback(&a.family)?;
            println!(
                "{}: current {} → {now}",
                a.family,
                before.as_deref().unwrap_or("(none)")
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
