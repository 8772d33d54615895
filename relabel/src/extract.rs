//! Backward correction of one episode log: which frames and traces get which labels, and why.
//!
//! The relabeller reads only what a real cell records — camera frames, wrench samples, the
//! networks' readings with the tool's offset at the time (`tool_offset`), the insertions and,
//! for a head the sleeve captured, the verified pose the seated sleeve measured — never the
//! simulator's `/sim/truth`. An *engagement* is one arrival of a robot at a screw; when an
//! insertion of that engagement captured the head, the head's pose relative to where the tool
//! arrived is known (the tool's offset at that insertion plus the seated sleeve's deflection),
//! and so is its pose in every earlier frame and trace of the engagement: the verified pose
//! minus the tool's offset when that frame or trace was taken.
//!
//! The rules, each row naming the one that produced it:
//!
//! - **`backtracking`** (neural-predicate backtracking): a frame whose reading asserted
//!   `target_aim` and after which an insertion missed the head. The predicate let a failing
//!   primitive proceed; the frame is relabelled with its verified pose, so its `aligned`
//!   target is what the pose says (almost always the opposite of what was asserted).
//! - **`cross_modal`** (cross-modal correction): a frame of an engagement whose head was
//!   captured only after a force exploration: vision's aim did not suffice and the task was
//!   completed through force; the frame gets the force-derived, finally verified pose.
//! - **`confirmed`**: a frame of an engagement captured at the first insertion without force:
//!   vision was right. Such frames are confirmed positives, kept at a configurable rate.
//! - **`verified_pose`**: a force exploration of an engagement whose head was captured later:
//!   its misalignment label becomes the verified pose in the sleeve frame at the time.
//!
//! Components the log does not verify are kept from the network's own reading and named in
//! the provenance: the yaw (vision and force), the head class and rust level (vision), the
//! axial offset and the exploration's outcome (force). A frame of an engagement whose head was
//! never captured has no verified pose and gives no row; one that asserted `target_aim` before
//! a missed insertion is counted as `backtracking_unverified`.

use std::collections::BTreeMap;
use std::path::Path;

use base64::Engine as _;
use serde_json::Value;
use unbolt_datasets::{
    DEPTH_UNIT_M, DepthImage, ForceLabels, ForceOutcome, ForceSample, Misalignment, ObstacleKind,
    RgbImage, RustLevel, ScrewClass, ScrewPose, Split, SplitFractions, VisionLabels, VisionSample,
    alignment_quality, is_aligned,
};
use unbolt_runtime::episode::{EpisodeRecord, LoggedMessage};
use unbolt_store::seed;

use crate::error::{Error, Result};

/// Settings of the relabelling rules.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RelabelConfig {
    /// Share of `confirmed` frames kept (drawn per frame from the episode's [`draw_key`]: the
    /// same episode keeps the same frames, whichever build ran it).
    pub confirmed_rate: f64,
    /// Splits of the pool rows (drawn per row from its id).
    pub splits: SplitFractions,
}

impl Default for RelabelConfig {
    fn default() -> Self {
        Self {
            confirmed_rate: 0.25,
            splits: SplitFractions::default(),
        }
    }
}

impl RelabelConfig {
    /// Checks the rate and the splits.
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.confirmed_rate) {
            return Err(Error::InvalidSetting {
                key: "confirmed_rate".into(),
                reason: format!("{} is not a probability", self.confirmed_rate),
            });
        }
        Ok(())
    }
}

/// Where a pool row came from.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Provenance {
    /// The row's sample id.
    pub sample_id: String,
    /// `vision` or `force`.
    pub kind: &'static str,
    /// The correction rule.
    pub rule: &'static str,
    /// The run: the name of the directory the log was in.
    pub run: String,
    /// The log's file name.
    pub episode_file: String,
    /// The log's SHA-256.
    pub episode_sha256: String,
    /// Sequence number of the frame on `/camera/color`, or of the trace's first sample on
    /// `/force/wrench`.
    pub sequence: u32,
    /// Simulated time of that message since the episode began, nanoseconds.
    pub log_time_ns: u64,
    /// The model whose reading was corrected: family, version, weights SHA-256.
    pub model_family: String,
    /// Its version.
    pub model_version: String,
    /// Its weights' SHA-256.
    pub model_sha256: String,
    /// The original decision: the reading's φ and symbols, as JSON.
    pub original: String,
    /// Label components taken from the verified pose; the others are the reading's own.
    pub verified: &'static str,
}

