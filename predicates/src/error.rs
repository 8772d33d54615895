use std::path::PathBuf;

/// Errors of the predicates crate; each names the file, key, sample or epoch it concerns and
/// keeps the error it came from.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    // === Other crates ===
    /// The model contract: a card that does not read, weights that do not match it, and
    /// every out-of-range config value ([`unbolt_cards::Error::InvalidValue`], made by
    /// [`Error::invalid`]).
    #[error(transparent)]
    Cards(#[from] unbolt_cards::Error),
    /// Run directories and the model store.
    #[error(transparent)]
    Store(#[from] unbolt_store::Error),
    /// The dataset formats (a missing manifest, a corrupt file, a generator's failure).
    #[error(transparent)]
    Datasets(#[from] unbolt_datasets::Error),
    /// The pool's Delta table could not be read.
    #[error(transparent)]
    Lake(#[from] unbolt_lake::Error),

    // === Files and configs ===
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A configuration file does not parse, names an unknown key or holds a value of the
    /// wrong type.
    #[error("{}: {reason}", path.display())]
    ConfigSyntax {
        /// The configuration file.
        path: PathBuf,
        /// Where and what the parser said, on one line (`line 3, column 1: unknown field …`).
        reason: String,
    },
    /// A config, summary or card could not be written as TOML or JSON.
    #[error("serialising {what}: {source}")]
    Serialise {
        /// What was being written.
        what: &'static str,
        /// The serialiser's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A dataset that does not exist, named by a config that says how to generate it, while no
    /// generator was given.
    #[error(
        "{}: no dataset there; the config says how to generate it, but no generator was given",
        path.display()
    )]
    NoGenerator {
        /// The dataset directory.
        path: PathBuf,
    },

    // === Models and runs ===
    /// The model to continue from (`init_from`) cannot be used.
    #[error("init_from {}: {source}", path.display())]
    InitFrom {
        /// The model directory.
        path: PathBuf,
        /// Why not.
        source: Box<Error>,
    },
    /// Weights that do not fit the network's architecture.
    #[error("{}: weights do not fit the architecture: {reason}", path.display())]
    WeightsMismatch {
        /// The weights file.
        path: PathBuf,
        /// The missing tensors and the shape errors.
        reason: String,
    },
    /// burn could not read weights into the network.
    #[error("{}: loading weights: {source}", path.display())]
    LoadWeights {
        /// The weights file.
        path: PathBuf,
        /// burn's error.
        source: burn::store::SafetensorsStoreError,
    },
    /// The network's weights could not be exported.
    #[error("exporting {tensor}: {source}")]
    ExportWeights {
        /// The tensor (or `model.safetensors` as a whole).
        tensor: String,
        /// burn's or the safetensors writer's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A network tensor of another element type than the f32 the card promises.
    #[error("exporting {tensor}: it is {dtype}, expected f32")]
    WeightsDtype {
        /// The tensor.
        tensor: String,
        /// Its element type.
        dtype: String,
    },
    /// A network output that could not be read back from the device.
    #[error("reading a network output: {source}")]
    Output {
        /// burn's error.
        source: burn::tensor::DataError,
    },
    /// A checkpoint (model or optimiser state) that cannot be written or read.
    #[error("{}: checkpoint: {source}", path.display())]
    Checkpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// burn's error.
        source: burn::store::RecordError,
    },
    /// A finished run's `summary.json` that does not read back.
    #[error("{}: {source}", path.display())]
    Summary {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        source: serde_json::Error,
    },
    /// A row of a run's `metrics.csv` that does not read back.
    #[error("{}: row {row}: {source}", path.display())]
    MetricsRow {
        /// The file.
        path: PathBuf,
        /// The row (1 = the first after the header).
        row: usize,
        /// The parser's error.
        source: std::num::ParseFloatError,
    },
    /// A run that finished without exporting a model.
    #[error("{}: the run exported no model", run_dir.display())]
    NoModel {
        /// The run directory.
        run_dir: PathBuf,
    },
    /// A model directory that is not what a command needs.
    #[error("{}: {reason}", path.display())]
    BadModelDir {
        /// The directory.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A held-out set that training data overlaps: its scores would not be held-out scores.
    #[error("{}: the gate's held-out set is trained on: {reason}", held_out.display())]
    HeldOutTrainedOn {
        /// The held-out dataset.
        held_out: PathBuf,
        /// How the training data overlaps it.
        reason: String,
    },
    /// An architecture without a head the code needs.
    #[error("the {network} architecture has no `{head}` head")]
    NoHead {
        /// `vision` or `force`.
        network: &'static str,
        /// The head's name.
        head: String,
    },

    // === Data and training ===
    /// A sample does not have the shape or values the network expects.
    #[error("sample {sample}: {reason}")]
    BadSample {
        /// Which sample (id or index).
        sample: String,
        /// What was expected and what was found.
        reason: String,
    },
    /// There is not enough data for what was asked.
    #[error("{what}: need at least {needed}, found {found}")]
    NotEnoughData {
        /// What was being counted.
        what: String,
        /// How many are needed.
        needed: usize,
        /// How many there are.
        found: usize,
    },
    /// The validation of an epoch panicked (on its own thread).
    #[error("the validation of epoch {epoch} panicked")]
    ValidationPanicked {
        /// The epoch.
        epoch: usize,
    },
    /// Training produced a non-finite loss.
    #[error("epoch {epoch}, batch {batch}: loss is {loss} (diverged); lower the learning rate")]
    Diverged {
        /// The epoch.
        epoch: usize,
        /// The batch within the epoch.
        batch: usize,
        /// The loss value.
        loss: f64,
    },
}

impl Error {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Error {
        let path = path.into();
        move |source| Error::Io { path, source }
    }

    /// An out-of-range value of a configuration not yet tied to a file: the contract's one
    /// config-error shape, `unbolt_cards::Error::InvalidValue { path, key, found, expected }`;
    /// [`Error::in_file`] names the file once it is known.
    pub fn invalid(
        key: impl Into<String>,
        found: impl std::fmt::Display,
        expected: impl Into<String>,
    ) -> Error {
        Error::Cards(unbolt_cards::Error::invalid(key, found, expected))
    }

    /// The same error, naming `file` where an out-of-range value named none.
    pub fn in_file(self, file: impl Into<PathBuf>) -> Error {
        match self {
            Error::Cards(e) => Error::Cards(e.in_file(file)),
            other => other,
        }
    }

    /// A serialisation error of `what`.
    pub(crate) fn serialise<E: std::error::Error + Send + Sync + 'static>(
        what: &'static str,
    ) -> impl FnOnce(E) -> Error {
        move |source| Error::Serialise {
            what,
            source: Box::new(source),
        }
    }
}

/// Result with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
