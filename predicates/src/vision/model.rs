//! The MobileNetV3-Small-style vision network: a 3×3 stride-2 stem with hard-swish, inverted
//! residual blocks (1×1 expansion, depthwise k×k, squeeze-and-excitation, 1×1 projection), a
//! 1×1 last convolution, global average pooling, a shared hidden layer and one linear layer
//! holding every head (see [`VisionOutputs`] for the layout).

use burn::nn::activation::{HardSigmoid, HardSigmoidConfig, HardSwish, Relu};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{AdaptiveAvgPool2d, AdaptiveAvgPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// One row of the MobileNetV3 block table, before the width multiplier.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlockSpec {
    /// Depthwise kernel size (3 or 5).
    pub kernel: usize,
    /// Expanded (hidden) channels.
    pub expand: usize,
    /// Output channels.
    pub out: usize,
    /// Whether the block has squeeze-and-excitation.
    pub se: bool,
    /// Hard-swish (true) or ReLU (false) nonlinearity.
    pub hard_swish: bool,
    /// Depthwise stride (1 or 2).
    pub stride: usize,
}

impl BlockSpec {
    const fn new(
        kernel: usize,
        expand: usize,
        out: usize,
        se: bool,
        hard_swish: bool,
        stride: usize,
    ) -> Self {
        Self {
            kernel,
            expand,
            out,
            se,
            hard_swish,
            stride,
        }
    }
}

/// The MobileNetV3-Small block table (Howard et al. 2019, Table 2): kernel, expansion, output
/// channels, SE, nonlinearity (HS = hard-swish), stride.
pub const MOBILENET_V3_SMALL: [BlockSpec; 11] = [
    BlockSpec::new(3, 16, 16, true, false, 2),
    BlockSpec::new(3, 72, 24, false, false, 2),
    BlockSpec::new(3, 88, 24, false, false, 1),
    BlockSpec::new(5, 96, 40, true, true, 2),
    BlockSpec::new(5, 240, 40, true, true, 1),
    BlockSpec::new(5, 240, 40, true, true, 1),
    BlockSpec::new(5, 120, 48, true, true, 1),
    BlockSpec::new(5, 144, 48, true, true, 1),
    BlockSpec::new(5, 288, 96, true, true, 2),
    BlockSpec::new(5, 576, 96, true, true, 1),
    BlockSpec::new(5, 576, 96, true, true, 1),
];

/// Rounds `channels` to a multiple of 8, never below 8 nor more than 10 % below the input (the
/// MobileNet `_make_divisible` rule).
pub fn make_divisible(channels: f64) -> usize {
    let divisor = 8.0;
    let rounded = ((channels + divisor / 2.0) / divisor).floor() * divisor;
    let rounded = rounded.max(divisor);
    let rounded = if rounded < 0.9 * channels {
        rounded + divisor
    } else {
        rounded
    };
    rounded as usize
}

/// One block with the width multiplier applied: every channel count explicit, so that another
/// runtime can rebuild the network from the model card alone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResolvedBlock {
    /// Input channels.
    pub input: usize,
    /// Expanded channels (equal to `input`: no expansion convolution).
    pub expand: usize,
    /// Output channels.
    pub out: usize,
    /// Depthwise kernel size.
    pub kernel: usize,
    /// Depthwise stride.
    pub stride: usize,
    /// Squeeze channels of the SE module, when it has one.
    pub se_squeeze: Option<usize>,
    /// Hard-swish (true) or ReLU (false).
    pub hard_swish: bool,
}

impl ResolvedBlock {
    /// Whether the block adds its input to its output.
    pub fn residual(&self) -> bool {
        self.stride == 1 && self.input == self.out
    }
}

/// Layout of the one output layer: the heads in order, each a contiguous slice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadLayout {
    /// Head name (`position`, `orientation`, `class`, `rust`, `obstacle`, `aligned`, `pattern`).
    pub name: String,
    /// First output column.
    pub start: usize,
    /// Number of columns.
    pub len: usize,
}

/// The vision network's architecture with every size explicit; written into the model card.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionArch {
    /// Input height and width in pixels (square).
    pub input_size: usize,
    /// Image channels (3, RGB).
    pub image_channels: usize,
    /// Whether two coordinate channels (x, y in [-1, 1]) are appended to the image.
    pub coord_channels: bool,
    /// Width multiplier the channel counts came from.
    pub width: f64,
    /// Stem output channels.
    pub stem: usize,
    /// The inverted residual blocks.
    pub blocks: Vec<ResolvedBlock>,
    /// Channels of the last 1×1 convolution.
    pub last_channels: usize,
    /// Width of the shared hidden layer before the heads.
    pub hidden: usize,
    /// Number of screw classes.
    pub classes: usize,
    /// Number of rust levels (none, surface, severe).
    pub rust_levels: usize,
    /// The heads within the output layer.
    pub heads: Vec<HeadLayout>,
    /// BatchNorm epsilon.
    pub bn_epsilon: f64,
}

