//! The LSTM force network in candle, built from its card. burn keeps one Linear pair per
//! gate (`lstm.{gate}.{input,hidden}_transform.{weight,bias}`); they are stacked on load in
//! PyTorch's gate order (input, forget, cell, output) for the fused forward of
//! [`crate::lstm::FusedLstm`].

use std::path::Path;

use candle_core::{Device, Module, Tensor};
use candle_nn::VarBuilder;
use unbolt_cards::{Card, ForceCard};

use crate::error::{Error, Result};
use crate::lstm::FusedLstm;
use crate::weights::{ModelFiles, builder, check_input, in_dir};

/// burn's gate names in PyTorch's stacking order.
const GATES: [&str; 4] = ["input_gate", "forget_gate", "cell_gate", "output_gate"];

/// The force network of a model directory.
pub struct ForceNet {
    card: Card<ForceCard>,
    lstm: FusedLstm,
    hidden: candle_nn::Linear,
    head: candle_nn::Linear,
}

impl ForceNet {
    /// Builds the network of `dir` (`card.json` + `model.safetensors`) from the files alone.
    pub fn load(dir: &Path) -> Result<Self> {
        let files = ModelFiles::<ForceCard>::read(dir)?;
        Self::build(files.card, &builder(files.tensors)).map_err(|e| in_dir(dir)(e))
    }

    /// Builds the network of `card` from `vb`, whose paths are the tensor names of
    /// `model.safetensors` (burn's per-gate `lstm.{gate}.{input,hidden}_transform.{weight,
    /// bias}`, `hidden.*`, `head.*`): [`Self::load`] without the files, e.g. over a `VarMap`
    /// that initialises the tensors.
    pub fn new(card: Card<ForceCard>, vb: &VarBuilder<'_>) -> Result<Self> {
        Ok(Self::build(card, vb)?)
    }

    fn build(card: Card<ForceCard>, vb: &VarBuilder<'_>) -> candle_core::Result<Self> {
        let arch = &card.body.architecture;
        let (inputs, units) = (arch.input_channels, arch.lstm_hidden);
        // candle-nn's own initialisation of these tensors, for a builder that makes them.
        let weights = candle_nn::LSTMConfig::default().w_ih_init;
        let stack = |part: &str, param: &str| -> candle_core::Result<Tensor> {
            let parts = GATES
                .iter()
                .map(|g| {
                    let name = format!("lstm.{g}.{part}.{param}");
                    match (part, param) {
                        ("input_transform", "weight") => {
                            vb.get_with_hints((units, inputs), &name, weights)
                        }
                        (_, "weight") => vb.get_with_hints((units, units), &name, weights),
                        _ => vb.get(units, &name),
                    }
                })
                .collect::<candle_core::Result<Vec<Tensor>>>()?;
            Tensor::cat(&parts, 0)
        };
        let lstm = FusedLstm::new(
            &stack("input_transform", "weight")?,
            &stack("hidden_transform", "weight")?,
            &stack("input_transform", "bias")?,
            &stack("hidden_transform", "bias")?,
        )?;
        let hidden = candle_nn::linear(units, arch.hidden, vb.pp("hidden"))?;
        let head = candle_nn::linear(arch.hidden, arch.outputs(), vb.pp("head"))?;
        Ok(Self {
            card,
            lstm,
            hidden,
            head,
        })
    }

    /// The card the network was built from.
    pub fn card(&self) -> &Card<ForceCard> {
        &self.card
    }

    /// Values per input sample: network steps × 6 channels, step-major.
    pub fn input_len(&self) -> usize {
        self.card.body.normalisation.steps() * self.card.body.architecture.input_channels
    }

    /// `batch` normalised series (as `ForceNormalisation::normalise` makes them) → outputs
    /// `[batch × outputs]`, row-major.
    pub fn forward(&self, series: &[f32], batch: usize) -> Result<Vec<f32>> {
        check_input(series.len(), self.input_len(), batch)?;
        let steps = self.card.body.normalisation.steps();
        let channels = self.card.body.architecture.input_channels;
        let x = Tensor::from_slice(series, (batch, steps, channels), &Device::Cpu)?;
        Ok(self.forward_tensor(&x)?.flatten_all()?.to_vec1()?)
    }

    /// The same on a `[batch, steps, channels]` tensor.
    pub fn forward_tensor(&self, series: &Tensor) -> Result<Tensor> {
        if series.dim(1)? == 0 {
            return Err(Error::InputSize {
                found: 0,
                expected: self.input_len(),
                batch: series.dim(0)?,
            });
        }
        let last = self.lstm.last_hidden(series)?;
        let hidden = self.hidden.forward(&last)?.relu()?;
        Ok(self.head.forward(&hidden)?)
    }
}
