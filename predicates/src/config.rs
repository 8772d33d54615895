//! Experiment configs (`experiments/predicates/*.toml`), parsed into our own
//! `#[serde(default, deny_unknown_fields)]` structs: a typo is an error naming the file and
//! the key.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use unbolt_datasets::GenSpec;

use unbolt_cards::{BlockSpec, MOBILENET_V3_SMALL};

use crate::calibration::PrecisionBound;
use crate::error::{Error, Result};

/// Where the training data comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// Dataset directory (`data/<name>`).
    pub dataset: PathBuf,
    /// If set and the dataset does not exist yet, generate it with this spec first.
    pub generate: Option<GenSpec>,
    /// Use only the first n training samples (0: all).
    pub train_samples: usize,
    /// Use only the first n validation samples (0: all).
    pub val_samples: usize,
    /// Use only the first n test samples (0: all).
    pub test_samples: usize,
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            dataset: PathBuf::from("data/predicates-lab"),
            generate: None,
            train_samples: 0,
            val_samples: 0,
            test_samples: 0,
        }
    }
}

/// The optimiser's update rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Optimiser {
    /// Adam; `weight_decay` is coupled L2 added to the gradient.
    #[default]
    Adam,
    /// AdamW: `weight_decay` is decoupled, applied to the weights apart from the adaptive step
    /// (the usual choice for fine-tuning a trained network).
    Adamw,
}

/// Optimiser and schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimConfig {
    /// `adam` or `adamw`.
    pub optimiser: Optimiser,
    /// Seed of the weight initialisation and of the batch order.
    pub seed: u64,
    /// Epochs (passes over the training samples).
    pub epochs: usize,
    /// Samples per step.
    pub batch_size: usize,
    /// Peak learning rate (Adam).
    pub lr: f64,
    /// Final learning rate of the cosine schedule.
    pub lr_min: f64,
    /// Epochs of linear warm-up from `lr_min` to `lr`.
    pub warmup_epochs: usize,
    /// Weight decay: coupled L2 for `adam`, decoupled for `adamw` (0 disables).
    pub weight_decay: f64,
    /// Clip the gradient norm to this value (0 disables).
    pub grad_clip: f64,
}

impl Default for OptimConfig {
    fn default() -> Self {
        Self {
            optimiser: Optimiser::Adam,
            seed: 7,
            epochs: 30,
            batch_size: 32,
            lr: 2e-3,
            lr_min: 5e-5,
            warmup_epochs: 1,
            weight_decay: 0.0,
            grad_clip: 0.0,
        }
    }
}

impl OptimConfig {
    /// The learning rate at `progress` ∈ [0, epochs) epochs (fractional within an epoch):
    /// linear warm-up, then cosine decay to `lr_min`.
    pub fn lr_at(&self, progress: f64) -> f64 {
        let warm = self.warmup_epochs as f64;
        if progress < warm {
            return self.lr_min + (self.lr - self.lr_min) * progress / warm;
        }
        let span = (self.epochs as f64 - warm).max(1e-9);
        let t = ((progress - warm) / span).clamp(0.0, 1.0);
        self.lr_min + 0.5 * (self.lr - self.lr_min) * (1.0 + (std::f64::consts::PI * t).cos())
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if self.epochs == 0 {
            return Err(Error::invalid("train.epochs", 0, "at least 1"));
        }
        if self.batch_size == 0 {
            return Err(Error::invalid("train.batch_size", 0, "at least 1"));
        }
        let lr_ok =
            self.lr > 0.0 && self.lr.is_finite() && self.lr_min >= 0.0 && self.lr_min <= self.lr;
        if !lr_ok {
            return Err(Error::invalid(
                "train.lr",
                format!("{} (lr_min {})", self.lr, self.lr_min),
                "0 ≤ lr_min ≤ lr and a finite lr > 0",
            ));
        }
        for (key, value) in [
            ("train.weight_decay", self.weight_decay),
            ("train.grad_clip", self.grad_clip),
        ] {
            if value.is_nan() || value < 0.0 {
                return Err(Error::invalid(key, value, "≥ 0 (0 disables it)"));
            }
        }
        Ok(())
    }
}

/// Where the trained model goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportConfig {
    /// Model store root (`models`).
    pub models: PathBuf,
    /// Family name (empty: `vision` or `force`, after the network).
    pub family: String,
    /// Mark the new version as `current`.
    pub promote: bool,
}

impl Default for ExportConfig {
    fn default() -> Self {
        Self {
            models: PathBuf::from("models"),
            family: String::new(),
            promote: true,
        }
    }
}

impl ExportConfig {
    /// The family, `default` if none was configured.
    pub fn family_or<'a>(&'a self, default: &'a str) -> &'a str {
        if self.family.is_empty() {
            default
        } else {
            &self.family
        }
    }
}