impl VisionArch {
    /// Resolves a block table and width multiplier into explicit channel counts.
    pub fn new(
        input_size: usize,
        width: f64,
        table: &[BlockSpec],
        hidden: usize,
        classes: usize,
        coord_channels: bool,
    ) -> Result<Self> {
        if !(width > 0.0 && width <= 4.0) {
            return Err(Error::InvalidConfig {
                key: "model.width".into(),
                reason: format!("expected a width multiplier in (0, 4], found {width}"),
            });
        }
        if table.is_empty() {
            return Err(Error::InvalidConfig {
                key: "model.blocks".into(),
                reason: "expected at least one block".into(),
            });
        }
        let total_stride: usize = 2 * table.iter().map(|b| b.stride).product::<usize>();
        if input_size < total_stride || !input_size.is_multiple_of(total_stride) {
            return Err(Error::InvalidConfig {
                key: "model.input_size".into(),
                reason: format!(
                    "expected a multiple of the total stride {total_stride}, found {input_size}"
                ),
            });
        }
        for (i, b) in table.iter().enumerate() {
            if !matches!(b.kernel, 3 | 5 | 7) || !matches!(b.stride, 1 | 2) {
                return Err(Error::InvalidConfig {
                    key: format!("model.blocks[{i}]"),
                    reason: format!(
                        "expected kernel 3/5/7 and stride 1/2, found kernel {} stride {}",
                        b.kernel, b.stride
                    ),
                });
            }
        }
        let stem = make_divisible(16.0 * width);
        let mut input = stem;
        let mut blocks = Vec::with_capacity(table.len());
        for b in table {
            let expand = make_divisible(b.expand as f64 * width);
            let out = make_divisible(b.out as f64 * width);
            blocks.push(ResolvedBlock {
                input,
                expand,
                out,
                kernel: b.kernel,
                stride: b.stride,
                se_squeeze: b.se.then(|| make_divisible(expand as f64 / 4.0)),
                hard_swish: b.hard_swish,
            });
            input = out;
        }
        let last_channels = 6 * input;
        let rust_levels = 3;
        let mut heads = Vec::new();
        let mut start = 0;
        for (name, len) in [
            ("position", 3),
            ("orientation", 4),
            ("class", classes),
            ("rust", rust_levels),
            ("obstacle", 1),
            ("aligned", 1),
            ("pattern", 1),
        ] {
            heads.push(HeadLayout {
                name: name.to_string(),
                start,
                len,
            });
            start += len;
        }
        Ok(Self {
            input_size,
            image_channels: 3,
            coord_channels,
            width,
            stem,
            blocks,
            last_channels,
            hidden,
            classes,
            rust_levels,
            heads,
            bn_epsilon: 1e-5,
        })
    }

    /// Channels entering the stem (image plus optional coordinates).
    pub fn stem_input_channels(&self) -> usize {
        self.image_channels + if self.coord_channels { 2 } else { 0 }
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
    pub fn init(&self, device: &Device) -> VisionNet {
        let eps = self.bn_epsilon;
        let stem = ConvBnAct::new(
            self.stem_input_channels(),
            self.stem,
            3,
            2,
            1,
            Act::HardSwish,
            eps,
            device,
        );
        let blocks = self
            .blocks
            .iter()
            .map(|b| InvertedResidual::new(b, eps, device))
            .collect();
        let last_in = self.blocks.last().map_or(self.stem, |b| b.out);
        let last = ConvBnAct::new(
            last_in,
            self.last_channels,
            1,
            1,
            1,
            Act::HardSwish,
            eps,
            device,
        );
        VisionNet {
            stem,
            blocks,
            last,
            pool: AdaptiveAvgPool2dConfig::new([1, 1]).init(),
            hidden: LinearConfig::new(self.last_channels, self.hidden).init(device),
            head: LinearConfig::new(self.hidden, self.outputs()).init(device),
            hard_swish: HardSwish::new(),
            coord_channels: self.coord_channels,
        }
    }
}

/// Which nonlinearity follows a convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Act {
    /// None (projection convolutions).
    Identity,
    /// ReLU.
    Relu,
    /// Hard-swish, x · relu6(x + 3) / 6.
    HardSwish,
}

impl Act {
    fn apply<const D: usize>(self, x: Tensor<D>) -> Tensor<D> {
        match self {
            Act::Identity => x,
            Act::Relu => Relu::new().forward(x),
            Act::HardSwish => HardSwish::new().forward(x),
        }
    }
}

