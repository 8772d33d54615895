//! The KINN encoder in candle, built from its card: the MLP (`layers.{i}.weight` `[out, in]`,
//! `layers.{i}.bias`) with the card's nonlinearity between layers, behind the card's solve
//! pipeline (`unbolt_cards::kinn::KinnSolver`: input encoding, output head, refinement or base
//! completion, verification).

use std::path::Path;

use candle_core::{Device, Module, Tensor};
use candle_nn::VarBuilder;
use unbolt_cards::kinn::{Activation, KinnCard, KinnSolver, Solution};
use unbolt_cards::{CARD_FILE, Card};
use unbolt_kinematics::{DlsOptions, Pose};

use crate::error::{Error, Result};
use crate::weights::{ModelFiles, check_input, in_dir};

/// A KINN model of a model directory: the card's solver and the network in candle.
pub struct KinnNet {
    card: Card<KinnCard>,
    solver: KinnSolver,
    layers: Vec<candle_nn::Linear>,
    activation: Activation,
}

impl KinnNet {
    /// Builds the model of `dir` from `card.json` and `model.safetensors` alone; refused when
    /// the card's robot is not this code's model of it.
    pub fn load(dir: &Path) -> Result<Self> {
        let files = ModelFiles::<KinnCard>::read(dir)?;
        let solver = KinnSolver::from_card(&files.card.body, &dir.join(CARD_FILE))?;
        let spec = solver.spec().clone();
        let mut layers = Vec::with_capacity(spec.hidden.len() + 1);
        for (i, (fan_in, fan_out)) in spec.layer_sizes().into_iter().enumerate() {
            let tensor = |name: String, shape: &[usize]| -> Result<Tensor> {
                let t = files
                    .tensors
                    .get(&name)
                    .cloned()
                    .ok_or(Error::MissingTensor {
                        path: dir.to_path_buf(),
                        name: name.clone(),
                    })?;
                if t.dims() != shape {
                    return Err(Error::Weights {
                        path: dir.to_path_buf(),
                        source: candle_core::Error::Msg(format!(
                            "{name} has shape {:?}, the card's architecture says {shape:?}",
                            t.dims()
                        )),
                    });
                }
                Ok(t)
            };
            let weight = tensor(format!("layers.{i}.weight"), &[fan_out, fan_in])?;
            let bias = tensor(format!("layers.{i}.bias"), &[fan_out])?;
            layers.push(candle_nn::Linear::new(weight, Some(bias)));
        }
        // A weight of another dtype fails here rather than at the first query.
        if let Some(first) = layers.first() {
            first
                .forward(
                    &Tensor::zeros((1, spec.inputs), candle_core::DType::F32, &Device::Cpu)
                        .map_err(in_dir(dir))?,
                )
                .map_err(in_dir(dir))?;
        }
        Ok(Self {
            card: files.card,
            solver,
            layers,
            activation: spec.activation,
        })
    }

    /// Builds the model of `card` from `vb`, whose paths are the tensor names of
    /// `model.safetensors` (`layers.{i}.weight` `[out, in]`, `layers.{i}.bias`):
    /// [`Self::load`] without the files, e.g. over a `VarMap` that initialises the tensors.
    pub fn new(card: Card<KinnCard>, vb: &VarBuilder<'_>) -> Result<Self> {
        let solver = KinnSolver::from_card(&card.body, Path::new(CARD_FILE))?;
        let spec = solver.spec().clone();
        let layers = spec
            .layer_sizes()
            .into_iter()
            .enumerate()
            .map(|(i, (fan_in, fan_out))| {
                candle_nn::linear(fan_in, fan_out, vb.pp(format!("layers.{i}")))
            })
            .collect::<candle_core::Result<_>>()?;
        Ok(Self {
            card,
            solver,
            layers,
            activation: spec.activation,
        })
    }

    /// The card the model was built from.
    pub fn card(&self) -> &Card<KinnCard> {
        &self.card
    }

    /// The card's solve pipeline (encoder, head, robot, scene).
    pub fn solver(&self) -> &KinnSolver {
        &self.solver
    }

    /// The raw network: `batch` encoded inputs → `batch` raw outputs, row-major.
    pub fn forward(&self, inputs: Vec<f32>, batch: usize) -> Result<Vec<f32>> {
        let spec = self.solver.spec();
        check_input(inputs.len(), spec.inputs, batch)?;
        let mut x = Tensor::from_vec(inputs, (batch, spec.inputs), &Device::Cpu)?;
        let last = self.layers.len().saturating_sub(1);
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(&x)?;
            if i < last {
                x = match self.activation {
                    Activation::Relu => x.relu()?,
                    Activation::Silu => x.silu()?,
                    Activation::Gelu => x.gelu_erf()?,
                    Activation::Tanh => x.tanh()?,
                };
            }
        }
        Ok(x.flatten_all()?.to_vec1()?)
    }

    /// The network's configurations for `poses` (world frame), before refinement.
    pub fn predict(&self, poses: &[Pose]) -> Result<Vec<Vec<f64>>> {
        self.solver.predict(poses, |x, n| self.forward(x, n))
    }

    /// The whole pipeline: network, then refinement (WBC, with `refine`) or base completion
    /// (DC), then verification; one verified or failed solution per pose.
    pub fn solve(&self, poses: &[Pose], refine: Option<&DlsOptions>) -> Result<Vec<Solution>> {
        self.solver.solve(poses, |x, n| self.forward(x, n), refine)
    }
}