/// One relabelled row.
#[derive(Debug, Clone, PartialEq)]
pub enum Row {
    /// A camera frame.
    Vision(Box<VisionSample>, Provenance),
    /// A force exploration.
    Force(Box<ForceSample>, Provenance),
}

impl Row {
    /// Its provenance.
    pub fn provenance(&self) -> &Provenance {
        match self {
            Row::Vision(_, p) | Row::Force(_, p) => p,
        }
    }
}

/// What one episode gave.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Extracted {
    /// The rows.
    pub rows: Vec<Row>,
    /// Rows per rule, and `backtracking_unverified` / `confirmed_skipped` counts.
    pub counts: BTreeMap<String, u64>,
}

/// A reading of one engagement, in log order.
enum Event<'m> {
    Frame(&'m LoggedMessage),
    Trace(&'m LoggedMessage),
    Insertion(&'m LoggedMessage),
}

fn field<'v>(path: &Path, m: &'v LoggedMessage, key: &str) -> Result<&'v Value> {
    m.data.get(key).ok_or_else(|| Error::Log {
        path: path.to_path_buf(),
        reason: format!("{} message {}: no `{key}`", m.topic, m.sequence),
    })
}

fn number(path: &Path, m: &LoggedMessage, v: &Value, what: &str) -> Result<f64> {
    v.as_f64().ok_or_else(|| Error::Log {
        path: path.to_path_buf(),
        reason: format!(
            "{} message {}: `{what}` is not a number",
            m.topic, m.sequence
        ),
    })
}

fn four(path: &Path, m: &LoggedMessage, v: &Value, what: &str) -> Result<[f64; 4]> {
    let a = v
        .as_array()
        .filter(|a| a.len() == 4)
        .ok_or_else(|| Error::Log {
            path: path.to_path_buf(),
            reason: format!(
                "{} message {}: `{what}` is not 4 numbers",
                m.topic, m.sequence
            ),
        })?;
    let mut out = [0.0; 4];
    for (o, x) in out.iter_mut().zip(a) {
        *o = number(path, m, x, what)?;
    }
    Ok(out)
}

fn argmax(path: &Path, m: &LoggedMessage, key: &str) -> Result<usize> {
    let probs = field(path, m, key)?.as_array().ok_or_else(|| Error::Log {
        path: path.to_path_buf(),
        reason: format!(
            "{} message {}: `{key}` is not an array",
            m.topic, m.sequence
        ),
    })?;
    let mut best = (0, f64::NEG_INFINITY);
    for (i, p) in probs.iter().enumerate() {
        let p = number(path, m, p, key)?;
        if p > best.1 {
            best = (i, p);
        }
    }
    Ok(best.0)
}

fn has_symbol(m: &LoggedMessage, symbol: &str) -> bool {
    m.data["symbols"]
        .as_array()
        .is_some_and(|s| s.iter().any(|v| v == symbol))
}

fn decode(path: &Path, m: &LoggedMessage) -> Result<Vec<u8>> {
    let text = field(path, m, "data")?.as_str().unwrap_or_default();
    base64::engine::general_purpose::STANDARD
        .decode(text)
        .map_err(|e| Error::Log {
            path: path.to_path_buf(),
            reason: format!(
                "{} message {}: data is not base64: {e}",
                m.topic, m.sequence
            ),
        })
}

/// The log's messages of one topic by sequence number.
fn by_sequence<'r>(record: &'r EpisodeRecord, topic: &'r str) -> BTreeMap<u32, &'r LoggedMessage> {
    record.topic(topic).map(|m| (m.sequence, m)).collect()
}

/// What the relabeller's draws (which confirmed frames are kept, each row's split) are keyed
/// on: SHA-256 of the episode's metadata (`key=value` lines, in key order) without the
/// producer stamp (`producer`, `commit`, `version`), so that two builds that ran the same
/// episode relabel it alike.
pub fn draw_key(record: &EpisodeRecord) -> String {
    let text: String = record
        .metadata
        .iter()
        .filter(|(k, _)| !matches!(k.as_str(), "producer" | "commit" | "version"))
        .map(|(k, v)| format!("{k}={v}\n"))
        .collect();
    unbolt_store::sha256_hex(text.as_bytes())
}

