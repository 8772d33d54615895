//! The card bodies of the two perception networks and what they share: the tensor layout,
//! each predicate's calibration at its threshold, the residual covariance the Kalman fusion
//! uses, and the feature statistics behind `familiar_scenes`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::card::{CardBody, ModelKind};
use crate::error::{Error, Result};
use crate::force::{ForceArch, ForceNormalisation};
use crate::fusion::PoseSensor;
use crate::vision::{ClassSpec, VisionArch, VisionNormalisation};

/// How the tensors in `model.safetensors` are laid out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TensorLayout {
    /// `pytorch`: Linear weights `[out, in]`, conv weights `[out, in / groups, k, k]`,
    /// BatchNorm as `weight`, `bias`, `running_mean`, `running_var`.
    pub convention: String,
    /// How BatchNorm is stored (its running statistics are exported, not folded).
    pub batch_norm: String,
    /// Notes on anything else a reader must know (the LSTM's gates).
    pub notes: Vec<String>,
    /// Element type.
    pub dtype: String,
}

/// Calibration and accuracy of one predicate at its threshold, on the validation split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredicateCalibration {
    /// The threshold τ.
    pub tau: f64,
    /// How τ was chosen (`max_f1`, `min_precision 0.95 (one-sided 95 % Clopper–Pearson
    /// lower bound, at least 30 called positive)`, `fixed 0.5`).
    pub rule: String,
    /// Samples scored.
    pub count: usize,
    /// Positives among them.
    pub positives: usize,
    /// Samples called positive at τ (0 for a predicate that is never asserted).
    #[serde(default)]
    pub fired: usize,
    /// Precision at τ; `None` (JSON `null`) when τ calls nothing positive.
    pub precision: Option<f64>,
    /// One-sided Clopper–Pearson lower bound on that precision, at the confidence of the
    /// trainer's `[thresholds]` config; `None` when τ calls nothing positive.
    #[serde(default)]
    pub precision_lower_bound: Option<f64>,
    /// Recall at τ.
    pub recall: f64,
    /// Accuracy at τ.
    pub accuracy: f64,
    /// F1 at τ.
    pub f1: f64,
    /// Expected calibration error of φ (10 bins).
    pub ece: f64,
}

/// Residual covariance of the pose estimate on the validation split: the measurement noise
/// the Kalman fusion uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResidualCovariance {
    /// Component names (`x`, `y`, `z`, `tilt_x`, `tilt_y`, `yaw`), metres and radians.
    pub components: Vec<String>,
    /// Row-major covariance.
    pub matrix: Vec<Vec<f64>>,
    /// Samples it was measured on.
    pub samples: usize,
}

impl ResidualCovariance {
    /// The Kalman measurement model of this estimator, named `name`: it observes its
    /// components with this covariance.
    pub fn sensor(&self, name: &str) -> Result<PoseSensor> {
        let components: Vec<&str> = self.components.iter().map(String::as_str).collect();
        PoseSensor::new(name, &components, self.matrix.clone())
    }
}

/// Statistics of the vision network's pooled features on its training images, for the
/// `familiar_scenes` test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Familiarity {
    /// Per-feature mean.
    pub mean: Vec<f32>,
    /// Per-feature variance (floored at 1e-6).
    pub var: Vec<f32>,
    /// Quantiles 0 %, 1 %, …, 100 % of the training images' distances
    /// √(mean((f − μ)² / σ²)).
    pub distance_quantiles: Vec<f64>,
}

impl Familiarity {
    /// Measures the statistics on training features.
    pub fn measure(features: &[Vec<f32>]) -> Result<Self> {
        let n = features.len();
        if n < 2 {
            return Err(Error::NotEnoughData {
                what: "training images for the familiarity statistics".into(),
                needed: 2,
                found: n,
            });
        }
        let dims = features[0].len();
        let mut mean = vec![0.0f64; dims];
        let mut sq = vec![0.0f64; dims];
        for f in features {
            for (d, &v) in f.iter().enumerate() {
                mean[d] += f64::from(v);
                sq[d] += f64::from(v) * f64::from(v);
            }
        }
        let mean: Vec<f32> = mean.iter().map(|m| (m / n as f64) as f32).collect();
        let var: Vec<f32> = sq
            .iter()
            .zip(&mean)
            .map(|(s, m)| ((s / n as f64 - f64::from(*m).powi(2)) as f32).max(1e-6))
            .collect();
        let mut stats = Self {
            mean,
            var,
            distance_quantiles: Vec::new(),
        };
        let mut d: Vec<f64> = features.iter().map(|f| stats.distance(f)).collect();
        d.sort_by(f64::total_cmp);
        stats.distance_quantiles = (0..=100)
            .map(|q| d[((q as f64 / 100.0) * (n - 1) as f64).round() as usize])
            .collect();
        Ok(stats)
    }

