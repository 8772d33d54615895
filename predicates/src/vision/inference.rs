//! Decoding the vision network's outputs into poses and probabilities, and the pose-error
//! measures of Table C.5.

use burn::prelude::*;
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use unbolt_datasets::{ScrewClass, ScrewPose, VisionSample};

use crate::error::{Error, Result};
use crate::vision::data::{VisionNormalisation, symmetry_order};
use crate::vision::model::{VisionArch, VisionNet};

/// What the vision network says about one image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VisionPrediction {
    /// Estimated screw pose in the camera frame (yaw modulo the predicted class's symmetry).
    pub pose: ScrewPose,
    /// Softmax over screw classes (class-index order).
    pub class_probs: Vec<f64>,
    /// Softmax over rust levels (none, surface, severe).
    pub rust_probs: Vec<f64>,
    /// Probability that an obstacle is in the sleeve's way.
    pub p_obstacle: f64,
    /// Probability that the sleeve could be inserted now (`target_aim`).
    pub p_aligned: f64,
    /// Probability that the head pattern is visible (`pattern`).
    pub p_pattern: f64,
    /// Pooled features (for the familiarity test).
    pub features: Vec<f32>,
}

impl VisionPrediction {
    /// The most likely class.
    pub fn class(&self) -> ScrewClass {
        let best = argmax(&self.class_probs);
        ScrewClass::from_index(best).unwrap_or(ScrewClass::Hex)
    }
}

/// Index of the largest value (0 for an empty slice).
pub fn argmax(v: &[f64]) -> usize {
    v.iter()
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |best, (i, &x)| {
            if x > best.1 { (i, x) } else { best }
        })
        .0
}

/// Softmax of a slice of logits.
pub fn softmax(logits: &[f32]) -> Vec<f64> {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let exp: Vec<f64> = logits.iter().map(|&l| f64::from(l - max).exp()).collect();
    let sum: f64 = exp.iter().sum();
    exp.into_iter().map(|e| e / sum).collect()
}

/// Logistic sigmoid.
pub fn sigmoid(x: f32) -> f64 {
    1.0 / (1.0 + (-f64::from(x)).exp())
}

/// Decodes one row of the output layer.
pub fn decode_vision(
    row: &[f32],
    features: Vec<f32>,
    arch: &VisionArch,
    norm: &VisionNormalisation,
) -> Result<VisionPrediction> {
    let slice = |name: &str| -> Result<&[f32]> {
        let h = arch.head(name).ok_or_else(|| Error::BadSample {
            sample: "vision output".into(),
            reason: format!("the architecture has no `{name}` head"),
        })?;
        row.get(h.start..h.start + h.len)
            .ok_or_else(|| Error::BadSample {
                sample: "vision output".into(),
                reason: format!("row of {} values is too short for head `{name}`", row.len()),
            })
    };
    let pos = slice("position")?;
    let ori = slice("orientation")?;
    let class_probs = softmax(slice("class")?);
    let rust_probs = softmax(slice("rust")?);
    let class = ScrewClass::from_index(argmax(&class_probs)).unwrap_or(ScrewClass::Hex);
    let order = symmetry_order(class);
    let position: [f64; 3] = std::array::from_fn(|i| {
        f64::from(pos[i]) * norm.position_std_m[i] + norm.position_mean_m[i]
    });
    let pose = ScrewPose {
        x_m: position[0],
        y_m: position[1],
        z_m: position[2],
        tilt_x_rad: f64::from(ori[0]) * norm.tilt_std_rad,
        tilt_y_rad: f64::from(ori[1]) * norm.tilt_std_rad,
        yaw_rad: f64::from(ori[3]).atan2(f64::from(ori[2])) / order,
    };
    Ok(VisionPrediction {
        pose,
        class_probs,
        rust_probs,
        p_obstacle: sigmoid(slice("obstacle")?[0]),
        p_aligned: sigmoid(slice("aligned")?[0]),
        p_pattern: sigmoid(slice("pattern")?[0]),
        features,
    })
}

