//! Corrupt inputs to every kind of file the binary reads — dataset Parquet files and
//! manifests, model cards and weights, TOML configs, pose CSVs — each through the subcommand
//! that reads it. Every case must be refused with a non-zero exit, without a panic, with one
//! `error:` line that names the file and, where the format has one, the place (row, line and
//! column, key, column name), and without changing any file that existed before the run.
//! Fixtures are made inside each test (smoke-size `unbolt gen` and training, or written
//! directly).

// The helpers outside `#[test]` functions read what the binary wrote: a panic is the failure.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, Float32Array, Float64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::common::{ok, path, text, unbolt};

/// Every file under `roots` with its bytes (a missing root has none).
fn snapshot(roots: &[impl AsRef<Path>]) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        let Ok(entries) = fs::read_dir(dir) else {
            if dir.is_file() {
                out.insert(dir.to_path_buf(), fs::read(dir).unwrap());
            }
            return;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.insert(p.clone(), fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    for r in roots {
        walk(r.as_ref(), &mut out);
    }
    out
}

/// Copies the directory `from` to `to` (files only, one level of subdirectories and more).
fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            fs::copy(e.path(), target).unwrap();
        }
    }
}

/// Asserts that a run was refused cleanly: non-zero exit, no panic, exactly one `error:` line,
/// which contains every string of `names`. Returns that line.
fn refused(out: &Output, case: &str, names: &[&str]) -> String {
    let stderr = text(&out.stderr);
    assert!(
        !out.status.success(),
        "{case}: accepted\nstdout:\n{}\nstderr:\n{stderr}",
        text(&out.stdout)
    );
    assert!(!stderr.contains("panicked"), "{case}: panicked\n{stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "{case}: one error line expected\n{stderr}");
    for name in names {
        assert!(
            errors[0].contains(name),
            "{case}: the error does not name {name:?}: {}",
            errors[0]
        );
    }
    // Each cause once: the last one is not repeated from a wrapper that quoted it already.
    let last = errors[0].rsplit(": ").next().unwrap_or_default();
    assert!(
        last.len() < 8 || errors[0].matches(last).count() == 1,
        "{case}: a cause is repeated: {}",
        errors[0]
    );
    eprintln!("{case}: {}", errors[0]);
    errors[0].to_string()
}

/// Runs `args`, asserts that it is refused naming `names`, and that nothing under `keep`
/// changed. Returns the error line.
fn refused_unchanged(
    args: &[&str],
    keep: &[impl AsRef<Path>],
    case: &str,
    names: &[&str],
) -> String {
    let before = snapshot(keep);
    let out = unbolt(args);
    let line = refused(&out, case, names);
    let after = snapshot(keep);
    assert!(
        before == after,
        "{case}: files changed: {:?}",
        before
            .keys()
            .chain(after.keys())
            .filter(|k| before.get(*k) != after.get(*k))
            .collect::<Vec<_>>()
    );
    line
}

/// A seeded sequence (an LCG), so that every mutation is reproducible.
struct Lcg(u64);

impl Lcg {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 33) % n as u64) as usize
    }
}

/// Rewrites the manifest entry of `file` so that its size and hash match the file as it is on
/// disk: the manifest then vouches for the damage and the reader behind the hash check meets it.
fn reseal(dataset: &Path, file: &str) {
    let manifest = dataset.join("manifest.json");
    let mut m: serde_json::Value = serde_json::from_slice(&fs::read(&manifest).unwrap()).unwrap();
    let bytes = fs::read(dataset.join(file)).unwrap();
    for f in m["files"].as_array_mut().unwrap() {
        if f["path"] == file {
            f["bytes"] = serde_json::json!(bytes.len());
            f["sha256"] = serde_json::json!(unbolt_store::sha256_hex(&bytes));
        }
    }
    fs::write(&manifest, serde_json::to_vec_pretty(&m).unwrap()).unwrap();
}

/// Reads a Parquet file's rows as one batch, with the file's schema metadata (its kind).
fn read_parquet(file: &Path) -> RecordBatch {
    let builder = ParquetRecordBatchReaderBuilder::try_new(fs::File::open(file).unwrap()).unwrap();
    let schema = Arc::clone(builder.schema());
    let batches: Vec<RecordBatch> = builder.build().unwrap().map(|b| b.unwrap()).collect();
    let batch = arrow::compute::concat_batches(&batches[0].schema(), &batches).unwrap();
    batch.with_schema(schema).unwrap()
}

/// Writes `batch` as `file` (replacing it) and reseals its manifest entry.
fn write_parquet(dataset: &Path, file: &str, batch: &RecordBatch) {
    let mut bytes = Vec::new();
    let mut w = ArrowWriter::try_new(&mut bytes, batch.schema(), None).unwrap();
    w.write(batch).unwrap();
    w.close().unwrap();
    fs::write(dataset.join(file), bytes).unwrap();
    reseal(dataset, file);
}

/// `batch` with column `name` replaced by `array` (`None`: dropped), the schema's metadata
/// (the sample kind) kept.
fn with_column(batch: &RecordBatch, name: &str, array: Option<ArrayRef>) -> RecordBatch {
    let schema = batch.schema();
    let mut fields = Vec::new();
    let mut columns = Vec::new();
    for (f, c) in schema.fields().iter().zip(batch.columns()) {
        if f.name() != name {
            fields.push(f.as_ref().clone());
            columns.push(Arc::clone(c));
        } else if let Some(a) = &array {
            fields.push(Field::new(name, a.data_type().clone(), true));
            columns.push(Arc::clone(a));
        }
    }
    let schema = Schema::new_with_metadata(fields, schema.metadata().clone());
    RecordBatch::try_new(Arc::new(schema), columns).unwrap()
}