    /// Normalised distance of a feature vector from the training mean.
    pub fn distance(&self, f: &[f32]) -> f64 {
        let s: f64 = f
            .iter()
            .zip(self.mean.iter().zip(&self.var))
            .map(|(&v, (&m, &var))| f64::from(v - m).powi(2) / f64::from(var))
            .sum();
        (s / self.mean.len().max(1) as f64).sqrt()
    }

    /// φ of `familiar_scenes`: the share of training images farther from the mean than this
    /// one (linear between quantiles).
    pub fn familiarity(&self, f: &[f32]) -> f64 {
        let d = self.distance(f);
        let q = &self.distance_quantiles;
        if q.is_empty() || d <= q[0] {
            return 1.0;
        }
        if d >= q[q.len() - 1] {
            return 0.0;
        }
        let k = q.partition_point(|&v| v < d);
        let (lo, hi) = (q[k - 1], q[k]);
        let frac = if hi > lo { (d - lo) / (hi - lo) } else { 1.0 };
        let cdf = ((k - 1) as f64 + frac) / (q.len() - 1) as f64;
        1.0 - cdf
    }
}

/// What a perception network's predicates need at run time: τ by predicate, the calibration
/// behind each τ, and the residual covariance of its pose estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredicateHeads {
    /// Predicate thresholds τ by name.
    pub thresholds: BTreeMap<String, f64>,
    /// Calibration of each predicate this network produces, on the validation split.
    pub calibration: BTreeMap<String, PredicateCalibration>,
    /// Residual covariance of its pose estimate (validation split).
    pub residual_covariance: ResidualCovariance,
    /// Its pose reading as a linear measurement of the truth (validation split); absent in
    /// cards exported before it was fitted, whose readings are then taken as unbiased.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose_measurement: Option<PoseMeasurement>,
}

/// A network's pose reading as a linear measurement of the true pose, fitted on the validation
/// split: reading = gain ∘ truth + offset + e, e ~ N(0, noise).
///
/// A network trained with a squared loss reads the posterior mean under its training labels:
/// where the input says little about a component, the reading is shrunk towards the labels'
/// mean (the force network's tilt gain is ≈ 0.3). Taken as an unbiased measurement, such a
/// reading pulls a filter towards zero offset with a confidence it does not have; inverted
/// through this model, it counts as what it is, a measurement of noise `noise / gain²`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseMeasurement {
    /// Component names (as in [`ResidualCovariance`]).
    pub components: Vec<String>,
    /// Least-squares slope of the reading on the truth, per component.
    pub gain: Vec<f64>,
    /// Intercept of that fit, per component (metres, radians).
    pub offset: Vec<f64>,
    /// Row-major covariance of the fit's residuals.
    pub noise: Vec<Vec<f64>>,
    /// Samples it was fitted on.
    pub samples: usize,
}

impl PoseMeasurement {
    /// Smallest gain inverted: a component read with less carries (almost) no information and
    /// is inverted at this gain, its noise growing by 1 / gain² accordingly.
    pub const MIN_GAIN: f64 = 0.05;

    /// Fits the model to `predictions` against `targets` (rows are samples, columns
    /// `components`).
    pub fn fit(
        components: &[&str],
        predictions: &[Vec<f64>],
        targets: &[Vec<f64>],
    ) -> Result<Self> {
        let n = predictions.len();
        let dims = components.len();
        if n < 3 || targets.len() != n {
            return Err(Error::NotEnoughData {
                what: "pose measurement samples (predictions and targets of equal count)".into(),
                needed: 3,
                found: n.min(targets.len()),
            });
        }
        if predictions.iter().chain(targets).any(|r| r.len() != dims) {
            return Err(Error::Fusion {
                sensor: "pose measurement".into(),
                reason: format!("every prediction and target must have {dims} components"),
            });
        }
        let mean = |rows: &[Vec<f64>], d: usize| rows.iter().map(|r| r[d]).sum::<f64>() / n as f64;
        let mut gain = Vec::with_capacity(dims);
        let mut offset = Vec::with_capacity(dims);
        for d in 0..dims {
            let (mp, mt) = (mean(predictions, d), mean(targets, d));
            let (mut cov, mut var) = (0.0, 0.0);
            for (p, t) in predictions.iter().zip(targets) {
                cov += (p[d] - mp) * (t[d] - mt);
                var += (t[d] - mt) * (t[d] - mt);
            }
            // A constant target (yaw of a round head) has no slope: read as unbiased.
            let g = if var > 0.0 { cov / var } else { 1.0 };
            gain.push(g);
            offset.push(mp - g * mt);
        }
        let fitted: Vec<Vec<f64>> = targets
            .iter()
            .map(|t| (0..dims).map(|d| gain[d] * t[d] + offset[d]).collect())
            .collect();
        Ok(Self {
            components: components.iter().map(|c| c.to_string()).collect(),
            gain,
            offset,
            noise: crate::fusion::residual_covariance(predictions, &fitted)?,
            samples: n,
        })
    }

