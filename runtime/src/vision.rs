//! The MobileNetV3-style vision network in candle, built from its card: stem, inverted-residual
//! blocks (expansion, depthwise, squeeze-excitation, projection), the last 1×1 convolution,
//! global pooling, the hidden layer and the heads. BatchNorm runs on the exported running
//! statistics (inference mode).

use std::path::Path;

use candle_core::{Device, Module, ModuleT, Tensor};
use candle_nn::{BatchNormConfig, Conv2dConfig, VarBuilder};
use unbolt_cards::{Card, VisionArch, VisionCard};

use crate::error::Result;
use crate::weights::{ModelFiles, builder, check_input, in_dir};

fn hard_swish(x: &Tensor) -> candle_core::Result<Tensor> {
    x * candle_nn::ops::hard_sigmoid(x)?
}

fn activation(x: Tensor, hard: bool) -> candle_core::Result<Tensor> {
    if hard { hard_swish(&x) } else { x.relu() }
}

/// A bias-free convolution followed by BatchNorm (`{prefix}.conv`, `{prefix}.bn`).
struct ConvBn {
    conv: candle_nn::Conv2d,
    bn: candle_nn::BatchNorm,
}

/// Shape of one convolution: channels in and out, kernel, stride, groups.
struct ConvShape {
    input: usize,
    output: usize,
    kernel: usize,
    stride: usize,
    groups: usize,
}

impl ConvBn {
    fn new(vb: &VarBuilder<'_>, s: ConvShape, eps: f64) -> candle_core::Result<Self> {
        let cfg = Conv2dConfig {
            padding: s.kernel / 2,
            stride: s.stride,
            dilation: 1,
            groups: s.groups,
            cudnn_fwd_algo: None,
        };
        let bn = BatchNormConfig {
            eps,
            remove_mean: true,
            affine: true,
            momentum: 0.1,
        };
        Ok(Self {
            conv: candle_nn::conv2d_no_bias(s.input, s.output, s.kernel, cfg, vb.pp("conv"))?,
            bn: candle_nn::batch_norm(s.output, bn, vb.pp("bn"))?,
        })
    }

    fn pointwise(
        vb: &VarBuilder<'_>,
        input: usize,
        output: usize,
        eps: f64,
    ) -> candle_core::Result<Self> {
        let shape = ConvShape {
            input,
            output,
            kernel: 1,
            stride: 1,
            groups: 1,
        };
        Self::new(vb, shape, eps)
    }

    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.bn.forward_t(&self.conv.forward(x)?, false)
    }
}

/// One inverted-residual block.
struct Block {
    expand: Option<ConvBn>,
    depthwise: ConvBn,
    squeeze: Option<(candle_nn::Conv2d, candle_nn::Conv2d)>,
    project: ConvBn,
    hard_swish: bool,
    residual: bool,
}

impl Block {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let mut y = match &self.expand {
            Some(e) => activation(e.forward(x)?, self.hard_swish)?,
            None => x.clone(),
        };
        y = activation(self.depthwise.forward(&y)?, self.hard_swish)?;
        if let Some((fc1, fc2)) = &self.squeeze {
            let s = y.mean_keepdim(3)?.mean_keepdim(2)?;
            let s = fc1.forward(&s)?.relu()?;
            let s = candle_nn::ops::hard_sigmoid(&fc2.forward(&s)?)?;
            y = y.broadcast_mul(&s)?;
        }
        y = self.project.forward(&y)?;
        if self.residual { y + x } else { Ok(y) }
    }
}

/// The vision network of a model directory.
pub struct VisionNet {
    card: Card<VisionCard>,
    stem: ConvBn,
    blocks: Vec<Block>,
    last: ConvBn,
    hidden: candle_nn::Linear,
    head: candle_nn::Linear,
}

impl VisionNet {
    /// Builds the network of `dir` (`card.json` + `model.safetensors`) from the files alone.
    pub fn load(dir: &Path) -> Result<Self> {
        let files = ModelFiles::<VisionCard>::read(dir)?;
        let arch = files.card.body.architecture.clone();
        let vb = builder(files.tensors);
        Self::build(files.card, &arch, &vb).map_err(|e| in_dir(dir)(e))
    }

    /// Builds the network of `card` from `vb`, whose paths are the tensor names of
    /// `model.safetensors` (`stem.conv.weight`, `blocks.{i}.depthwise.bn.running_var`, …):
    /// [`Self::load`] without the files, e.g. over a `VarMap` that initialises the tensors.
    pub fn new(card: Card<VisionCard>, vb: &VarBuilder<'_>) -> Result<Self> {
        let arch = card.body.architecture.clone();
        Ok(Self::build(card, &arch, vb)?)
    }

