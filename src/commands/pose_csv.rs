//! CSV files of target poses (`x,y,z,roll,pitch,yaw`, metres and radians), as `ik --input`
//! and `kinn solve --input` read them.

use std::path::Path;

use anyhow::{Context, Result};
use unbolt_kinematics::{Pose, pose_from_xyz_rpy};

/// The poses of a CSV (see [`read_pose_rows`]) with their lines; the first malformed row is an
/// error naming the file and the line.
pub fn read_poses(path: &Path) -> Result<Vec<(u64, Pose)>> {
    read_pose_rows(path)?
        .into_iter()
        .map(|(line, pose)| {
            pose.map(|p| (line, p))
                .map_err(|why| anyhow::anyhow!("{}:{line}: {why}", path.display()))
        })
        .collect()
}

/// One CSV row of target poses: its line and the pose, or why the row is not one.
pub type PoseRow = (u64, Result<Pose, String>);

/// Reads target poses from a CSV with header `x,y,z,roll,pitch,yaw` (any column order, extra
/// columns ignored); a malformed row is kept with its reason, never dropped.
pub fn read_pose_rows(path: &Path) -> Result<Vec<PoseRow>> {
    let file =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    pose_rows_from(path, file)
}

/// [`read_pose_rows`] on any reader (`path` names it in errors).
fn pose_rows_from(path: &Path, mut input: impl std::io::Read) -> Result<Vec<PoseRow>> {
    const COLUMNS: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];
    let mut bytes = Vec::new();
    input
        .read_to_end(&mut bytes)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let lines = Lines::of(&bytes);
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(&bytes[..]);
    let headers = reader
        .headers()
        .with_context(|| format!("{}: cannot read the header", path.display()))?
        .clone();
    let index: Vec<usize> = COLUMNS
        .iter()
        .map(|c| {
            headers.iter().position(|h| h == *c).with_context(|| {
                format!(
                    "{}: header lacks column {c:?} (expected x,y,z,roll,pitch,yaw; found {})",
                    path.display(),
                    // Escaped: a quoted name may hold a line break, the error stays one line.
                    headers
                        .iter()
                        .map(|h| h.escape_debug().to_string())
                        .collect::<Vec<_>>()
                        .join(",")
                )
            })
        })
        .collect::<Result<_>>()?;
    let mut rows = Vec::new();
    for (k, record) in reader.records().enumerate() {
        // Line of the row: the header is line 1.
        let fallback = k as u64 + 2;
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                let line = e
                    .position()
                    .map_or(fallback, |p| lines.record_line(p.byte()));
                rows.push((line, Err(format!("malformed CSV: {e}"))));
                continue;
            }
        };
        let line = record
            .position()
            .map_or(fallback, |p| lines.record_line(p.byte()));
        let parsed: Result<Vec<f64>, String> = index
            .iter()
            .zip(COLUMNS)
            .map(|(&i, name)| {
                let field = record.get(i).unwrap_or("");
                match field.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(v),
                    Ok(v) => Err(format!("column {name}: {v} is not finite")),
                    Err(_) => Err(format!("column {name}: {field:?} is not a number")),
                }
            })
            .collect();
        rows.push((
            line,
            parsed.map(|v| pose_from_xyz_rpy([v[0], v[1], v[2], v[3], v[4], v[5]])),
        ));
    }
    Ok(rows)
}

/// The lines of a file, for naming the line a CSV record is on. Line breaks are `\n`,
/// `\r\n` and a lone `\r`, as the CSV reader splits records; the reader's own line count sees
/// `\n` only (a file with classic Mac line endings named line 1 for every row), and the start
/// it records for a record is where the previous one ended, before any empty lines it skipped.
struct Lines<'a> {
    bytes: &'a [u8],
    /// Byte offset where each line starts.
    starts: Vec<u64>,
}

impl<'a> Lines<'a> {
    fn of(bytes: &'a [u8]) -> Self {
        let mut starts = vec![0];
        for (i, &b) in bytes.iter().enumerate() {
            let lone_cr = b == b'\r' && bytes.get(i + 1) != Some(&b'\n');
            if b == b'\n' || lone_cr {
                starts.push(i as u64 + 1);
            }
        }
        Self { bytes, starts }
    }

    /// 1-based line of byte `offset`.
    fn line_of(&self, offset: u64) -> u64 {
        self.starts.partition_point(|&start| start <= offset) as u64
    }