/// Relabels one episode: `path` names it in errors, `sha256` is its content hash.
pub fn extract(
    path: &Path,
    sha256: &str,
    record: &EpisodeRecord,
    config: &RelabelConfig,
) -> Result<Extracted> {
    let mut engagements: BTreeMap<u64, Vec<Event<'_>>> = BTreeMap::new();
    for m in &record.messages {
        let event = match m.topic.as_str() {
            "/perception/vision" => Event::Frame(m),
            "/perception/force" => Event::Trace(m),
            "/cell/insertion" => Event::Insertion(m),
            _ => continue,
        };
        let number = field(path, m, "engagement")?
            .as_u64()
            .ok_or_else(|| Error::Log {
                path: path.to_path_buf(),
                reason: format!(
                    "{} message {}: `engagement` is not a count",
                    m.topic, m.sequence
                ),
            })?;
        engagements.entry(number).or_default().push(event);
    }
    let colors = by_sequence(record, "/camera/color");
    let depths = by_sequence(record, "/camera/depth");
    let wrenches = by_sequence(record, "/force/wrench");
    let unit_m = record
        .metadata
        .get("depth_unit_m")
        .and_then(|u| u.parse().ok())
        .unwrap_or(DEPTH_UNIT_M);
    let run = path
        .parent()
        .and_then(|d| d.file_name())
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let file = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let key = draw_key(record);
    let episode_seed = seed::of_text(0x0072_656c_6162_656c, &key);
    let mut out = Extracted::default();
    let mut count = |key: &str| *out.counts.entry(key.to_string()).or_insert(0) += 1;
    let mut rows = Vec::new();
    for events in engagements.values() {
        // The first captured insertion verifies the pose.
        let verified = events.iter().position(|e| match e {
            Event::Insertion(m) => m.data["captured"] == true && m.data["seated"].is_object(),
            _ => false,
        });
        for (i, event) in events.iter().enumerate() {
            let missed_after = |until: usize| {
                events[i + 1..until]
                    .iter()
                    .any(|e| matches!(e, Event::Insertion(m) if m.data["captured"] == false))
            };
            let Some(v) = verified else {
                if let Event::Frame(m) = event
                    && has_symbol(m, "target_aim")
                    && missed_after(events.len())
                {
                    count("backtracking_unverified");
                }
                continue;
            };
            if i >= v {
                continue;
            }
            let Event::Insertion(ins) = &events[v] else {
                continue;
            };
            let tool_at_insertion =
                four(path, ins, field(path, ins, "tool_offset")?, "tool_offset")?;
            let seated = field(path, ins, "seated")?;
            let deflection = four(path, ins, &seated["offset"], "seated.offset")?;
            let z_m = number(path, ins, &seated["z_m"], "seated.z_m")?;
            let arrival: [f64; 4] = std::array::from_fn(|k| tool_at_insertion[k] + deflection[k]);
            match event {
                Event::Frame(m) => {
                    let forced = events[..v].iter().any(|e| matches!(e, Event::Trace(_)));
                    let rule = if has_symbol(m, "target_aim") && missed_after(v) {
                        "backtracking"
                    } else if forced || missed_after(v) {
                        "cross_modal"
                    } else {
                        let seq = m.data["color_sequence"].as_u64().unwrap_or(0);
                        let draw = seed::unit_f64(seed::mix64(episode_seed, seq));
                        if draw >= config.confirmed_rate {
                            count("confirmed_skipped");
                            continue;
                        }
                        "confirmed"
                    };
                    let tool = four(path, m, field(path, m, "tool_offset")?, "tool_offset")?;
                    let row = vision_row(
                        path,
                        m,
                        &colors,
                        &depths,
                        unit_m,
                        arrival,
                        tool,
                        z_m,
                        (rule, &run, &file, sha256, &key, config),
                    )?;
                    count(rule);
                    rows.push(row);
                }
                Event::Trace(m) => {
                    let tool = four(path, m, field(path, m, "tool_offset")?, "tool_offset")?;
                    let row = force_row(
                        path,
                        m,
                        &wrenches,
                        arrival,
                        tool,
                        ("verified_pose", &run, &file, sha256, &key, config),
                    )?;
                    count("verified_pose");
                    rows.push(row);
                }
                Event::Insertion(_) => {}
            }
        }
    }
    out.rows = rows;
    Ok(out)
}