    /// The measurement of the truth behind `reading` (in `components` order): reading −
    /// offset divided by the gain (at least [`Self::MIN_GAIN`]).
    pub fn invert(&self, reading: &[f64]) -> Vec<f64> {
        reading
            .iter()
            .enumerate()
            .map(|(i, r)| (r - self.offset[i]) / self.gain[i].max(Self::MIN_GAIN))
            .collect()
    }

    /// Checks the shape a card's JSON cannot enforce: one finite gain and offset per
    /// component and a square, finite noise matrix of that size.
    pub fn check(&self) -> Result<()> {
        let n = self.components.len();
        let bad = |reason: String| Error::Fusion {
            sensor: "pose measurement".into(),
            reason,
        };
        if self.gain.len() != n || self.offset.len() != n {
            return Err(bad(format!(
                "{n} components but {} gains and {} offsets",
                self.gain.len(),
                self.offset.len()
            )));
        }
        if self.noise.len() != n || self.noise.iter().any(|row| row.len() != n) {
            return Err(bad(format!("the noise matrix is not {n} × {n}")));
        }
        let values = self
            .gain
            .iter()
            .chain(&self.offset)
            .chain(self.noise.iter().flatten());
        if values.into_iter().any(|v| !v.is_finite()) {
            return Err(bad("a gain, offset or noise value is not finite".into()));
        }
        Ok(())
    }

    /// The model of the named components alone, in that order (a component it lacks is an
    /// error naming it).
    pub fn restrict(&self, components: &[&str]) -> Result<Self> {
        let idx = components
            .iter()
            .map(|c| {
                self.components
                    .iter()
                    .position(|x| x == c)
                    .ok_or_else(|| Error::Fusion {
                        sensor: "pose measurement".into(),
                        reason: format!("has no component `{c}`"),
                    })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            components: components.iter().map(|c| c.to_string()).collect(),
            gain: idx.iter().map(|&i| self.gain[i]).collect(),
            offset: idx.iter().map(|&i| self.offset[i]).collect(),
            noise: idx
                .iter()
                .map(|&i| idx.iter().map(|&j| self.noise[i][j]).collect())
                .collect(),
            samples: self.samples,
        })
    }

    /// The noise covariance of [`Self::invert`]'s measurement: noise / (gainᵢ gainⱼ).
    pub fn inverted_noise(&self) -> Vec<Vec<f64>> {
        let g = |i: usize| self.gain[i].max(Self::MIN_GAIN);
        (0..self.components.len())
            .map(|i| {
                (0..self.components.len())
                    .map(|j| self.noise[i][j] / (g(i) * g(j)))
                    .collect()
            })
            .collect()
    }
}

/// The vision network's card body: with the weights, everything a runtime without this code
/// needs — the architecture (every size and activation), the input encoding (channels, the
/// resampling, the depth unit and normalisation), the classes of the class head with their
/// sleeves and yaw periods, the thresholds and the familiarity statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionCard {
    /// Architecture, every size explicit.
    pub architecture: VisionArch,
    /// Input and target normalisation.
    pub normalisation: VisionNormalisation,
    /// The classes of the class head, in output order.
    #[serde(default)]
    pub classes: Vec<ClassSpec>,
    /// Tensor layout of `model.safetensors`.
    pub tensors: TensorLayout,
    /// Thresholds, calibration and covariance of its predicates.
    pub predicates: PredicateHeads,
    /// Feature statistics for `familiar_scenes`.
    pub familiarity: Familiarity,
}

impl CardBody for VisionCard {
    const KIND: ModelKind = ModelKind::Vision;
}

/// The force network's card body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceCard {
    /// Architecture, every size explicit.
    pub architecture: ForceArch,
    /// Input and target normalisation.
    pub normalisation: ForceNormalisation,
    /// Tensor layout of `model.safetensors`.
    pub tensors: TensorLayout,
    /// Thresholds, calibration and covariance of its predicates.
    pub predicates: PredicateHeads,
}

