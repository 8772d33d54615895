//! Relabelling into the pool's Delta table (`unbolt-lake`): the same episodes and rows as the
//! directory pool, committed as one table version per relabel, by any number of relabels at
//! once.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use unbolt_lake::{EpisodeRows, PoolTable, SampleProvenance};

use crate::error::{Error, Result};
use crate::extract::{Provenance, RelabelConfig, Row};
use crate::pool::{RelabelSummary, consumed_entry, each_new_episode, log_files};

fn lake_error(location: &str) -> impl FnOnce(unbolt_lake::Error) -> Error + '_ {
    move |e| Error::Pool {
        path: PathBuf::from(location),
        reason: e.to_string(),
    }
}

fn sample_provenance(p: &Provenance) -> SampleProvenance {
    SampleProvenance {
        rule: p.rule.to_string(),
        sequence: p.sequence,
        log_time_ns: p.log_time_ns,
        model_family: p.model_family.clone(),
        model_version: p.model_version.clone(),
        model_sha256: p.model_sha256.clone(),
        original: p.original.clone(),
        verified: p.verified.to_string(),
    }
}

/// Relabels every log under `logs` into the Delta table at `location` (a path, `file://` or
/// `s3://` URL; created if missing), calling `progress(done, total)` after each log. Episodes
/// the table already holds add nothing, also when another relabel commits them while this one
/// runs.
pub fn relabel_to_table(
    logs: &Path,
    location: &str,
    config: &RelabelConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RelabelSummary> {
    config.validate()?;
    let started = Instant::now();
    let files = log_files(logs)?;
    let table = PoolTable::open_or_create(location).map_err(lake_error(location))?;
    let mut consumed: BTreeSet<String> = table.episodes(None).map_err(lake_error(location))?;
    let mut summary = RelabelSummary::new(Path::new(location), files.len(), "delta");
    let mut episodes: Vec<EpisodeRows> = Vec::new();
    each_new_episode(
        &files,
        &mut consumed,
        config,
        &mut summary,
        progress,
        &mut |_, _| Ok(()),
        &mut |path, sha, extracted| {
            let consumed = consumed_entry(path, sha, extracted.counts);
            let mut episode = EpisodeRows {
                sha256: consumed.sha256,
                run: consumed.run,
                file: consumed.file,
                rows: consumed.rows,
                vision: Vec::new(),
                force: Vec::new(),
            };
            for row in extracted.rows {
                match row {
                    Row::Vision(s, p) => episode.vision.push((*s, sample_provenance(&p))),
                    Row::Force(s, p) => episode.force.push((*s, sample_provenance(&p))),
                }
            }
            episodes.push(episode);
        },
    )?;
    let outcome = table
        .append(episodes.clone())
        .map_err(lake_error(location))?;
    // Episodes another writer committed while this one read its logs count as consumed, not
    // as relabelled by this run.
    let late: BTreeSet<&str> = outcome.already_present.iter().map(String::as_str).collect();
    for e in episodes.iter().filter(|e| late.contains(e.sha256.as_str())) {
        summary.relabelled -= 1;
        summary.already_consumed += 1;
        for (rule, n) in &e.rows {
            if let Some(total) = summary.rows.get_mut(rule) {
                *total -= n;
            }
        }
    }
    summary.rows.retain(|_, n| *n > 0);
    let committed: Vec<&EpisodeRows> = episodes
        .iter()
        .filter(|e| !late.contains(e.sha256.as_str()))
        .collect();
    summary.vision_rows = committed.iter().map(|e| e.vision.len()).sum();
    summary.force_rows = committed.iter().map(|e| e.force.len()).sum();
    summary.revision = outcome.version;
    summary.commit_conflicts = outcome.conflicts;
    summary.wall_s = started.elapsed().as_secs_f64();
    Ok(summary)
}
