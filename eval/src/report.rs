//! Writing a report: a Markdown file for people and a JSON file for scripts, side by side,
//! atomically, each stamped with the code that made it.

use std::path::{Path, PathBuf};

use unbolt_store::{Producer, write_atomic};

use crate::error::{Error, Result};

/// Writes `<dir>/<name>.md` and `<dir>/<name>.json`; returns both paths. The JSON object
/// gains a `producer` field (crate version and git commit); the Markdown ends with the same.
pub fn write_report(
    dir: &Path,
    name: &str,
    markdown: &str,
    json: serde_json::Value,
) -> Result<(PathBuf, PathBuf)> {
    let producer = Producer::current();
    let md_path = dir.join(format!("{name}.md"));
    let json_path = dir.join(format!("{name}.json"));
    let json = match json {
        serde_json::Value::Object(mut map) => {
            map.insert(
                "producer".to_string(),
                serde_json::to_value(&producer).map_err(|source| Error::Json {
                    path: json_path.clone(),
                    source,
                })?,
            );
            serde_json::Value::Object(map)
        }
        other => serde_json::json!({"producer": producer, "result": other}),
    };
    let text = serde_json::to_string_pretty(&json).map_err(|source| Error::Json {
        path: json_path.clone(),
        source,
    })?;
    let mut md = markdown.trim_end().to_string();
    md.push_str(&format!("\n\n---\nMade by {}.\n", producer.id()));
    write_atomic(&json_path, text.as_bytes())?;
    write_atomic(&md_path, md.as_bytes())?;
    Ok((md_path, json_path))
}

/// Reads a JSON file another program wrote (a comparison's figures); an error names the file
/// and, for bad JSON, the line and column.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| Error::Parse {
        path: path.to_path_buf(),
        line: source.line(),
        column: source.column(),
        source,
    })
}