    fn build(
        card: Card<VisionCard>,
        arch: &VisionArch,
        vb: &VarBuilder<'_>,
    ) -> candle_core::Result<Self> {
        let eps = arch.bn_epsilon;
        let stem_shape = ConvShape {
            input: arch.stem_input_channels(),
            output: arch.stem,
            kernel: 3,
            stride: 2,
            groups: 1,
        };
        let stem = ConvBn::new(&vb.pp("stem"), stem_shape, eps)?;
        let mut blocks = Vec::with_capacity(arch.blocks.len());
        for (i, b) in arch.blocks.iter().enumerate() {
            let vb = vb.pp(format!("blocks.{i}"));
            let expand = (b.expand != b.input)
                .then(|| ConvBn::pointwise(&vb.pp("expand"), b.input, b.expand, eps))
                .transpose()?;
            let depthwise_shape = ConvShape {
                input: b.expand,
                output: b.expand,
                kernel: b.kernel,
                stride: b.stride,
                groups: b.expand,
            };
            let depthwise = ConvBn::new(&vb.pp("depthwise"), depthwise_shape, eps)?;
            let squeeze = b
                .se_squeeze
                .map(|s| -> candle_core::Result<_> {
                    let c = Conv2dConfig::default();
                    Ok((
                        candle_nn::conv2d(b.expand, s, 1, c, vb.pp("se.fc1"))?,
                        candle_nn::conv2d(s, b.expand, 1, c, vb.pp("se.fc2"))?,
                    ))
                })
                .transpose()?;
            blocks.push(Block {
                expand,
                depthwise,
                squeeze,
                project: ConvBn::pointwise(&vb.pp("project"), b.expand, b.out, eps)?,
                hard_swish: b.hard_swish,
                residual: b.residual(),
            });
        }
        let last_in = arch.blocks.last().map_or(arch.stem, |b| b.out);
        Ok(Self {
            stem,
            blocks,
            last: ConvBn::pointwise(&vb.pp("last"), last_in, arch.last_channels, eps)?,
            hidden: candle_nn::linear(arch.last_channels, arch.hidden, vb.pp("hidden"))?,
            head: candle_nn::linear(arch.hidden, arch.outputs(), vb.pp("head"))?,
            card,
        })
    }

    /// The card the network was built from (normalisation, heads, predicate thresholds).
    pub fn card(&self) -> &Card<VisionCard> {
        &self.card
    }

    /// The network input of one raw frame, by the card's normalisation: `image_px² × 3` RGB
    /// bytes and, when the card's network takes RGB-D (`image_channels` 4), the registered
    /// `image_px²` depth units (0 = no depth).
    pub fn encode(&self, rgb: &[u8], depth: Option<&[u16]>) -> Result<Vec<f32>> {
        Ok(self.card.body.normalisation.normalise(rgb, depth)?)
    }

    /// Values per input sample: image channels × side × side, channel-major.
    pub fn input_len(&self) -> usize {
        let arch = &self.card.body.architecture;
        let side = self.card.body.normalisation.input_size;
        arch.image_channels * side * side
    }

    /// `batch` normalised images (channel-major, as `VisionNormalisation` makes them) →
    /// (heads `[batch × outputs]`, pooled features `[batch × last_channels]`), row-major.
    pub fn forward(&self, images: &[f32], batch: usize) -> Result<(Vec<f32>, Vec<f32>)> {
        check_input(images.len(), self.input_len(), batch)?;
        let arch = &self.card.body.architecture;
        let side = self.card.body.normalisation.input_size;
        let x = Tensor::from_slice(
            images,
            (batch, arch.image_channels, side, side),
            &Device::Cpu,
        )?;
        let (heads, features) = self.forward_tensor(&x)?;
        Ok((
            heads.flatten_all()?.to_vec1()?,
            features.flatten_all()?.to_vec1()?,
        ))
    }

    /// The same on a `[batch, channels, side, side]` tensor.
    pub fn forward_tensor(&self, images: &Tensor) -> Result<(Tensor, Tensor)> {
        let (b, _, h, w) = images.dims4()?;
        let mut x = images.clone();
        if self.card.body.architecture.coord_channels {
            x = Tensor::cat(&[x, coordinate_planes(b, h, w)?], 1)?;
        }
        x = hard_swish(&self.stem.forward(&x)?)?;
        for block in &self.blocks {
            x = block.forward(&x)?;
        }
        let x = hard_swish(&self.last.forward(&x)?)?;
        let features = x.mean(3)?.mean(2)?;
        let hidden = hard_swish(&self.hidden.forward(&features)?)?;
        Ok((self.head.forward(&hidden)?, features))
    }
}

/// The two coordinate planes (x then y, pixel centres in (−1, 1)) appended to the image.
fn coordinate_planes(batch: usize, h: usize, w: usize) -> candle_core::Result<Tensor> {
    let centre = |i: usize, n: usize| ((2 * i + 1) as f32 / n as f32) - 1.0;
    let xs: Vec<f32> = (0..h * w).map(|i| centre(i % w, w)).collect();
    let ys: Vec<f32> = (0..h * w).map(|i| centre(i / w, h)).collect();
    Tensor::cat(
        &[
            Tensor::from_vec(xs, (1, 1, h, w), &Device::Cpu)?,
            Tensor::from_vec(ys, (1, 1, h, w), &Device::Cpu)?,
        ],
        1,
    )?
    .repeat((batch, 1, 1, 1))
}