/// What the vision network sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VisionInput {
    /// RGB-D when the training samples have depth images, RGB otherwise.
    #[default]
    Auto,
    /// RGB-D: the colour image and the depth image (4 channels); a training sample without
    /// depth is an error.
    Rgbd,
    /// The colour image alone (3 channels), depth ignored: what depth buys is the difference.
    Rgb,
}

/// Vision architecture choices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisionModelConfig {
    /// `auto`, `rgbd` or `rgb`.
    pub input: VisionInput,
    /// Network input side (px); the image is box-downsampled to it (0: the image size).
    pub input_size: usize,
    /// Width multiplier of the channel counts.
    pub width: f64,
    /// Shared hidden layer width before the heads.
    pub hidden: usize,
    /// Append x/y coordinate channels to the image.
    pub coord_channels: bool,
    /// Block table (default: MobileNetV3-Small).
    pub blocks: Vec<BlockSpec>,
}

impl Default for VisionModelConfig {
    fn default() -> Self {
        Self {
            input: VisionInput::Auto,
            input_size: 0,
            width: 0.5,
            hidden: 256,
            coord_channels: true,
            blocks: MOBILENET_V3_SMALL.to_vec(),
        }
    }
}

/// Weights of the vision losses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisionLossConfig {
    /// Position (MSE on normalised x, y, z).
    pub position: f64,
    /// Orientation (MSE on normalised tilts and the yaw's cos/sin).
    pub orientation: f64,
    /// Screw class (cross-entropy).
    pub class: f64,
    /// Rust level (cross-entropy).
    pub rust: f64,
    /// Obstacle, alignment and pattern (binary cross-entropy each).
    pub flags: f64,
}

impl Default for VisionLossConfig {
    fn default() -> Self {
        Self {
            position: 1.0,
            orientation: 1.0,
            class: 0.5,
            rust: 0.5,
            flags: 0.5,
        }
    }
}

/// Training-time augmentation of the vision network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisionAugmentConfig {
    /// Mirror images left–right and top–bottom at random (seeded per sample and epoch), with
    /// the pose labels mirrored exactly: every head shape is mirror-symmetric and the camera's
    /// principal point is the image centre, so a mirrored image is the image of the mirrored
    /// scene.
    pub flips: bool,
    /// Brightness: every colour channel's gain varies by up to ± this fraction (0 disables).
    pub brightness: f64,
    /// Contrast about the image's mean varies by up to ± this fraction.
    pub contrast: f64,
    /// Colour balance: each channel's gain varies by up to ± this fraction more.
    pub colour: f64,
    /// Gamma: intensities are raised to exp(u), u uniform within ± this.
    pub gamma: f64,
    /// Additive Gaussian sensor noise with a standard deviation up to this, in [0, 1]
    /// intensity units.
    pub noise_std: f64,
    /// Gaussian blur (defocus, motion) with σ uniform up to this many pixels of the dataset's
    /// image (0 disables).
    pub blur_max_px: f64,
}

impl Default for VisionAugmentConfig {
    fn default() -> Self {
        Self {
            flips: true,
            brightness: 0.25,
            contrast: 0.25,
            colour: 0.05,
            gamma: 0.2,
            noise_std: 0.02,
            blur_max_px: 1.0,
        }
    }
}

impl VisionAugmentConfig {
    /// No augmentation at all.
    pub fn off() -> Self {
        Self {
            flips: false,
            brightness: 0.0,
            contrast: 0.0,
            colour: 0.0,
            gamma: 0.0,
            noise_std: 0.0,
            blur_max_px: 0.0,
        }
    }

    fn validate(&self) -> Result<()> {
        for (key, value, max) in [
            ("augment.brightness", self.brightness, 1.0),
            ("augment.contrast", self.contrast, 1.0),
            ("augment.colour", self.colour, 1.0),
            ("augment.gamma", self.gamma, 2.0),
            ("augment.noise_std", self.noise_std, 0.5),
            ("augment.blur_max_px", self.blur_max_px, 8.0),
        ] {
            if !(0.0..max).contains(&value) {
                return Err(Error::invalid(
                    key,
                    value,
                    format!("a value in [0, {max}) (0 disables it)"),
                ));
            }
        }
        Ok(())
    }
}

/// `unbolt train vision` config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisionConfig {
    /// Experiment name (used in run directory names).
    pub name: String,
    /// Training data.
    pub data: DataConfig,
    /// Architecture.
    pub model: VisionModelConfig,
    /// Loss weights.
    pub loss: VisionLossConfig,
    /// Augmentation.
    pub augment: VisionAugmentConfig,
    /// Optimiser.
    pub train: OptimConfig,
    /// How precision rules choose their τ on the validation split.
    pub thresholds: PrecisionBound,
    /// Export.
    pub export: ExportConfig,
    /// A previous model directory (`models/vision/v3`) to start from: incremental training.
    pub init_from: Option<PathBuf>,
}