/// Convolution (no bias), BatchNorm and a nonlinearity.
#[derive(Module, Debug)]
pub struct ConvBnAct {
    /// The convolution; weights `[out, in / groups, k, k]`.
    pub conv: Conv2d,
    /// The BatchNorm after it.
    pub bn: BatchNorm,
    #[module(skip)]
    act: Act,
}

impl ConvBnAct {
    #[allow(clippy::too_many_arguments)]
    fn new(
        input: usize,
        output: usize,
        kernel: usize,
        stride: usize,
        groups: usize,
        act: Act,
        eps: f64,
        device: &Device,
    ) -> Self {
        let pad = kernel / 2;
        let conv = Conv2dConfig::new([input, output], [kernel, kernel])
            .with_stride([stride, stride])
            .with_groups(groups)
            .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
            .with_bias(false)
            .init(device);
        Self {
            conv,
            bn: BatchNormConfig::new(output).with_epsilon(eps).init(device),
            act,
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.act.apply(self.bn.forward(self.conv.forward(x)))
    }
}

/// Squeeze-and-excitation: global average pool, 1×1 conv + ReLU, 1×1 conv + hard-sigmoid,
/// channel-wise scale.
#[derive(Module, Debug)]
pub struct SqueezeExcite {
    /// Reduction 1×1 convolution (with bias).
    pub fc1: Conv2d,
    /// Expansion 1×1 convolution (with bias).
    pub fc2: Conv2d,
    pool: AdaptiveAvgPool2d,
    gate: HardSigmoid,
}

impl SqueezeExcite {
    fn new(channels: usize, squeeze: usize, device: &Device) -> Self {
        Self {
            fc1: Conv2dConfig::new([channels, squeeze], [1, 1]).init(device),
            fc2: Conv2dConfig::new([squeeze, channels], [1, 1]).init(device),
            pool: AdaptiveAvgPool2dConfig::new([1, 1]).init(),
            // PyTorch's hard-sigmoid relu6(x + 3) / 6; burn's default slope is ONNX's 0.2.
            gate: HardSigmoidConfig::new().with_alpha(1.0 / 6.0).init(),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let s = self.pool.forward(x.clone());
        let s = Relu::new().forward(self.fc1.forward(s));
        let s = self.gate.forward(self.fc2.forward(s));
        x * s
    }
}

/// Inverted residual block: optional 1×1 expansion, depthwise k×k, optional SE, 1×1
/// projection (linear), residual when the shape is unchanged.
#[derive(Module, Debug)]
pub struct InvertedResidual {
    /// 1×1 expansion (absent when `expand == input`).
    pub expand: Option<ConvBnAct>,
    /// Depthwise convolution.
    pub depthwise: ConvBnAct,
    /// Squeeze-and-excitation.
    pub se: Option<SqueezeExcite>,
    /// 1×1 linear projection.
    pub project: ConvBnAct,
    residual: bool,
}

impl InvertedResidual {
    fn new(b: &ResolvedBlock, eps: f64, device: &Device) -> Self {
        let act = if b.hard_swish {
            Act::HardSwish
        } else {
            Act::Relu
        };
        let expand = (b.expand != b.input)
            .then(|| ConvBnAct::new(b.input, b.expand, 1, 1, 1, act, eps, device));
        Self {
            expand,
            depthwise: ConvBnAct::new(
                b.expand, b.expand, b.kernel, b.stride, b.expand, act, eps, device,
            ),
            se: b
                .se_squeeze
                .map(|squeeze| SqueezeExcite::new(b.expand, squeeze, device)),
            project: ConvBnAct::new(b.expand, b.out, 1, 1, 1, Act::Identity, eps, device),
            residual: b.residual(),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let mut y = match &self.expand {
            Some(expand) => expand.forward(x.clone()),
            None => x.clone(),
        };
        y = self.depthwise.forward(y);
        if let Some(se) = &self.se {
            y = se.forward(y);
        }
        y = self.project.forward(y);
        if self.residual { y + x } else { y }
    }
}

/// The vision network. Build it with [`VisionArch::init`].
#[derive(Module, Debug)]
pub struct VisionNet {
    /// 3×3 stride-2 stem, BatchNorm, hard-swish.
    pub stem: ConvBnAct,
    /// The inverted residual blocks.
    pub blocks: Vec<InvertedResidual>,
    /// Last 1×1 convolution, BatchNorm, hard-swish.
    pub last: ConvBnAct,
    pool: AdaptiveAvgPool2d,
    /// Shared hidden layer (hard-swish after it).
    pub hidden: Linear,
    /// Every head in one linear layer (layout in [`VisionArch::heads`]).
    pub head: Linear,
    hard_swish: HardSwish,
    coord_channels: bool,
}

/// The raw outputs of [`VisionNet::forward`].
#[derive(Debug, Clone)]
pub struct VisionOutputs {
    /// All heads side by side, `[batch, arch.outputs()]`: normalised position (3), orientation
    /// (normalised tilt x, tilt y, cos and sin of n·yaw), class logits, rust logits, then the
    /// obstacle, aligned and pattern logits.
    pub heads: Tensor<2>,
    /// Pooled features before the hidden layer, `[batch, last_channels]`.
    pub features: Tensor<2>,
}

impl VisionNet {
    /// Runs the network on normalised images.
    ///
    /// # Shapes
    /// - `images`: `[batch, 3, input_size, input_size]`, per-channel normalised.
    /// - returns [`VisionOutputs`]: `heads` `[batch, outputs]`, `features` `[batch, last_channels]`.
    pub fn forward(&self, images: Tensor<4>) -> VisionOutputs {
        let x = if self.coord_channels {
            with_coord_channels(images)
        } else {
            images
        };
        let mut x = self.stem.forward(x);
        for block in &self.blocks {
            x = block.forward(x);
        }
        let x = self.last.forward(x);
        let [batch, channels, _, _] = x.dims();
        let features = self.pool.forward(x).reshape([batch, channels]);
        let hidden = self
            .hard_swish
            .forward(self.hidden.forward(features.clone()));
        VisionOutputs {
            heads: self.head.forward(hidden),
            features,
        }
    }
}

/// Appends two channels holding the pixel centre's x and y in [-1, 1] (x along the width).
///
/// # Shapes
/// - `images`: `[batch, c, h, w]` → `[batch, c + 2, h, w]`.
pub fn with_coord_channels(images: Tensor<4>) -> Tensor<4> {
    let [batch, _, h, w] = images.dims();
    let device = images.device();
    let xs: Vec<f32> = (0..h * w)
        .map(|i| coord(i % w, w))
        .chain((0..h * w).map(|i| coord(i / w, h)))
        .collect();
    let grid = Tensor::<4>::from_data(TensorData::new(xs, [1, 2, h, w]), &device);
    Tensor::cat(vec![images, grid.repeat_dim(0, batch)], 1)
}

/// Centre of pixel `i` of `n` in [-1, 1].
pub fn coord(i: usize, n: usize) -> f32 {
    ((2 * i + 1) as f32 / n as f32) - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn make_divisible_matches_torchvision() {
        // Values from torchvision's _make_divisible: 16*0.5=8, 72*0.5=36→40, 88*0.75=66→64,
        // 576*0.5=288, 96/4=24, 240*0.5/4=30→32.
        assert_eq!(make_divisible(8.0), 8);
        assert_eq!(make_divisible(36.0), 40);
        assert_eq!(make_divisible(66.0), 64);
        assert_eq!(make_divisible(288.0), 288);
        assert_eq!(make_divisible(24.0), 24);
        assert_eq!(make_divisible(30.0), 32);
        assert_eq!(make_divisible(3.0), 8);
    }

    #[test]
    fn forward_shapes_follow_the_arch() {
        let device = Device::flex();
        let arch = VisionArch::new(64, 0.5, &MOBILENET_V3_SMALL, 64, 6, true).unwrap();
        assert_eq!(arch.blocks[0].input, 8);
        assert!(arch.blocks[4].residual());
        assert!(!arch.blocks[3].residual());
        let net = arch.init(&device);
        let out = net.forward(Tensor::zeros([2, 3, 64, 64], &device));
        assert_eq!(out.heads.dims(), [2, arch.outputs()]);
        assert_eq!(out.features.dims(), [2, arch.last_channels]);
        assert_eq!(arch.outputs(), 3 + 4 + 6 + 3 + 3);
    }

    #[test]
    fn input_size_must_divide_by_the_total_stride() {
        assert!(VisionArch::new(60, 0.5, &MOBILENET_V3_SMALL, 64, 6, true).is_err());
        assert!(VisionArch::new(64, 0.0, &MOBILENET_V3_SMALL, 64, 6, true).is_err());
    }

    #[test]
    fn coord_channels_span_minus_one_to_one() {
        let device = Device::flex();
        let x = with_coord_channels(Tensor::zeros([1, 3, 2, 4], &device));
        let v: Vec<f32> = x.into_data().try_to_vec().unwrap();
        // Channel 3 is x: pixel centres of 4 columns are -0.75, -0.25, 0.25, 0.75.
        assert_eq!(&v[24..28], &[-0.75, -0.25, 0.25, 0.75]);
        // Channel 4 is y: 2 rows → -0.5 then 0.5.
        assert_eq!(v[32], -0.5);
        assert_eq!(v[39], 0.5);
    }
}