impl CardBody for ForceCard {
    const KIND: ModelKind = ModelKind::Force;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn familiarity_falls_off_outside_the_training_features() {
        // 1-D features 0..=99: mean 49.5; a feature at the mean is maximally familiar, one far
        // outside the range is not familiar at all.
        let features: Vec<Vec<f32>> = (0..100).map(|i| vec![i as f32]).collect();
        let f = Familiarity::measure(&features).unwrap();
        assert!((f.mean[0] - 49.5).abs() < 1e-4);
        assert_eq!(f.familiarity(&[49.5]), 1.0);
        assert_eq!(f.familiarity(&[1000.0]), 0.0);
        let edge = f.familiarity(&[95.0]);
        // |95 − 49.5| is beyond ~90 % of the training distances.
        assert!(edge > 0.0 && edge < 0.15, "{edge}");
        assert!(Familiarity::measure(&features[..1]).is_err());
    }

    #[test]
    fn a_card_covariance_becomes_a_kalman_sensor() {
        let cov = ResidualCovariance {
            components: vec!["x".into(), "y".into()],
            matrix: vec![vec![4e-6, 1e-6], vec![1e-6, 2e-6]],
            samples: 100,
        };
        let sensor = cov.sensor("vision").unwrap();
        assert_eq!(sensor.components, ["x", "y"]);
        let bad = ResidualCovariance {
            matrix: vec![vec![1.0, 2.0], vec![2.0, 1.0]],
            ..cov
        };
        assert!(bad.sensor("vision").is_err(), "not positive definite");
    }

    #[test]
    fn a_shrunk_reading_is_inverted_to_an_unbiased_measurement() {
        // x read at gain 0.3 with an offset of 1 mm and ±0.5 mm noise; y read exactly.
        let truths: Vec<Vec<f64>> = (0..200)
            .map(|i| vec![(f64::from(i) - 100.0) * 3e-5, f64::from(i % 7) * 1e-3])
            .collect();
        let noise = |i: usize| if i.is_multiple_of(2) { 5e-4 } else { -5e-4 };
        let readings: Vec<Vec<f64>> = truths
            .iter()
            .enumerate()
            .map(|(i, t)| vec![0.3 * t[0] + 1e-3 + noise(i), t[1]])
            .collect();
        let m = PoseMeasurement::fit(&["x", "y"], &readings, &truths).unwrap();
        assert!((m.gain[0] - 0.3).abs() < 0.01, "{:?}", m.gain);
        assert!((m.gain[1] - 1.0).abs() < 1e-9);
        assert!((m.offset[0] - 1e-3).abs() < 1e-4, "{:?}", m.offset);
        assert!((m.noise[0][0].sqrt() - 5e-4).abs() < 5e-5, "{:?}", m.noise);
        // Inverted, the reading of a 3 mm offset (0.3 · 3 + 1 = 1.9 mm) says 3 mm again, with
        // the noise grown by 1 / 0.3².
        let z = m.invert(&[1.9e-3, 2e-3]);
        assert!((z[0] - 3e-3).abs() < 2e-4, "{z:?}");
        assert!((z[1] - 2e-3).abs() < 1e-9);
        let r = m.inverted_noise();
        assert!((r[0][0] / m.noise[0][0] - 1.0 / (m.gain[0] * m.gain[0])).abs() < 1e-6);
        // A component the network does not read at all is inverted at the smallest gain.
        let flat: Vec<Vec<f64>> = truths.iter().map(|_| vec![0.0, 0.0]).collect();
        let blind = PoseMeasurement::fit(&["x", "y"], &flat, &truths).unwrap();
        assert_eq!(
            blind.invert(&[1e-3, 0.0])[0],
            1e-3 / PoseMeasurement::MIN_GAIN
        );
        assert!(PoseMeasurement::fit(&["x", "y"], &readings[..2], &truths[..2]).is_err());
        // A damaged card's model is refused, not indexed out of range.
        assert!(m.check().is_ok());
        let short = PoseMeasurement {
            gain: vec![1.0],
            ..m.clone()
        };
        assert!(short.check().is_err());
        let ragged = PoseMeasurement {
            noise: vec![vec![1e-6, 0.0], vec![0.0]],
            ..m.clone()
        };
        assert!(ragged.check().is_err());
        // Restricted to some components (in the order asked), it inverts them alike.
        let yx = m.restrict(&["y", "x"]).unwrap();
        assert_eq!(yx.components, ["y", "x"]);
        assert_eq!(yx.invert(&[2e-3, 1.9e-3]), [z[1], z[0]]);
        assert_eq!(yx.inverted_noise()[1][1], r[0][0]);
        let err = m.restrict(&["x", "tilt_x"]).unwrap_err();
        assert!(err.to_string().contains("tilt_x"), "{err}");
        let nan = PoseMeasurement {
            offset: vec![f64::NAN, 0.0],
            ..m
        };
        assert!(nan.check().is_err());
    }
}
