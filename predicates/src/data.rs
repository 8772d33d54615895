//! Opening (or first generating) the dataset a config names, and cutting it into splits.

use unbolt_datasets::{DatasetSample, GenSpec, Generator, Manifest, SampleSet, Split};

use crate::config::DataConfig;
use crate::error::{Error, Result};

/// Train, validation and test views of a dataset.
#[derive(Debug, Clone)]
pub(crate) struct Splits<S> {
    /// Training samples (the first `train_samples` if set).
    pub train: SampleSet<S>,
    /// Validation samples: threshold calibration, residual covariances.
    pub val: SampleSet<S>,
    /// Test samples: the reported metrics.
    pub test: SampleSet<S>,
}

/// Opens the samples of kind `S` of `cfg.dataset`, generating the dataset first with
/// `cfg.generate` and `generator` if it does not exist yet (or completing it if an interrupted
/// run left it short).
pub(crate) fn open_dataset<S: DatasetSample>(
    cfg: &DataConfig,
    generator: Option<&dyn Generator>,
) -> Result<SampleSet<S>> {
    // A dataset the config generates is made when missing, and completed when a killed run
    // left fewer samples than the config asks for (the generator resumes it); any other
    // dataset in its place is used as it is.
    let incomplete = |spec: &GenSpec| {
        Manifest::read(&cfg.dataset).is_ok_and(|m| {
            spec.kinds
                .kinds()
                .iter()
                .any(|&k| m.next_index(k, spec.distribution, spec.seed) < spec.samples)
        })
    };
    if let Some(spec) = &cfg.generate
        && (!Manifest::exists(&cfg.dataset) || incomplete(spec))
    {
        let generator = generator.ok_or_else(|| Error::NoGenerator {
            path: cfg.dataset.clone(),
        })?;
        tracing::info!(dataset = %cfg.dataset.display(), samples = spec.samples, "generating");
        match generator.generate(&cfg.dataset, spec, &|_| {}) {
            Ok(_) => {}
            Err(unbolt_datasets::Error::Exists { .. }) => tracing::warn!(
                dataset = %cfg.dataset.display(),
                "holds fewer samples than [data.generate] asks for, from another request; \
                 using it as it is"
            ),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(SampleSet::<S>::open(&cfg.dataset)?)
}

/// Cuts a set into its splits, truncated as `cfg` asks.
pub(crate) fn splits<S: DatasetSample>(set: &SampleSet<S>, cfg: &DataConfig) -> Splits<S> {
    let cut = |split: Split, n: usize| {
        let s = set.split(split);
        if n > 0 { s.take(n) } else { s }
    };
    Splits {
        train: cut(Split::Train, cfg.train_samples),
        val: cut(Split::Val, cfg.val_samples),
        test: cut(Split::Test, cfg.test_samples),
    }
}

/// A dataset view as a burn [`Dataset`](burn::data::dataset::Dataset), for burn's data loaders.
#[derive(Debug, Clone)]
pub struct BurnDataset<S>(pub SampleSet<S>);

impl<S: DatasetSample> burn::data::dataset::Dataset<S> for BurnDataset<S> {
    fn get(&self, index: usize) -> std::result::Result<S, burn::data::dataset::DatasetError> {
        self.0.get(index).ok_or_else(|| {
            burn::data::dataset::DatasetError::new(Error::NotEnoughData {
                what: "dataset index".into(),
                needed: index + 1,
                found: self.0.len(),
            })
        })
    }

    fn len(&self) -> usize {
        self.0.len()
    }
}