/// A float64 column of `batch` with row `row` set to `value`.
fn f64_column_with(batch: &RecordBatch, name: &str, row: usize, value: f64) -> ArrayRef {
    let col = batch
        .column_by_name(name)
        .unwrap()
        .as_any()
        .downcast_ref::<Float64Array>()
        .unwrap();
    Arc::new(Float64Array::from_iter_values(
        (0..col.len()).map(|i| if i == row { value } else { col.value(i) }),
    ))
}

/// A string column of `batch` with row `row` set to `value`.
fn string_column_with(batch: &RecordBatch, name: &str, row: usize, value: &str) -> ArrayRef {
    let col = batch
        .column_by_name(name)
        .unwrap()
        .as_any()
        .downcast_ref::<StringArray>()
        .unwrap();
    Arc::new(StringArray::from_iter_values(
        (0..col.len()).map(|i| if i == row { value } else { col.value(i) }),
    ))
}

/// A config file in `dir` whose data and models live under `dir` (`@` stands for `dir`).
fn write_config(dir: &Path, name: &str, body: &str) -> PathBuf {
    let file = dir.join(name);
    fs::write(&file, body.replace('@', path(dir))).unwrap();
    file
}

/// The smallest force network that trains end to end (seconds).
const FORCE: &str = r#"
name = "f"
[data]
dataset = "@/train-force"
[data.generate]
distribution = "lab"
kinds = "force"
samples = 40
seed = 2
force_steps = 60
[model]
pool = 3
lstm_hidden = 8
hidden = 8
[train]
epochs = 1
batch_size = 16
[export]
models = "@/models"
"#;

/// `unbolt gen` of a small force dataset: 6 traces in two files of 3.
fn gen_force(dir: &Path) {
    ok(&unbolt(&[
        "gen",
        "--distribution",
        "lab",
        "--kind",
        "force",
        "--samples",
        "6",
        "--seed",
        "4",
        "--force-steps",
        "60",
        "--rows-per-file",
        "3",
        "--out",
        path(dir),
    ]));
}

/// Trains the tiny force model of [`FORCE`] under `dir`; returns its model directory.
fn train_force(dir: &Path) -> PathBuf {
    let config = write_config(dir, "force.toml", FORCE);
    ok(&unbolt(&[
        "train",
        "force",
        "--config",
        path(&config),
        "--run-dir",
        path(&dir.join("runs/f")),
    ]));
    dir.join("models/force/v1")
}

/// A damaged dataset: the mutation applied to a fresh copy of the clean one.
type DatasetCase = (&'static str, Box<dyn Fn(&Path)>, Vec<&'static str>);