/// Runs a trained vision network on samples, in batches.
#[derive(Debug)]
pub struct VisionPredictor {
    /// The network (inference mode).
    pub net: VisionNet,
    /// Its architecture.
    pub arch: VisionArch,
    /// Its normalisation.
    pub norm: VisionNormalisation,
    /// The device it runs on.
    pub device: Device,
}

impl VisionPredictor {
    /// Predicts every sample, `batch` at a time.
    pub fn predict(
        &self,
        samples: &[&VisionSample],
        batch: usize,
    ) -> Result<Vec<VisionPrediction>> {
        let mut out = Vec::with_capacity(samples.len());
        for chunk in samples.chunks(batch.max(1)) {
            let side = self.norm.input_size;
            let mut images = Vec::with_capacity(chunk.len() * 3 * side * side);
            for s in chunk {
                images.extend(self.norm.image(s)?);
            }
            let x = Tensor::<4>::from_data(
                TensorData::new(images, [chunk.len(), 3, side, side]),
                &self.device,
            );
            out.extend(self.predict_tensor(x)?);
        }
        Ok(out)
    }

    /// Predicts one raw `image_px × image_px × 3` RGB image (the runtime's path: one frame at a
    /// time).
    pub fn predict_hwc(&self, pixels: &[u8]) -> Result<VisionPrediction> {
        let side = self.norm.input_size;
        let expected = self.norm.image_px * self.norm.image_px * 3;
        if pixels.len() != expected {
            return Err(Error::BadSample {
                sample: "image".into(),
                reason: format!("expected {expected} bytes, found {}", pixels.len()),
            });
        }
        let x = Tensor::<4>::from_data(
            TensorData::new(self.norm.normalise_hwc(pixels), [1, 3, side, side]),
            &self.device,
        );
        self.predict_tensor(x)?
            .pop()
            .ok_or_else(|| Error::BadSample {
                sample: "image".into(),
                reason: "the network returned no prediction".into(),
            })
    }

    /// The raw outputs on `batch` normalised images given flat (`batch × 3 × input × input`):
    /// the output layer `[batch, outputs]` and the pooled features `[batch, last_channels]`,
    /// row-major.
    pub fn forward_raw(&self, images: Vec<f32>, batch: usize) -> Result<(Vec<f32>, Vec<f32>)> {
        let side = self.norm.input_size;
        let out = self.net.forward(Tensor::<4>::from_data(
            TensorData::new(images, [batch, 3, side, side]),
            &self.device,
        ));
        Ok((to_vec(out.heads)?, to_vec(out.features)?))
    }

    /// Predicts a batch of normalised images `[batch, 3, input, input]`.
    pub fn predict_tensor(&self, images: Tensor<4>) -> Result<Vec<VisionPrediction>> {
        let outputs = self.net.forward(images);
        let [b, width] = outputs.heads.dims();
        let [_, f] = outputs.features.dims();
        let heads = to_vec(outputs.heads)?;
        let features = to_vec(outputs.features)?;
        (0..b)
            .map(|i| {
                decode_vision(
                    &heads[i * width..(i + 1) * width],
                    features[i * f..(i + 1) * f].to_vec(),
                    &self.arch,
                    &self.norm,
                )
            })
            .collect()
    }
}

/// A tensor's values as `f32`.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>> {
    t.into_data()
        .try_into_vec::<f32>()
        .map_err(|e| Error::BadSample {
            sample: "network output".into(),
            reason: format!("{e:?}"),
        })
}

/// Unit screw axis in the camera frame of a pose.
fn axis(p: &ScrewPose) -> Vector3<f64> {
    let r = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), p.tilt_y_rad)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), p.tilt_x_rad);
    r * Vector3::z()
}

/// Pose errors of one estimate against its label.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseError {
    /// Position error per axis (m).
    pub position_m: [f64; 3],
    /// Angle between the estimated and the true screw axis (rad).
    pub axis_rad: f64,
    /// Yaw error modulo the head's symmetry, in [−period/2, period/2) (rad).
    pub yaw_rad: f64,
}