impl Default for VisionConfig {
    fn default() -> Self {
        Self {
            name: "vision".into(),
            data: DataConfig::default(),
            model: VisionModelConfig::default(),
            loss: VisionLossConfig::default(),
            augment: VisionAugmentConfig::default(),
            train: OptimConfig::default(),
            thresholds: PrecisionBound::default(),
            export: ExportConfig::default(),
            init_from: None,
        }
    }
}

/// Force architecture choices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForceModelConfig {
    /// Raw wrench samples averaged into one LSTM step.
    pub pool: usize,
    /// LSTM hidden width.
    pub lstm_hidden: usize,
    /// ReLU layer width after the LSTM.
    pub hidden: usize,
}

impl Default for ForceModelConfig {
    fn default() -> Self {
        Self {
            pool: 3,
            lstm_hidden: 64,
            hidden: 64,
        }
    }
}

/// Weights of the force losses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForceLossConfig {
    /// Misalignment pose (MSE on normalised components).
    pub pose: f64,
    /// Clamped and screw-out (binary cross-entropy each).
    pub flags: f64,
}

impl Default for ForceLossConfig {
    fn default() -> Self {
        Self {
            pose: 1.0,
            flags: 0.5,
        }
    }
}

/// `unbolt train force` config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForceConfig {
    /// Experiment name.
    pub name: String,
    /// Training data.
    pub data: DataConfig,
    /// Architecture.
    pub model: ForceModelConfig,
    /// Loss weights.
    pub loss: ForceLossConfig,
    /// Optimiser.
    pub train: OptimConfig,
    /// How precision rules choose their τ on the validation split.
    pub thresholds: PrecisionBound,
    /// Export.
    pub export: ExportConfig,
    /// A previous model directory (`models/force/v2`) to start from: incremental training.
    pub init_from: Option<PathBuf>,
}

impl Default for ForceConfig {
    fn default() -> Self {
        Self {
            name: "force".into(),
            data: DataConfig::default(),
            model: ForceModelConfig::default(),
            loss: ForceLossConfig::default(),
            train: OptimConfig::default(),
            thresholds: PrecisionBound::default(),
            export: ExportConfig::default(),
            init_from: None,
        }
    }
}

/// A config that can be read from TOML and written back (resolved) into a run directory.
pub trait ExperimentConfig: Serialize + for<'de> Deserialize<'de> + Sized {
    /// Checks the values the types do not constrain (errors name no file yet).
    fn validate(&self) -> Result<()>;

    /// Reads and validates a config file.
    fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(Error::io(path))?;
        Self::parse(&text, path)
    }

    /// Parses config text (`path` names it in errors).
    fn parse(text: &str, path: &Path) -> Result<Self> {
        let config: Self = toml::from_str(text).map_err(|e| Error::ConfigSyntax {
            path: path.to_path_buf(),
            reason: unbolt_store::describe_at(text, e.span(), e.message()),
        })?;
        config.validate().map_err(|e| e.in_file(path))?;
        Ok(config)
    }

    /// The resolved config as TOML (every default filled in): what a run directory stores.
    fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(Error::serialise("the resolved config"))
    }
}

/// What the trainer reads from a network's config, whichever the network: the parts every
/// network config has (name, data, optimiser, export, `init_from`), which a sweep also sets
/// per point.
pub trait NetworkConfig: ExperimentConfig + Clone + Send + Sync {
    /// Experiment name.
    fn name(&self) -> &str;
    /// Sets the experiment name.
    fn set_name(&mut self, name: String);
    /// Training data.
    fn data(&self) -> &DataConfig;
    /// Training data, to change.
    fn data_mut(&mut self) -> &mut DataConfig;
    /// Optimiser and schedule.
    fn optim(&self) -> &OptimConfig;
    /// Optimiser and schedule, to change.
    fn optim_mut(&mut self) -> &mut OptimConfig;
    /// Where the model goes.
    fn export(&self) -> &ExportConfig;
    /// Where the model goes, to change.
    fn export_mut(&mut self) -> &mut ExportConfig;
    /// The model directory to start from (incremental training).
    fn init_from(&self) -> Option<&Path>;
    /// Sets the model directory to start from.
    fn set_init_from(&mut self, dir: Option<PathBuf>);
    /// How precision rules choose their τ.
    fn thresholds(&self) -> PrecisionBound;
}