#[test]
fn corrupt_force_datasets_and_models_are_refused_naming_the_file_and_the_place() {
    let tmp = tempfile::tempdir().unwrap();
    let clean = tmp.path().join("clean");
    gen_force(&clean);
    let model = train_force(tmp.path());
    let output = tmp.path().join("predictions.csv");
    fs::write(&output, "written before\n").unwrap();
    let models = tmp.path().join("models");
    let first = "force-00001.parquet";

    // === Parquet files and manifests, read by `unbolt predict force` ===
    let mut cases: Vec<DatasetCase> = Vec::new();
    for len in [0usize, 4, 100, 1000] {
        cases.push((
            "parquet truncated",
            Box::new(move |d: &Path| {
                let b = fs::read(d.join(first)).unwrap();
                fs::write(d.join(first), &b[..len.min(b.len() - 1)]).unwrap();
            }),
            vec![first, "truncated"],
        ));
        cases.push((
            "parquet truncated, manifest resealed",
            Box::new(move |d: &Path| {
                let b = fs::read(d.join(first)).unwrap();
                fs::write(d.join(first), &b[..len.min(b.len() - 1)]).unwrap();
                reseal(d, first);
            }),
            vec![first],
        ));
    }
    for seed in 1..=4u64 {
        cases.push((
            "parquet bit flip",
            Box::new(move |d: &Path| {
                let mut b = fs::read(d.join(first)).unwrap();
                let at = Lcg(seed).below(b.len());
                b[at] ^= 1 << (seed % 8);
                fs::write(d.join(first), b).unwrap();
            }),
            vec![first, "hash mismatch"],
        ));
    }
    cases.push((
        "parquet column dropped",
        Box::new(move |d: &Path| {
            let b = read_parquet(&d.join(first));
            write_parquet(d, first, &with_column(&b, "dx_m", None));
        }),
        vec![first, "column `dx_m` is missing"],
    ));
    cases.push((
        "parquet column of the wrong type",
        Box::new(move |d: &Path| {
            let b = read_parquet(&d.join(first));
            let f32s: ArrayRef = Arc::new(Float32Array::from(vec![0.0f32; b.num_rows()]));
            write_parquet(d, first, &with_column(&b, "dy_m", Some(f32s)));
        }),
        vec![first, "column `dy_m` has type Float32"],
    ));
    cases.push((
        "parquet unexpected column",
        Box::new(move |d: &Path| {
            let b = read_parquet(&d.join(first));
            let extra = f64_column_with(&b, "dx_m", 0, 1.0);
            let mut fields: Vec<Field> = b
                .schema()
                .fields()
                .iter()
                .map(|f| f.as_ref().clone())
                .collect();
            fields.push(Field::new("dx_mm", DataType::Float64, false));
            let mut columns = b.columns().to_vec();
            columns.push(extra);
            let schema = Schema::new_with_metadata(fields, b.schema().metadata().clone());
            let b = RecordBatch::try_new(Arc::new(schema), columns).unwrap();
            write_parquet(d, first, &b);
        }),
        vec![first, "dx_mm"],
    ));
    cases.push((
        "parquet NaN label",
        Box::new(move |d: &Path| {
            let b = read_parquet(&d.join(first));
            let nan = f64_column_with(&b, "tilt_x_rad", 1, f64::NAN);
            write_parquet(d, first, &with_column(&b, "tilt_x_rad", Some(nan)));
        }),
        vec![first, "row 1", "tilt_x_rad", "NaN"],
    ));
    cases.push((
        "parquet unknown split",
        Box::new(move |d: &Path| {
            let b = read_parquet(&d.join(first));
            let split = string_column_with(&b, "split", 2, "trian");
            write_parquet(d, first, &with_column(&b, "split", Some(split)));
        }),
        vec![first, "row 2", "trian"],
    ));
    cases.push((
        "parquet unknown outcome",
        Box::new(move |d: &Path| {
            let b = read_parquet(&d.join(first));
            let outcome = string_column_with(&b, "outcome", 0, "exploded");
            write_parquet(d, first, &with_column(&b, "outcome", Some(outcome)));
        }),
        vec![first, "row 0", "exploded"],
    ));
    cases.push((
        "parquet rows other than the manifest's",
        Box::new(move |d: &Path| {
            let b = read_parquet(&d.join(first));
            write_parquet(d, first, &b.slice(0, 2));
        }),
        vec![first, "3 rows", "has 2"],
    ));
    cases.push((
        "parquet file missing",
        Box::new(move |d: &Path| fs::remove_file(d.join(first)).unwrap()),
        vec![first, "No such file"],
    ));
    let m = "manifest.json";
    for len in [0usize, 1, 200, 700] {
        cases.push((
            "manifest truncated",
            Box::new(move |d: &Path| {
                let b = fs::read(d.join(m)).unwrap();
                fs::write(d.join(m), &b[..len.min(b.len() - 2)]).unwrap();
            }),
            vec![m, "line", "column"],
        ));
    }
    let edit = |f: fn(&mut serde_json::Value)| -> Box<dyn Fn(&Path)> {
        Box::new(move |d: &Path| {
            let file = d.join("manifest.json");
            let mut v: serde_json::Value =
                serde_json::from_slice(&fs::read(&file).unwrap()).unwrap();
            f(&mut v);
            fs::write(&file, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
        })
    };
    cases.extend([
        (
            "manifest value of the wrong type",
            edit(|v| v["files"][0]["rows"] = serde_json::json!("3")),
            vec![m, "invalid type", "line", "column"],
        ),
        (
            "manifest unknown key in a file entry",
            edit(|v| v["files"][1]["rowz"] = serde_json::json!(3)),
            vec![m, "unknown field `rowz`", "line"],
        ),
        (
            "manifest unknown top-level key",
            edit(|v| v["revison"] = serde_json::json!(3)),
            vec![m, "unknown field `revison`", "line"],
        ),
        (
            "manifest missing key",
            edit(|v| {
                v["files"][0].as_object_mut().unwrap().remove("sha256");
            }),
            vec![m, "missing field `sha256`", "line"],
        ),
        (
            "manifest unknown format version",
            edit(|v| v["format_version"] = serde_json::json!(99)),
            vec![m, "format version 99"],
        ),
        (
            "manifest file path outside the dataset",
            edit(|v| v["files"][0]["path"] = serde_json::json!("../force-00001.parquet")),
            vec![m, "../force-00001.parquet"],
        ),
        (
            "manifest split counts that do not add up",
            edit(|v| v["files"][1]["splits"]["train"] = serde_json::json!(7)),
            vec![m, "force-00002.parquet", "split counts"],
        ),
        (
            "manifest hash that is not a hash",
            edit(|v| v["files"][1]["sha256"] = serde_json::json!("abc")),
            vec![m, "force-00002.parquet", "SHA-256"],
        ),
        (
            "manifest row count beyond memory",
            edit(|v| {
                let f = &mut v["files"][0];
                let other =
                    f["splits"]["val"].as_u64().unwrap() + f["splits"]["test"].as_u64().unwrap();
                f["rows"] = serde_json::json!(1_000_000_000_000_000u64);
                f["splits"]["train"] = serde_json::json!(1_000_000_000_000_000u64 - other);
            }),
            vec![
                "force-00001.parquet",
                "records 1000000000000000 rows, the file has 3",
            ],
        ),
        (
            "manifest unknown sample kind",
            edit(|v| v["files"][0]["kind"] = serde_json::json!("sonar")),
            vec![m, "sonar", "line"],
        ),
    ]);
    cases.push((
        "manifest not UTF-8 JSON",
        Box::new(move |d: &Path| fs::write(d.join(m), [0xff, 0xfe, b'{', 0x00]).unwrap()),
        vec![m, "line", "column"],
    ));
    let count = cases.len();
    for (k, (case, mutate, names)) in cases.into_iter().enumerate() {
        let data = tmp.path().join(format!("case-{k:02}"));
        copy_dir(&clean, &data);
        mutate(&data);
        let args = [
            "predict",
            "force",
            "--model",
            path(&model),
            "--data",
            path(&data),
            "--output",
            path(&output),
        ];
        refused_unchanged(&args, &[&data, &output, &models], case, &names);
    }
    eprintln!("dataset cases: {count}");

    // Bit flips behind a resealed manifest meet the Parquet decoder itself: whatever it makes
    // of them, no panic, and a refusal is one line naming the file.
    let mut refused_flips = 0;
    for seed in 1..=12u64 {
        let data = tmp.path().join(format!("flip-{seed:02}"));
        copy_dir(&clean, &data);
        let mut b = fs::read(data.join(first)).unwrap();
        let at = Lcg(seed * 7919).below(b.len());
        b[at] ^= 1 << (seed % 8);
        fs::write(data.join(first), b).unwrap();
        reseal(&data, first);
        let before = snapshot(&[&output, &models]);
        let out = unbolt(&[
            "predict",
            "force",
            "--model",
            path(&model),
            "--data",
            path(&data),
            "--output",
            path(&tmp.path().join(format!("flip-{seed:02}.csv"))),
        ]);
        let stderr = text(&out.stderr);
        assert!(!stderr.contains("panicked"), "flip at {at}: {stderr}");
        if !out.status.success() {
            refused(&out, &format!("flip at byte {at}"), &[first]);
            refused_flips += 1;
        }
        assert!(before == snapshot(&[&output, &models]), "flip at {at}");
    }
    eprintln!("resealed bit flips refused: {refused_flips} of 12");

    // === Model cards and weights, read by `unbolt predict force` ===
    let card = "card.json";
    let weights = "model.safetensors";
    let card_edit = |f: fn(&mut serde_json::Value)| -> Box<dyn Fn(&Path)> {
        Box::new(move |d: &Path| {
            let file = d.join("card.json");
            let mut v: serde_json::Value =
                serde_json::from_slice(&fs::read(&file).unwrap()).unwrap();
            f(&mut v);
            fs::write(&file, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
        })
    };
    let mut model_cases: Vec<DatasetCase> = Vec::new();
    for len in [0usize, 1, 300, 2000] {
        model_cases.push((
            "card truncated",
            Box::new(move |d: &Path| {
                let b = fs::read(d.join(card)).unwrap();
                fs::write(d.join(card), &b[..len.min(b.len() - 2)]).unwrap();
            }),
            vec![card, "line", "column"],
        ));
    }
    model_cases.extend([
        (
            "card value of the wrong type",
            card_edit(|v| v["body"]["architecture"]["hidden"] = serde_json::json!("wide")),
            vec![card, "invalid type", "line", "column"],
        ),
        (
            "card unknown key",
            card_edit(|v| v["body"]["architecture"]["hiden"] = serde_json::json!(8)),
            vec![card, "unknown field `hiden`", "line"],
        ),
        (
            "card unknown header key",
            card_edit(|v| v["header"]["weights_sha"] = serde_json::json!("")),
            vec![card, "unknown field `weights_sha`", "line"],
        ),
        (
            "card missing kind",
            card_edit(|v| {
                v["header"].as_object_mut().unwrap().remove("kind");
            }),
            vec![card, "missing field `kind`", "line"],
        ),
        (
            "card of another family",
            card_edit(|v| v["header"]["kind"] = serde_json::json!("vision")),
            vec![card, "a vision model, expected a force model"],
        ),
        (
            "card of an older format",
            card_edit(|v| v["header"]["card_version"] = serde_json::json!(1)),
            vec![card, "card format unbolt-card v1"],
        ),
        (
            "card missing",
            Box::new(move |d: &Path| fs::remove_file(d.join(card)).unwrap()),
            vec![card, "No such file"],
        ),
        (
            "weights missing",
            Box::new(move |d: &Path| fs::remove_file(d.join(weights)).unwrap()),
            vec![weights, "No such file"],
        ),
    ]);
    for len in [0usize, 7, 100] {
        model_cases.push((
            "weights truncated",
            Box::new(move |d: &Path| {
                let b = fs::read(d.join(weights)).unwrap();
                fs::write(d.join(weights), &b[..len]).unwrap();
            }),
            vec![weights, "SHA-256"],
        ));
        model_cases.push((
            "weights truncated, card resealed",
            Box::new(move |d: &Path| {
                let b = fs::read(d.join(weights)).unwrap();
                fs::write(d.join(weights), &b[..len]).unwrap();
                reseal_weights(d);
            }),
            vec![weights],
        ));
    }
    model_cases.push((
        "weights bit flip",
        Box::new(move |d: &Path| {
            let mut b = fs::read(d.join(weights)).unwrap();
            let at = b.len() - 5;
            b[at] ^= 0x10;
            fs::write(d.join(weights), b).unwrap();
        }),
        vec![weights, "SHA-256", "differs from the card"],
    ));
    model_cases.push((
        "weights with a tensor of the wrong shape, card resealed",
        Box::new(move |d: &Path| {
            reshape_first_matrix(&d.join(weights));
            reseal_weights(d);
        }),
        vec![weights, "has shape", "the network expects"],
    ));
    model_cases.push((
        "weights with a tensor missing, card resealed",
        Box::new(move |d: &Path| {
            drop_first_tensor(&d.join(weights));
            reseal_weights(d);
        }),
        vec![weights, "no tensor"],
    ));
    let data = tmp.path().join("model-data");
    copy_dir(&clean, &data);
    let model_count = model_cases.len();
    for (k, (case, mutate, names)) in model_cases.into_iter().enumerate() {
        let dir = tmp.path().join(format!("model-{k:02}"));
        copy_dir(&model, &dir);
        mutate(&dir);
        let args = [
            "predict",
            "force",
            "--model",
            path(&dir),
            "--data",
            path(&data),
            "--output",
            path(&output),
        ];
        refused_unchanged(&args, &[&dir, &data, &output], case, &names);
    }
    eprintln!("model cases: {model_count}");
}

/// Rewrites the card's `weights_sha256` to the weights as they are on disk.
fn reseal_weights(model: &Path) {
    let file = model.join("card.json");
    let mut v: serde_json::Value = serde_json::from_slice(&fs::read(&file).unwrap()).unwrap();
    let sha = unbolt_store::sha256_hex(&fs::read(model.join("model.safetensors")).unwrap());
    v["header"]["weights_sha256"] = serde_json::json!(sha);
    fs::write(&file, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
}

/// The tensors of a safetensors file, by name: dtype, shape, bytes.
fn tensors(file: &Path) -> BTreeMap<String, (safetensors::Dtype, Vec<usize>, Vec<u8>)> {
    let bytes = fs::read(file).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    st.tensors()
        .into_iter()
        .map(|(name, view)| {
            (
                name,
                (view.dtype(), view.shape().to_vec(), view.data().to_vec()),
            )
        })
        .collect()
}

/// Writes tensors as a safetensors file.
fn write_tensors(file: &Path, t: &BTreeMap<String, (safetensors::Dtype, Vec<usize>, Vec<u8>)>) {
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = t
        .iter()
        .map(|(name, (dtype, shape, data))| {
            (
                name.clone(),
                safetensors::tensor::TensorView::new(*dtype, shape.clone(), data).unwrap(),
            )
        })
        .collect();
    fs::write(file, safetensors::serialize(views, None).unwrap()).unwrap();
}

/// Replaces the first 2-D tensor by one with a row fewer.
fn reshape_first_matrix(file: &Path) {
    let mut t = tensors(file);
    let (_, (dtype, shape, data)) = t
        .iter_mut()
        .find(|(_, (_, shape, _))| shape.len() == 2 && shape[0] > 1)
        .unwrap();
    let row_bytes = data.len() / shape[0];
    shape[0] -= 1;
    data.truncate(data.len() - row_bytes);
    let _ = dtype;
    write_tensors(file, &t);
}

/// Removes the first tensor (by name).
fn drop_first_tensor(file: &Path) {
    let mut t = tensors(file);
    let first = t.keys().next().unwrap().clone();
    t.remove(&first);
    write_tensors(file, &t);
}

/// A vision dataset that `unbolt gen` wrote, damaged, refused by `unbolt train vision`
/// before any training, with the models directory untouched.
#[test]
fn corrupt_vision_datasets_are_refused_before_training() {
    let tmp = tempfile::tempdir().unwrap();
    let clean = tmp.path().join("clean");
    ok(&unbolt(&[
        "gen",
        "--distribution",
        "line",
        "--kind",
        "vision",
        "--samples",
        "4",
        "--seed",
        "9",
        "--image-px",
        "32",
        "--rows-per-file",
        "2",
        "--out",
        path(&clean),
    ]));
    let models = tmp.path().join("models");
    fs::create_dir_all(models.join("vision")).unwrap();
    fs::write(models.join("vision/keep"), "written before").unwrap();
    let first = "vision-00001.parquet";
    let mut cases: Vec<DatasetCase> = vec![
        (
            "parquet truncated",
            Box::new(move |d: &Path| {
                let b = fs::read(d.join(first)).unwrap();
                fs::write(d.join(first), &b[..b.len() / 2]).unwrap();
            }),
            vec![first, "truncated"],
        ),
        (
            "parquet bit flip",
            Box::new(move |d: &Path| {
                let mut b = fs::read(d.join(first)).unwrap();
                let at = b.len() / 3;
                b[at] ^= 4;
                fs::write(d.join(first), b).unwrap();
            }),
            vec![first, "hash mismatch"],
        ),
        (
            "parquet image column dropped",
            Box::new(move |d: &Path| {
                let b = read_parquet(&d.join(first));
                write_parquet(d, first, &with_column(&b, "image_png", None));
            }),
            vec![first, "column `image_png` is missing"],
        ),
        (
            "parquet image width of the wrong type",
            Box::new(move |d: &Path| {
                let b = read_parquet(&d.join(first));
                let w: ArrayRef = Arc::new(StringArray::from(vec!["32"; b.num_rows()]));
                write_parquet(d, first, &with_column(&b, "image_width", Some(w)));
            }),
            vec![first, "column `image_width` has type Utf8"],
        ),
        (
            "parquet PNG bytes damaged",
            Box::new(move |d: &Path| {
                let b = read_parquet(&d.join(first));
                let col = b
                    .column_by_name("image_png")
                    .unwrap()
                    .as_any()
                    .downcast_ref::<arrow::array::BinaryArray>()
                    .unwrap();
                let pngs: Vec<Vec<u8>> = (0..col.len())
                    .map(|i| {
                        let mut png = col.value(i).to_vec();
                        if i == 1 {
                            let at = png.len() / 2;
                            png[at] ^= 0xff;
                        }
                        png
                    })
                    .collect();
                let a: ArrayRef =
                    Arc::new(arrow::array::BinaryArray::from_iter_values(pngs.iter()));
                write_parquet(d, first, &with_column(&b, "image_png", Some(a)));
            }),
            vec![first, "row 1", "image_png"],
        ),
        (
            "parquet label out of range",
            Box::new(move |d: &Path| {
                let b = read_parquet(&d.join(first));
                let col: ArrayRef = Arc::new(Float32Array::from(vec![1.5f32; b.num_rows()]));
                write_parquet(d, first, &with_column(&b, "rust_coverage", Some(col)));
            }),
            vec![first, "row 0", "rust_coverage"],
        ),
    ];
    cases.push((
        "a force file listed as vision",
        Box::new(move |d: &Path| {
            let force = d.parent().unwrap().join("force-src");
            gen_force(&force);
            fs::copy(force.join("force-00001.parquet"), d.join(first)).unwrap();
            reseal(d, first);
        }),
        vec![first, "expected a vision file"],
    ));
    for (k, (case, mutate, names)) in cases.into_iter().enumerate() {
        let data = tmp.path().join(format!("case-{k:02}"));
        copy_dir(&clean, &data);
        mutate(&data);
        let config = write_config(
            tmp.path(),
            &format!("vision-{k:02}.toml"),
            &format!(
                "name = \"v\"\n[data]\ndataset = \"{}\"\n[model]\nwidth = 0.35\nhidden = 8\n\
                 [train]\nepochs = 1\n[export]\nmodels = \"@/models\"\n",
                path(&data)
            ),
        );
        let run = tmp.path().join(format!("runs/{k:02}"));
        let args = [
            "train",
            "vision",
            "--config",
            path(&config),
            "--run-dir",
            path(&run),
        ];
        refused_unchanged(&args, &[&data, &models], case, &names);
    }
}

/// TOML configs of `train force`, `train kinn` and `run` with a typo, a wrong type or broken
/// syntax: one line naming the file, the line and column, and (for a typo) the key.
#[test]
fn corrupt_toml_configs_are_refused_naming_the_file_the_line_and_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let kinn = fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/kinn/sau-wbc.smoke.toml"
    ))
    .unwrap();
    let cases: Vec<(&str, &str, String, Vec<&str>)> = vec![
        (
            "train force: typo in a key",
            "force",
            FORCE.replace("lstm_hidden", "lstm_hiden"),
            vec!["unknown field `lstm_hiden`", "line 13, column 1"],
        ),
        (
            "train force: typo in a table",
            "force",
            FORCE.replace("[train]", "[trian]"),
            vec!["unknown field `trian`", "line"],
        ),
        (
            "train force: wrong type",
            "force",
            FORCE.replace("epochs = 1", "epochs = \"one\""),
            vec!["invalid type", "line 16, column 10"],
        ),
        (
            "train force: out of range",
            "force",
            FORCE.replace("batch_size = 16", "batch_size = 0"),
            vec!["batch_size"],
        ),
        (
            "train force: broken syntax",
            "force",
            FORCE.replace("[model]", "[model"),
            vec!["line 11"],
        ),
        (
            "train kinn: typo in a key",
            "kinn",
            kinn.replace("lr_final", "lr_fianl"),
            vec!["unknown field `lr_fianl`", "line"],
        ),
        (
            "train kinn: wrong type",
            "kinn",
            kinn.replace("epochs = 2", "epochs = 2.5"),
            vec!["invalid type", "line", "column"],
        ),
        (
            "train kinn: truncated",
            "kinn",
            kinn[..kinn.find("[model]").unwrap() + 4].to_string(),
            vec!["line", "column"],
        ),
        (
            "run: typo in a key",
            "run",
            "episodes = 1\nseeed = 2\n".to_string(),
            vec!["unknown field `seeed`", "line 2, column 1"],
        ),
        (
            "run: wrong type",
            "run",
            "episodes = \"two\"\n".to_string(),
            vec!["invalid type", "line 1, column 12"],
        ),
        (
            "run: a stray character",
            "run",
            "episodes = 1\n\u{fffd}\n".to_string(),
            vec!["line 2"],
        ),
    ];
    for (k, (case, verb, body, mut names)) in cases.into_iter().enumerate() {
        let dir = tmp.path().join(format!("case-{k:02}"));
        fs::create_dir_all(&dir).unwrap();
        let config = write_config(&dir, "config.toml", &body);
        let out_dir = dir.join("out");
        let models = dir.join("models");
        fs::create_dir_all(&out_dir).unwrap();
        fs::write(out_dir.join("keep"), "written before").unwrap();
        let args: Vec<&str> = match verb {
            "force" => vec![
                "train",
                "force",
                "--config",
                path(&config),
                "--run-dir",
                path(&out_dir),
            ],
            "kinn" => vec![
                "train",
                "kinn",
                "--config",
                path(&config),
                "--run-dir",
                path(&out_dir),
                "--models",
                path(&models),
            ],
            _ => vec!["run", "--config", path(&config), "--out", path(&out_dir)],
        };
        names.push("config.toml");
        refused_unchanged(&args, &[&dir], case, &names);
        assert!(!dir.join("models").exists(), "{case}");
        assert!(!dir.join("train-force").exists(), "{case}");
    }
}