    /// 1-based line of the record the reader says starts at byte `offset`: its first byte
    /// that is not a line break (a record never starts with one; empty lines are skipped).
    fn record_line(&self, offset: u64) -> u64 {
        let skipped = self
            .bytes
            .iter()
            .skip(offset as usize)
            .take_while(|&&b| b == b'\r' || b == b'\n')
            .count();
        self.line_of(offset + skipped as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VALID: &str = "x,y,z,roll,pitch,yaw\n0.5,0.1,0.4,3.14,0,0\n0.6,-0.1,0.3,0,0.2,1\n";

    #[test]
    fn rows_keep_their_lines_and_reasons() {
        let text = format!("{VALID}0.1,NaN,0,0,0,0\n\"0.1,0\n");
        let rows = pose_rows_from(Path::new("p.csv"), text.as_bytes()).unwrap();
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[0].0, 2);
        assert!(rows[0].1.is_ok() && rows[1].1.is_ok());
        assert_eq!(rows[2].0, 4);
        assert!(rows[2].1.as_ref().unwrap_err().contains("column y"));
        let err = pose_rows_from(Path::new("p.csv"), &b"x,y,z\n1,2,3\n"[..]).unwrap_err();
        assert!(format!("{err:#}").contains("p.csv") && format!("{err:#}").contains("roll"));
    }

    /// Found by `pose_csv_mutations_never_panic`: a quote that opens in the header and closes
    /// rows later made the "header lacks column" error span several lines.
    #[test]
    fn a_header_name_with_a_line_break_is_named_on_one_line() {
        let text = "x,y,z,roll,pitch,\"ya\nw\"\n0.5,0.1,0.4,3.14,0,0\n";
        let err = pose_rows_from(Path::new("p.csv"), text.as_bytes()).unwrap_err();
        let msg = format!("{err:#}");
        assert_eq!(msg.lines().count(), 1, "{msg}");
        assert!(
            msg.contains("lacks column \"yaw\"") && msg.contains("ya\\nw"),
            "{msg}"
        );
    }

    /// Classic Mac line endings (a lone `\r`), mixed ones and empty lines: each row is named by
    /// its own line (the CSV reader's line count sees `\n` only and named line 1 for every row
    /// of a `\r` file).
    #[test]
    fn rows_are_named_by_their_line_whatever_the_line_endings() {
        for eol in ["\r", "\r\n", "\n"] {
            let text = [
                "x,y,z,roll,pitch,yaw",
                "0.5,0.1,0.4,0,0,0",
                "0.5,oops,0.4,0,0,0",
                "",
            ]
            .join(eol);
            let rows = pose_rows_from(Path::new("p.csv"), text.as_bytes()).unwrap();
            let lines: Vec<u64> = rows.iter().map(|r| r.0).collect();
            assert_eq!(lines, [2, 3], "{eol:?}");
            assert!(rows[1].1.as_ref().unwrap_err().contains("column y"));
        }
        // Mixed endings and empty lines (which the reader skips: lines 3, 5 and 6).
        let mixed = "x,y,z,roll,pitch,yaw\r0.5,0.1,0.4,0,0,0\n\r\n0.5,0.1,0.4,0,0,0\n\r\r\
                     NaN,0,0,0,0,0\r";
        let rows = pose_rows_from(Path::new("p.csv"), mixed.as_bytes()).unwrap();
        let lines: Vec<u64> = rows.iter().map(|r| r.0).collect();
        assert_eq!(lines, [2, 4, 7]);
        let doc = Lines::of(b"a\rb\r\nc\nd");
        assert_eq!(
            [0, 1, 2, 3, 4, 5, 6, 7].map(|at| doc.line_of(at)),
            [1, 1, 2, 2, 2, 3, 3, 4]
        );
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
            // Mostly bytes that mean something to CSV.
            (
                any::<usize>(),
                prop_oneof![
                    Just(b'"'),
                    Just(b','),
                    Just(b'\n'),
                    Just(b'\r'),
                    Just(b'e'),
                    any::<u8>()
                ]
            )
                .prop_map(|(at, byte)| Mutation::Insert { at, byte }),
            (any::<usize>(), 1usize..8).prop_map(|(at, len)| Mutation::Delete { at, len }),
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

    /// Cases per run: `PROPTEST_CASES` when set, else 10 000 (about a second).
    fn cases() -> u32 {
        std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(10_000)
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(cases()))]

        /// Byte mutations (flip, truncate, insert, delete) of a valid pose CSV give rows (each
        /// a pose or a reason, on a line of the file) or an error naming the file, never a
        /// panic. The long run: `PROPTEST_CASES=1000000 cargo test --release -p unbolt
        /// --bin unbolt pose_csv_mutations`.
        #[test]
        fn pose_csv_mutations_never_panic(edits in proptest::collection::vec(mutation(), 1..5)) {
            let mut bytes = VALID.as_bytes().to_vec();
            for e in &edits {
                apply(&mut bytes, e);
            }
            let lines = bytes.iter().filter(|&&b| b == b'\n' || b == b'\r').count() as u64 + 1;
            match pose_rows_from(Path::new("poses.csv"), &bytes[..]) {
                Ok(rows) => {
                    for (line, row) in rows {
                        proptest::prop_assert!((1..=lines).contains(&line), "line {}", line);
                        if let Err(reason) = row {
                            proptest::prop_assert_eq!(reason.lines().count(), 1, "{}", reason);
                        }
                    }
                }
                Err(e) => {
                    let msg = format!("{e:#}");
                    proptest::prop_assert!(msg.starts_with("poses.csv: "), "{}", msg);
                    proptest::prop_assert_eq!(msg.lines().count(), 1, "{}", msg);
                }
            }
        }
    }
}
