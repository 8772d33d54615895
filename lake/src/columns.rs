//! The table's columns and the conversion of the dataset format's rows to and from them.
//!
//! One row per sample, plus one `episode` row per consumed episode (so that an episode which
//! gave no sample is still recorded as consumed, in the same commit as its samples):
//!
//! | column | type | |
//! |---|---|---|
//! | `kind` | string | `vision`, `force` or `episode` |
//! | `episode_sha256`, `run`, `episode_file` | string | the log the row came from |
//! | `sample_id`, `split` | string | null on `episode` rows |
//! | `rule`, `sequence`, `log_time_ns`, `model_family`, `model_version`, `model_sha256`, `original`, `verified` | string / long | the row's provenance (as in the directory pool's provenance Parquet) |
//! | `episode_rows_json` | string | on `episode` rows: the rows it gave, per rule |
//! | `vision`, `force` | struct | the sample in the dataset format's columns; null on other kinds |
//!
//! Delta has no unsigned or fixed-size-list types: the dataset's `UInt32`/`UInt64` columns are
//! stored as `long` and the wrench's fixed-size lists as lists, cast back on reading.

use std::sync::Arc;

use arrow::array::{Array, ArrayRef, RecordBatch, StructArray};
use arrow::compute::cast;
use arrow::datatypes::{DataType, Field, Fields, Schema, SchemaRef};
use delta_kernel::engine::arrow_conversion::{TryFromArrow, TryFromKernel};
use delta_kernel::schema::StructType;
use unbolt_datasets::{SampleKind, force_schema, vision_schema};

fn schema_of(kind: SampleKind) -> SchemaRef {
    match kind {
        SampleKind::Vision => vision_schema(),
        SampleKind::Force => force_schema(),
    }
}

/// Columns every row has, before the two sample structs.
pub(crate) const ROW_COLUMNS: [&str; 15] = [
    "kind",
    "episode_sha256",
    "run",
    "episode_file",
    "sample_id",
    "split",
    "rule",
    "sequence",
    "log_time_ns",
    "model_family",
    "model_version",
    "model_sha256",
    "original",
    "verified",
    "episode_rows_json",
];

/// `kind` of the row recording a consumed episode.
pub const EPISODE_KIND: &str = "episode";

fn delta_type(dt: &DataType) -> DataType {
    match dt {
        DataType::UInt64 | DataType::UInt32 => DataType::Int64,
        DataType::UInt16 | DataType::UInt8 => DataType::Int32,
        DataType::FixedSizeList(item, _) | DataType::List(item) => {
            DataType::List(Arc::new(delta_field(item)))
        }
        DataType::Struct(fields) => {
            DataType::Struct(fields.iter().map(|f| delta_field(f)).collect())
        }
        other => other.clone(),
    }
}

fn delta_field(f: &Field) -> Field {
    Field::new(f.name(), delta_type(f.data_type()), true)
}

/// The sample struct of `kind` as stored.
fn sample_struct(kind: SampleKind) -> DataType {
    DataType::Struct(
        schema_of(kind)
            .fields()
            .iter()
            .map(|f| delta_field(f))
            .collect(),
    )
}

/// The table's schema, as the kernel declares it.
pub(crate) fn kernel_schema() -> Result<StructType, String> {
    let mut fields: Vec<Field> = ROW_COLUMNS
        .iter()
        .map(|&name| {
            let dt = match name {
                "sequence" | "log_time_ns" => DataType::Int64,
                _ => DataType::Utf8,
            };
            Field::new(name, dt, !matches!(name, "kind" | "episode_sha256"))
        })
        .collect();
    fields.push(Field::new(
        "vision",
        sample_struct(SampleKind::Vision),
        true,
    ));
    fields.push(Field::new("force", sample_struct(SampleKind::Force), true));
    StructType::try_from_arrow(&Schema::new(fields)).map_err(|e| e.to_string())
}

/// The table's schema in Arrow, exactly as the kernel reads it back (list element names and
/// all), so written batches match it.
pub(crate) fn arrow_schema() -> Result<SchemaRef, String> {
    let kernel = kernel_schema()?;
    Ok(Arc::new(
        Schema::try_from_kernel(&kernel).map_err(|e| e.to_string())?,
    ))
}

/// Casts each column of `columns` to the field of `fields` at its position.
fn cast_all(columns: &[ArrayRef], fields: &Fields) -> Result<Vec<ArrayRef>, String> {
    if columns.len() != fields.len() {
        return Err(format!(
            "{} columns where {} were expected",
            columns.len(),
            fields.len()
        ));
    }
    columns
        .iter()
        .zip(fields.iter())
        .map(|(c, f)| cast(c, f.data_type()).map_err(|e| format!("column `{}`: {e}", f.name())))
        .collect()
}

/// The dataset-format batch of one kind as the table's struct column of that kind.
pub(crate) fn to_struct(batch: &RecordBatch, target: &DataType) -> Result<ArrayRef, String> {
    let DataType::Struct(fields) = target else {
        return Err(format!("{target} is not a struct"));
    };
    let columns = cast_all(batch.columns(), fields)?;
    let array = StructArray::try_new(fields.clone(), columns, None).map_err(|e| e.to_string())?;
    Ok(Arc::new(array))
}

/// The table's struct column of `kind` (rows all non-null) back as a dataset-format batch.
pub(crate) fn from_struct(column: &StructArray, kind: SampleKind) -> Result<RecordBatch, String> {
    if column.null_count() > 0 {
        return Err(format!(
            "{} rows of kind `{}` have no `{}` columns",
            column.null_count(),
            kind.name(),
            kind.name()
        ));
    }
    let schema = schema_of(kind);
    let columns = cast_all(column.columns(), schema.fields())?;
    RecordBatch::try_new(schema, columns).map_err(|e| e.to_string())
}