/// Pose CSVs with NaN, a missing column, a non-number or a ragged row, read by `unbolt ik
/// --input`: one line naming the file and the line, the earlier output left as it was.
#[test]
fn corrupt_pose_csvs_are_refused_naming_the_file_and_the_line() {
    let tmp = tempfile::tempdir().unwrap();
    let output = tmp.path().join("out.csv");
    fs::write(&output, "written before\n").unwrap();
    let good = "0.5,0.1,0.4,3.14,0,0";
    let cases: Vec<(&str, Vec<u8>, Vec<&str>)> = vec![
        (
            "NaN",
            format!("x,y,z,roll,pitch,yaw\n{good}\n0.5,NaN,0.4,0,0,0\n").into_bytes(),
            vec![":3:", "column y", "not finite"],
        ),
        (
            "infinite",
            format!("x,y,z,roll,pitch,yaw\n{good}\n{good}\n0.5,0.1,inf,0,0,0\n").into_bytes(),
            vec![":4:", "column z"],
        ),
        (
            "missing column",
            format!("x,y,z,roll,pitch\n{good}\n").into_bytes(),
            vec!["lacks column \"yaw\""],
        ),
        ("empty file", Vec::new(), vec!["lacks column \"x\""]),
        (
            "not a number",
            b"x,y,z,roll,pitch,yaw\n0.5,0.1,0.4,0,zero,0\n".to_vec(),
            vec![":2:", "column pitch", "\"zero\""],
        ),
        (
            "short row",
            format!("x,y,z,roll,pitch,yaw\n{good}\n0.5,0.1\n").into_bytes(),
            vec![":3:", "column z"],
        ),
        (
            "not UTF-8",
            b"x,y,z,roll,pitch,yaw\n0.5,0.1,0.4,0,0,\xff\n".to_vec(),
            vec![":2:"],
        ),
        (
            "header name with a line break",
            b"x,y,z,roll,pitch,\"ya\nw\"\n0.5,0.1,0.4,0,0,0\n".to_vec(),
            vec!["lacks column \"yaw\"", "ya\\nw"],
        ),
        (
            "unterminated quote",
            format!("x,y,z,roll,pitch,yaw\n{good}\n\"0.5,0.1,0.4,0,0,0\n").into_bytes(),
            vec![":3:"],
        ),
    ];
    for (k, (case, bytes, names)) in cases.into_iter().enumerate() {
        let input = tmp.path().join(format!("poses-{k}.csv"));
        fs::write(&input, bytes).unwrap();
        let file = format!("poses-{k}.csv");
        let names: Vec<&str> = names.into_iter().chain([file.as_str()]).collect();
        let args = [
            "ik",
            "--robot",
            "sau",
            "--input",
            path(&input),
            "--output",
            path(&output),
        ];
        refused_unchanged(&args, &[&input, &output], case, &names);
    }
}