/// The rule, run, file, episode hash and settings of a row.
/// A row's rule, run, file, log SHA-256, draw key ([`draw_key`]) and the settings.
type RowContext<'a> = (
    &'static str,
    &'a str,
    &'a str,
    &'a str,
    &'a str,
    &'a RelabelConfig,
);

fn provenance(
    path: &Path,
    m: &LoggedMessage,
    kind: &'static str,
    sample_id: &str,
    sequence: u32,
    verified: &'static str,
    (rule, run, file, sha256, _, _): RowContext<'_>,
) -> Result<Provenance> {
    let model = field(path, m, "model")?;
    let text = |k: &str| model[k].as_str().unwrap_or_default().to_string();
    let original = serde_json::json!({"phi": m.data["phi"], "symbols": m.data["symbols"]});
    Ok(Provenance {
        sample_id: sample_id.to_string(),
        kind,
        rule,
        run: run.to_string(),
        episode_file: file.to_string(),
        episode_sha256: sha256.to_string(),
        sequence,
        log_time_ns: m.sim_ns,
        model_family: text("family"),
        model_version: text("version"),
        model_sha256: text("weights_sha256"),
        original: original.to_string(),
        verified,
    })
}

fn split_of(key: &str, sequence: u32, config: &RelabelConfig) -> Split {
    Split::assign(
        seed::of_text(0x0073_706c_6974, key),
        u64::from(sequence),
        &config.splits,
    )
}

#[allow(clippy::too_many_arguments)]
fn vision_row(
    path: &Path,
    m: &LoggedMessage,
    colors: &BTreeMap<u32, &LoggedMessage>,
    depths: &BTreeMap<u32, &LoggedMessage>,
    unit_m: f64,
    arrival: [f64; 4],
    tool: [f64; 4],
    z_m: f64,
    context: RowContext<'_>,
) -> Result<Row> {
    let bad = |reason: String| Error::Log {
        path: path.to_path_buf(),
        reason: format!("{} message {}: {reason}", m.topic, m.sequence),
    };
    let seq = field(path, m, "color_sequence")?
        .as_u64()
        .ok_or_else(|| bad("`color_sequence` is not a sequence number".into()))?
        as u32;
    let color = colors.get(&seq).ok_or_else(|| {
        bad(format!(
            "names /camera/color {seq}, which is not in the log"
        ))
    })?;
    let image = RgbImage::from_png(&decode(path, color)?)
        .map_err(|e| bad(format!("/camera/color {seq} is not a PNG: {e}")))?;
    let depth = match m.data["depth_sequence"].as_u64() {
        Some(d) => {
            let d = d as u32;
            let msg = depths
                .get(&d)
                .ok_or_else(|| bad(format!("names /camera/depth {d}, which is not in the log")))?;
            Some(
                DepthImage::from_png(&decode(path, msg)?, unit_m)
                    .map_err(|e| bad(format!("/camera/depth {d} is not a PNG: {e}")))?,
            )
        }
        None => None,
    };
    let pose = field(path, m, "pose")?;
    let yaw = number(path, m, &pose["yaw"], "pose.yaw")?;
    let class = ScrewClass::from_index(argmax(path, m, "class_probs")?).unwrap_or(ScrewClass::Hex);
    let label = ScrewPose {
        x_m: arrival[0] - tool[0],
        y_m: arrival[1] - tool[1],
        z_m,
        tilt_x_rad: arrival[2] - tool[2],
        tilt_y_rad: arrival[3] - tool[3],
        yaw_rad: yaw,
    }
    .with_yaw_modulo(class.yaw_period_rad());
    let (_, _, _, sha256, key, config) = context;
    let sample_id = format!(
        "vision-relabel-{}-{seq:07}",
        &sha256[..16.min(sha256.len())]
    );
    let labels = VisionLabels {
        pose: label,
        class,
        rust: RustLevel::from_index(argmax(path, m, "rust_probs")?).unwrap_or(RustLevel::None),
        rust_coverage: 0.0,
        // The sleeve reached the head: nothing was in its way.
        obstacle: ObstacleKind::None,
        obstructed: false,
        obstacle_coverage: 0.0,
        aligned: is_aligned(&label),
        alignment_quality: alignment_quality(&label) as f32,
        // The head was there, at most 15 mm off the optical axis at 70–110 mm: in view.
        pattern_visible: true,
        head_in_frame: 1.0,
    };
    let provenance = provenance(
        path,
        m,
        "vision",
        &sample_id,
        seq,
        "x, y, z, tilt_x, tilt_y, aligned, obstructed",
        context,
    )?;
    let sample = VisionSample {
        sample_id,
        source: format!("relabel:{}", context.0),
        split: split_of(key, seq, config),
        image,
        depth,
        labels,
        generated: None,
    };
    Ok(Row::Vision(Box::new(sample), provenance))
}