/// The error of `estimate` against `truth` for a head of class `class`.
pub fn pose_error(estimate: &ScrewPose, truth: &ScrewPose, class: ScrewClass) -> PoseError {
    let period = class.yaw_period_rad();
    let dyaw = (estimate.yaw_rad - truth.yaw_rad + period / 2.0).rem_euclid(period) - period / 2.0;
    PoseError {
        position_m: [
            estimate.x_m - truth.x_m,
            estimate.y_m - truth.y_m,
            estimate.z_m - truth.z_m,
        ],
        axis_rad: axis(estimate).angle(&axis(truth)),
        yaw_rad: dyaw,
    }
}

/// RMSE and MAE of a set of pose errors (Table C.5's columns, and ours beside them).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseErrorSummary {
    /// Samples.
    pub count: usize,
    /// √mean ‖Δp‖² over the 3-D position error (mm).
    pub position_rmse_mm: f64,
    /// mean ‖Δp‖ (mm).
    pub position_mae_mm: f64,
    /// Per-axis RMSE (x, y, z) (mm).
    pub position_axis_rmse_mm: [f64; 3],
    /// √mean of the squared axis angle (deg): the orientation error that insertion cares
    /// about.
    pub orientation_rmse_deg: f64,
    /// Mean axis angle (deg).
    pub orientation_mae_deg: f64,
    /// RMSE of the yaw modulo the head's symmetry (deg).
    pub yaw_rmse_deg: f64,
}

impl PoseErrorSummary {
    /// Summarises `errors`.
    pub fn of(errors: &[PoseError]) -> Self {
        let n = errors.len();
        if n == 0 {
            return Self::default();
        }
        let nf = n as f64;
        let mut sq = 0.0;
        let mut abs = 0.0;
        let mut axis_sq = [0.0; 3];
        let mut ori_sq = 0.0;
        let mut ori_abs = 0.0;
        let mut yaw_sq = 0.0;
        for e in errors {
            let d2: f64 = e.position_m.iter().map(|v| v * v).sum();
            sq += d2;
            abs += d2.sqrt();
            for (acc, v) in axis_sq.iter_mut().zip(e.position_m) {
                *acc += v * v;
            }
            ori_sq += e.axis_rad.powi(2);
            ori_abs += e.axis_rad.abs();
            yaw_sq += e.yaw_rad.powi(2);
        }
        Self {
            count: n,
            position_rmse_mm: 1e3 * (sq / nf).sqrt(),
            position_mae_mm: 1e3 * abs / nf,
            position_axis_rmse_mm: axis_sq.map(|s| 1e3 * (s / nf).sqrt()),
            orientation_rmse_deg: (ori_sq / nf).sqrt().to_degrees(),
            orientation_mae_deg: (ori_abs / nf).to_degrees(),
            yaw_rmse_deg: (yaw_sq / nf).sqrt().to_degrees(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, tx: f64, yaw: f64) -> ScrewPose {
        ScrewPose {
            x_m: x,
            y_m: 0.0,
            z_m: 0.09,
            tilt_x_rad: tx,
            tilt_y_rad: 0.0,
            yaw_rad: yaw,
        }
    }

    #[test]
    fn pose_errors_by_hand() {
        // 3 mm along x, 2° about x, yaw 29° vs −29° on a hexagon (period 60°) is 2° apart.
        let e = pose_error(
            &pose(0.003, 2f64.to_radians(), 29f64.to_radians()),
            &pose(0.0, 0.0, -29f64.to_radians()),
            ScrewClass::Hex,
        );
        assert!((e.position_m[0] - 0.003).abs() < 1e-12);
        assert!((e.axis_rad.to_degrees() - 2.0).abs() < 1e-9);
        assert!((e.yaw_rad.to_degrees() + 2.0).abs() < 1e-9);
        let s = PoseErrorSummary::of(&[e, e]);
        assert!((s.position_rmse_mm - 3.0).abs() < 1e-9);
        assert!((s.orientation_mae_deg - 2.0).abs() < 1e-9);
    }

    #[test]
    fn softmax_and_argmax() {
        let p = softmax(&[0.0, 2.0f32.ln(), 0.0]);
        // e^0 : 2 : e^0 → 0.25, 0.5, 0.25.
        assert!((p[1] - 0.5).abs() < 1e-7);
        assert_eq!(argmax(&p), 1);
        assert!((sigmoid(0.0) - 0.5).abs() < 1e-12);
    }
}