/// A KINN model's card and weights, damaged, and pose CSVs without their columns, refused by
/// `unbolt kinn solve` with its earlier output left as it was.
#[test]
fn corrupt_kinn_models_and_pose_csvs_are_refused_by_kinn_solve() {
    let tmp = tempfile::tempdir().unwrap();
    let smoke = fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/kinn/sau-wbc.smoke.toml"
    ))
    .unwrap();
    // The smallest training that publishes a model (its accuracy does not matter here).
    let tiny = smoke
        .replace("epochs = 2", "epochs = 1")
        .replace("steps_per_epoch = 40", "steps_per_epoch = 3")
        .replace("hidden = [64, 64]", "hidden = [16]")
        .replace("validation = 512", "validation = 16")
        .replace("normalisation_fit = 2048", "normalisation_fit = 256")
        .replace("pool = 4096", "pool = 512");
    let config = write_config(tmp.path(), "kinn.toml", &tiny);
    let models = tmp.path().join("models");
    let model = PathBuf::from(
        ok(&unbolt(&[
            "train",
            "kinn",
            "--config",
            path(&config),
            "--run-dir",
            path(&tmp.path().join("run")),
            "--models",
            path(&models),
        ]))
        .trim(),
    );
    let input = tmp.path().join("poses.csv");
    fs::write(&input, "x,y,z,roll,pitch,yaw\n0.7,0.1,0.5,3.14,0,0\n").unwrap();
    let output = tmp.path().join("solved.csv");
    fs::write(&output, "written before\n").unwrap();
    let (card, weights) = ("card.json", "model.safetensors");
    let card_edit = |f: fn(&mut serde_json::Value)| -> Box<dyn Fn(&Path)> {
        Box::new(move |d: &Path| {
            let file = d.join("card.json");
            let mut v: serde_json::Value =
                serde_json::from_slice(&fs::read(&file).unwrap()).unwrap();
            f(&mut v);
            fs::write(&file, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
        })
    };
    let cases: Vec<DatasetCase> = vec![
        (
            "card truncated",
            Box::new(move |d: &Path| {
                let b = fs::read(d.join(card)).unwrap();
                fs::write(d.join(card), &b[..b.len() / 2]).unwrap();
            }),
            vec![card, "line", "column"],
        ),
        (
            "card unknown key in the input section",
            card_edit(|v| v["body"]["input"]["wrist_centr"] = serde_json::json!(true)),
            vec![card, "unknown field `wrist_centr`", "line"],
        ),
        (
            "card unknown key in the normalisation",
            card_edit(|v| v["body"]["input"]["normalisation"]["mean"] = serde_json::json!([])),
            vec![card, "unknown field `mean`", "line"],
        ),
        (
            "card unknown scenario",
            card_edit(|v| v["body"]["scenario"] = serde_json::json!("sau-wcb")),
            vec![card, "sau-wcb", "line"],
        ),
        (
            "card normalisation of the wrong length",
            card_edit(|v| {
                v["body"]["input"]["normalisation"]["scale"]
                    .as_array_mut()
                    .unwrap()
                    .pop();
            }),
            vec![card, "offsets", "12 scales"],
        ),
        (
            "weights bit flip",
            Box::new(move |d: &Path| {
                let mut b = fs::read(d.join(weights)).unwrap();
                let at = b.len() / 2;
                b[at] ^= 1;
                fs::write(d.join(weights), b).unwrap();
            }),
            vec![weights, "SHA-256"],
        ),
        (
            "weights truncated, card resealed",
            Box::new(move |d: &Path| {
                let b = fs::read(d.join(weights)).unwrap();
                fs::write(d.join(weights), &b[..b.len() / 2]).unwrap();
                reseal_weights(d);
            }),
            vec![weights],
        ),
        (
            "weights with a tensor of the wrong shape, card resealed",
            Box::new(move |d: &Path| {
                reshape_first_matrix(&d.join(weights));
                reseal_weights(d);
            }),
            vec![weights, "shape"],
        ),
        (
            "weights with a tensor missing, card resealed",
            Box::new(move |d: &Path| {
                drop_first_tensor(&d.join(weights));
                reseal_weights(d);
            }),
            vec![weights],
        ),
    ];
    let count = cases.len();
    for (k, (case, mutate, names)) in cases.into_iter().enumerate() {
        let dir = tmp.path().join(format!("model-{k:02}"));
        copy_dir(&model, &dir);
        mutate(&dir);
        let args = [
            "kinn",
            "solve",
            "--model",
            path(&dir),
            "--input",
            path(&input),
            "--output",
            path(&output),
        ];
        refused_unchanged(&args, &[&dir, &input, &output, &models], case, &names);
    }
    eprintln!("kinn model cases: {count}");
    for (case, csv, names) in [
        (
            "csv missing column",
            "x,y,z,roll,yaw\n0.7,0.1,0.5,3.14,0\n",
            vec!["bad.csv", "lacks column \"pitch\""],
        ),
        ("csv empty", "", vec!["bad.csv", "lacks column \"x\""]),
    ] {
        let bad = tmp.path().join("bad.csv");
        fs::write(&bad, csv).unwrap();
        let args = [
            "kinn",
            "solve",
            "--model",
            path(&model),
            "--input",
            path(&bad),
            "--output",
            path(&output),
        ];
        refused_unchanged(&args, &[&bad, &output, &models], case, &names);
    }
}