/// Both network configs hold these parts under the same field names.
macro_rules! network_config {
    ($config:ty) => {
        impl NetworkConfig for $config {
            fn name(&self) -> &str {
                &self.name
            }
            fn set_name(&mut self, name: String) {
                self.name = name;
            }
            fn data(&self) -> &DataConfig {
                &self.data
            }
            fn data_mut(&mut self) -> &mut DataConfig {
                &mut self.data
            }
            fn optim(&self) -> &OptimConfig {
                &self.train
            }
            fn optim_mut(&mut self) -> &mut OptimConfig {
                &mut self.train
            }
            fn export(&self) -> &ExportConfig {
                &self.export
            }
            fn export_mut(&mut self) -> &mut ExportConfig {
                &mut self.export
            }
            fn init_from(&self) -> Option<&Path> {
                self.init_from.as_deref()
            }
            fn set_init_from(&mut self, dir: Option<PathBuf>) {
                self.init_from = dir;
            }
            fn thresholds(&self) -> PrecisionBound {
                self.thresholds
            }
        }
    };
}

network_config!(VisionConfig);
network_config!(ForceConfig);

impl ExperimentConfig for VisionConfig {
    fn validate(&self) -> Result<()> {
        self.train.validate()?;
        self.thresholds.validate("thresholds")?;
        self.augment.validate()?;
        let m = &self.model;
        if !(m.width > 0.0 && m.width <= 4.0) {
            return Err(Error::invalid(
                "model.width",
                m.width,
                "a width multiplier in (0, 4]",
            ));
        }
        if m.hidden == 0 {
            return Err(Error::invalid("model.hidden", 0, "at least 1"));
        }
        if m.blocks.is_empty() {
            return Err(Error::invalid("model.blocks", "[]", "at least one block"));
        }
        Ok(())
    }
}

impl ExperimentConfig for ForceConfig {
    fn validate(&self) -> Result<()> {
        self.train.validate()?;
        self.thresholds.validate("thresholds")?;
        let m = &self.model;
        for (key, value) in [
            ("model.pool", m.pool),
            ("model.lstm_hidden", m.lstm_hidden),
            ("model.hidden", m.hidden),
        ] {
            if value == 0 {
                return Err(Error::invalid(key, 0, "at least 1"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_are_errors_naming_the_key() {
        let err = VisionConfig::parse("[train]\nepoch = 3\n", Path::new("x.toml")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("x.toml") && msg.contains("epoch"), "{msg}");
    }

    #[test]
    fn defaults_fill_in_and_round_trip() {
        let c = ForceConfig::parse("[train]\nepochs = 3\n", Path::new("f.toml")).unwrap();
        assert_eq!(c.train.epochs, 3);
        assert_eq!(c.model, ForceModelConfig::default());
        let text = c.to_toml().unwrap();
        assert_eq!(ForceConfig::parse(&text, Path::new("f.toml")).unwrap(), c);
        let v = VisionConfig::default();
        let text = v.to_toml().unwrap();
        assert_eq!(VisionConfig::parse(&text, Path::new("v.toml")).unwrap(), v);
    }

    #[test]
    fn schedule_warms_up_then_decays() {
        let o = OptimConfig {
            epochs: 11,
            warmup_epochs: 1,
            lr: 1.0,
            lr_min: 0.0,
            ..OptimConfig::default()
        };
        assert!((o.lr_at(0.5) - 0.5).abs() < 1e-12);
        assert!((o.lr_at(1.0) - 1.0).abs() < 1e-12);
        // Halfway through the cosine (epoch 6 of 1..11): (1 + cos(π/2)) / 2 = 0.5.
        assert!((o.lr_at(6.0) - 0.5).abs() < 1e-12);
        assert!(o.lr_at(11.0).abs() < 1e-12);
    }

    #[test]
    fn bad_values_are_errors_naming_file_key_and_value() {
        let err = VisionConfig::parse("[model]\nwidth = 0.0\n", Path::new("v.toml")).unwrap_err();
        let Error::Cards(unbolt_cards::Error::InvalidValue {
            path, key, found, ..
        }) = &err
        else {
            panic!("{err}");
        };
        assert_eq!(
            (path.as_path(), key.as_str(), found.as_str()),
            (Path::new("v.toml"), "model.width", "0")
        );
        let err = ForceConfig::parse("[train]\nbatch_size = 0\n", Path::new("f.toml")).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("f.toml: `train.batch_size` = 0"),
            "{err}"
        );
        let err =
            ForceConfig::parse("[model]\nlstm_hidden = 0\n", Path::new("f.toml")).unwrap_err();
        assert!(err.to_string().contains("model.lstm_hidden"), "{err}");
        let err =
            VisionConfig::parse("[train]\nweight_decay = -1.0\n", Path::new("v.toml")).unwrap_err();
        assert!(err.to_string().contains("train.weight_decay"), "{err}");
    }
}