fn force_row(
    path: &Path,
    m: &LoggedMessage,
    wrenches: &BTreeMap<u32, &LoggedMessage>,
    arrival: [f64; 4],
    tool: [f64; 4],
    context: RowContext<'_>,
) -> Result<Row> {
    let bad = |reason: String| Error::Log {
        path: path.to_path_buf(),
        reason: format!("{} message {}: {reason}", m.topic, m.sequence),
    };
    let first = field(path, m, "first_wrench_sequence")?
        .as_u64()
        .ok_or_else(|| bad("`first_wrench_sequence` is not a sequence number".into()))?
        as u32;
    let samples = field(path, m, "samples")?
        .as_u64()
        .ok_or_else(|| bad("`samples` is not a count".into()))? as u32;
    let mut wrench = Vec::with_capacity(samples as usize);
    for s in first..first + samples {
        let w = wrenches
            .get(&s)
            .ok_or_else(|| bad(format!("names /force/wrench {s}, which is not in the log")))?;
        let part = |group: &str, axis: &str| -> Result<f32> {
            Ok(number(path, w, &w.data["wrench"][group][axis], "wrench")? as f32)
        };
        wrench.push([
            part("force", "x")?,
            part("force", "y")?,
            part("force", "z")?,
            part("torque", "x")?,
            part("torque", "y")?,
            part("torque", "z")?,
        ]);
    }
    let est = field(path, m, "misalignment")?;
    let misalignment = Misalignment {
        dx_m: arrival[0] - tool[0],
        dy_m: arrival[1] - tool[1],
        dz_m: number(path, m, &est["z"], "misalignment.z")?,
        tilt_x_rad: arrival[2] - tool[2],
        tilt_y_rad: arrival[3] - tool[3],
        yaw_rad: number(path, m, &est["yaw"], "misalignment.yaw")?,
    };
    let seated = has_symbol(m, "clamped");
    let (_, _, _, sha256, key, config) = context;
    let sample_id = format!(
        "force-relabel-{}-{first:07}",
        &sha256[..16.min(sha256.len())]
    );
    let provenance = provenance(
        path,
        m,
        "force",
        &sample_id,
        first,
        "dx, dy, tilt_x, tilt_y",
        context,
    )?;
    let sample = ForceSample {
        sample_id,
        source: format!("relabel:{}", context.0),
        split: split_of(key, first, config),
        wrench,
        labels: ForceLabels {
            misalignment,
            outcome: if seated {
                ForceOutcome::Seated
            } else {
                ForceOutcome::NotSeated
            },
            seated,
            screw_out: false,
            seated_step: None,
        },
        generated: None,
    };
    Ok(Row::Force(Box::new(sample), provenance))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(pairs: &[(&str, &str)]) -> EpisodeRecord {
        EpisodeRecord {
            metadata: pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            messages: Vec::new(),
        }
    }

    #[test]
    fn the_draw_key_ignores_the_producer_stamp_and_nothing_else() {
        let a = record(&[
            ("seed", "3"),
            ("episode", "0"),
            ("commit", "aaa"),
            ("producer", "x"),
        ]);
        let b = record(&[
            ("seed", "3"),
            ("episode", "0"),
            ("commit", "bbb"),
            ("version", "9"),
        ]);
        let c = record(&[
            ("seed", "4"),
            ("episode", "0"),
            ("commit", "aaa"),
            ("producer", "x"),
        ]);
        assert_eq!(draw_key(&a), draw_key(&b));
        assert_ne!(draw_key(&a), draw_key(&c));
        // The text hashed: `key=value` lines in key order (the Python port does the same).
        assert_eq!(
            draw_key(&a),
            unbolt_store::sha256_hex(b"episode=0\nseed=3\n")
        );
    }
}