/// CRC-32 (IEEE), as MCAP's CRC fields use it.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// An episode log whose summary section is dropped from the footer, and one whose schemas
/// claim another encoding (the summary's CRC made to match, so the damage gets past the CRC
/// checks to the schema check): `relabel` refuses each naming the file and what is wrong, and
/// the pool is not created.
#[test]
fn episode_logs_without_a_summary_or_with_a_foreign_schema_encoding_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    ok(&unbolt(&[
        "run",
        "--episodes",
        "1",
        "--seed",
        "3",
        "--out",
        path(&run),
    ]));
    let bytes = fs::read(run.join("episode-0000.mcap")).unwrap();
    // The footer record: opcode, length, summary start, summary offset start, summary CRC;
    // then the 8-byte magic.
    let footer = bytes.len() - 8 - (1 + 8 + 20);
    assert_eq!(bytes[footer], 0x02, "the footer opcode");
    let field = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
    let summary_start = field(footer + 9);
    assert!(summary_start > 0 && summary_start < footer);

    let mut no_summary = bytes.clone();
    no_summary[footer + 9..footer + 29].fill(0);

    let mut foreign = bytes.clone();
    let needle = b"jsonschema";
    let mut replaced = 0;
    let mut at = summary_start;
    while let Some(i) = foreign[at..footer]
        .windows(needle.len())
        .position(|w| w == needle)
    {
        foreign[at + i + needle.len() - 1] = b'b';
        at += i + needle.len();
        replaced += 1;
    }
    assert!(replaced > 0, "no schema record in the summary");
    let crc = crc32(&foreign[summary_start..footer + 25]);
    foreign[footer + 25..footer + 29].copy_from_slice(&crc.to_le_bytes());

    for (case, damaged, needles) in [
        ("no summary", no_summary, vec!["summary"]),
        ("foreign schema encoding", foreign, vec!["jsonschemb"]),
    ] {
        let logs = tmp.path().join(case.replace(' ', "-"));
        fs::create_dir_all(&logs).unwrap();
        fs::write(logs.join("episode-0000.mcap"), &damaged).unwrap();
        let pool = tmp.path().join("pool");
        let out = unbolt(&["relabel", "--logs", path(&logs), "--pool", path(&pool)]);
        let mut names = vec!["episode-0000.mcap"];
        names.extend(needles);
        refused(&out, case, &names);
        assert!(!pool.join("manifest.json").exists(), "{case}");
    }
}
