//! The LSTM force network: a single-layer batch-first LSTM over the (normalised, pooled) wrench
//! series, its last hidden state through a ReLU layer, and one linear layer holding every head
//! (misalignment pose, clamped logit, screw-out logit).

use burn::nn::activation::Relu;
use burn::nn::{Linear, LinearConfig, Lstm, LstmConfig};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::vision::HeadLayout;

/// The force network's architecture with every size explicit; written into the model card.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceArch {
    /// Wrench channels per time step (fx, fy, fz, tx, ty, tz).
    pub input_channels: usize,
    /// Time steps the network sees after pooling.
    pub steps: usize,
    /// Raw samples averaged into one step (the series is `steps * pool` samples long).
    pub pool: usize,
    /// LSTM hidden width.
    pub lstm_hidden: usize,
    /// Width of the ReLU layer after the LSTM.
    pub hidden: usize,
    /// Names of the misalignment pose components the network regresses.
    pub pose_names: Vec<String>,
    /// The heads within the output layer.
    pub heads: Vec<HeadLayout>,
}

impl ForceArch {
    /// An architecture regressing the pose components `pose_names`.
    pub fn new(
        steps: usize,
        pool: usize,
        lstm_hidden: usize,
        hidden: usize,
        pose_names: Vec<String>,
    ) -> Result<Self> {
        for (key, value) in [
            ("model.steps", steps),
            ("model.pool", pool),
            ("model.lstm_hidden", lstm_hidden),
            ("model.hidden", hidden),
        ] {
            if value == 0 {
                return Err(Error::InvalidConfig {
                    key: key.into(),
                    reason: "expected a positive value, found 0".into(),
                });
            }
        }
        let heads = vec![
            HeadLayout {
                name: "pose".into(),
                start: 0,
                len: pose_names.len(),
            },
            HeadLayout {
                name: "clamped".into(),
                start: pose_names.len(),
                len: 1,
            },
            HeadLayout {
                name: "screw_out".into(),
                start: pose_names.len() + 1,
                len: 1,
            },
        ];
        Ok(Self {
            input_channels: 6,
            steps,
            pool,
            lstm_hidden,
            hidden,
            pose_names,
            heads,
        })
    }

    /// Total width of the output layer.
    pub fn outputs(&self) -> usize {
        self.heads.last().map_or(0, |h| h.start + h.len)
    }

    /// The head named `name`.
    pub fn head(&self, name: &str) -> Option<&HeadLayout> {
        self.heads.iter().find(|h| h.name == name)
    }

    /// Builds the network with freshly initialised weights.
    pub fn init(&self, device: &Device) -> ForceNet {
        ForceNet {
            lstm: LstmConfig::new(self.input_channels, self.lstm_hidden, true).init(device),
            hidden: LinearConfig::new(self.lstm_hidden, self.hidden).init(device),
            head: LinearConfig::new(self.hidden, self.outputs()).init(device),
        }
    }
}

/// The force network. Build it with [`ForceArch::init`].
#[derive(Module, Debug)]
pub struct ForceNet {
    /// Batch-first LSTM; burn keeps one input and one hidden `Linear` per gate (input,
    /// forget, output, cell), each `[in, hidden]`.
    pub lstm: Lstm,
    /// ReLU layer on the last hidden state.
    pub hidden: Linear,
    /// Every head in one linear layer (layout in [`ForceArch::heads`]).
    pub head: Linear,
}

impl ForceNet {
    /// Runs the network on normalised, pooled wrench series.
    ///
    /// # Shapes
    /// - `wrench`: `[batch, steps, 6]`.
    /// - returns `[batch, outputs]`: normalised pose, clamped logit, screw-out logit.
    pub fn forward(&self, wrench: Tensor<3>) -> Tensor<2> {
        let (_, state) = self.lstm.forward(wrench, None);
        let hidden = Relu::new().forward(self.hidden.forward(state.hidden));
        self.head.forward(hidden)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_shapes_follow_the_arch() {
        let device = Device::flex();
        let names = ["dx", "dy", "dz", "tilt_x", "tilt_y"]
            .map(String::from)
            .to_vec();
        let arch = ForceArch::new(16, 4, 32, 32, names).unwrap();
        let net = arch.init(&device);
        let out = net.forward(Tensor::zeros([3, 16, 6], &device));
        assert_eq!(out.dims(), [3, 7]);
        assert_eq!(arch.head("clamped").unwrap().start, 5);
        assert!(ForceArch::new(0, 4, 32, 32, vec![]).is_err());
    }
}
