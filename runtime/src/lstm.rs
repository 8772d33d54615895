//! A one-layer LSTM forward fused for inference: PyTorch's stacked gates (input, forget, cell,
//! output); per step one product of the state and the step's input with the stacked weights
//! [W_hh | W_ih]ᵀ, then one pass over the gates.
//!
//! candle-nn's `LSTM::seq` runs about twenty tensor operations per step (two products, two
//! bias broadcasts, a chunk, five activations, the cell update), each allocating, and its
//! activations call libm once per element. Here the product is one candle matrix product for
//! a batch (gemm), or a plain loop over the weight rows for a few samples, where
//! a call's set-up would cost more than the arithmetic; the gates are one branch-free loop
//! whose exponential is a polynomial the compiler vectorises (relative error below 2·10⁻⁷).

use candle_core::{Device, Tensor};

/// Batches of at least this many samples take the recurrent product through gemm.
const BATCHED: usize = 8;

/// The weights of one LSTM layer, as the fused forward reads them.
pub struct FusedLstm {
    inputs: usize,
    units: usize,
    /// [W_hh | W_ih]ᵀ, `[units + inputs, 4 · units]`: one product of the state and the step's
    /// input `[h | x]` gives both terms.
    w_t: Tensor,
    /// The same, row-major, for the unbatched product.
    w_rows: Vec<f32>,
    /// b_ih + b_hh, `4 · units`.
    bias: Vec<f32>,
}

impl FusedLstm {
    /// From PyTorch's stacked tensors: `weight_ih [4u, inputs]`, `weight_hh [4u, u]` and the
    /// two biases `[4u]`, gates in the order input, forget, cell, output.
    pub fn new(
        weight_ih: &Tensor,
        weight_hh: &Tensor,
        bias_ih: &Tensor,
        bias_hh: &Tensor,
    ) -> candle_core::Result<Self> {
        let (four_units, inputs) = weight_ih.dims2()?;
        let units = four_units / 4;
        if weight_hh.dims2()? != (four_units, units) || four_units != 4 * units {
            return Err(candle_core::Error::Msg(format!(
                "LSTM tensors: weight_ih {:?}, weight_hh {:?} (expected [4u, inputs], [4u, u])",
                weight_ih.dims(),
                weight_hh.dims()
            )));
        }
        let w_t = Tensor::cat(&[weight_hh, weight_ih], 1)?.t()?.contiguous()?;
        let w_rows = w_t.flatten_all()?.to_vec1::<f32>()?;
        let bias = (bias_ih + bias_hh)?.to_vec1::<f32>()?;
        if bias.len() != four_units {
            return Err(candle_core::Error::Msg(format!(
                "LSTM biases of {} values for {four_units} gate rows",
                bias.len()
            )));
        }
        Ok(Self {
            inputs,
            units,
            w_t,
            w_rows,
            bias,
        })
    }

    /// The hidden state after the last step of `x` `[batch, steps, inputs]`, from zero
    /// state: `[batch, units]`.
    pub fn last_hidden(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let (batch, steps, inputs) = x.dims3()?;
        if inputs != self.inputs {
            return Err(candle_core::Error::Msg(format!(
                "the LSTM takes {} input channels, the series has {inputs}",
                self.inputs
            )));
        }
        let (u, g4, k) = (self.units, 4 * self.units, self.units + inputs);
        let x = x.flatten_all()?.to_vec1::<f32>()?;
        let mut h = vec![0f32; batch * u];
        let mut c = vec![0f32; batch * u];
        // [h | x_t] per sample, the product's left side.
        let mut hx = vec![0f32; batch * k];
        for t in 0..steps {
            for b in 0..batch {
                let row = &mut hx[b * k..(b + 1) * k];
                row[..u].copy_from_slice(&h[b * u..(b + 1) * u]);
                let at = (b * steps + t) * inputs;
                row[u..].copy_from_slice(&x[at..at + inputs]);
            }
            let mut gates = self.product(&hx, batch)?;
            for b in 0..batch {
                let pre = &mut gates[b * g4..(b + 1) * g4];
                for (p, &bias) in pre.iter_mut().zip(&self.bias) {
                    *p += bias;
                }
                cell(pre, &mut h[b * u..(b + 1) * u], &mut c[b * u..(b + 1) * u]);
            }
        }
        Tensor::from_vec(h, (batch, u), &Device::Cpu)
    }

    /// `[h | x] · [W_hh | W_ih]ᵀ` for `batch` rows: `[batch, 4u]` row-major.
    fn product(&self, hx: &[f32], batch: usize) -> candle_core::Result<Vec<f32>> {
        let (g4, k) = (4 * self.units, self.units + self.inputs);
        if batch >= BATCHED {
            return Tensor::from_slice(hx, (batch, k), &Device::Cpu)?
                .matmul(&self.w_t)?
                .flatten_all()?
                .to_vec1::<f32>();
        }
        let mut gates = vec![0f32; batch * g4];
        for b in 0..batch {
            let out = &mut gates[b * g4..(b + 1) * g4];
            for (j, &v) in hx[b * k..(b + 1) * k].iter().enumerate() {
                let w = &self.w_rows[j * g4..(j + 1) * g4];
                for (o, &wj) in out.iter_mut().zip(w) {
                    *o += v * wj;
                }
            }
        }
        Ok(gates)
    }
}

/// One sample's gates and state update: `pre` holds the pre-activations (`4u`: gates input,
/// forget, cell, output) and is overwritten; `h` and `c` are the state (`u`). Each loop is a
/// plain map over slices, which the compiler vectorises.
#[inline]
fn cell(pre: &mut [f32], h: &mut [f32], c: &mut [f32]) {
    let u = h.len();
    let (i, rest) = pre.split_at_mut(u);
    let (f, rest) = rest.split_at_mut(u);
    let (g, o) = rest.split_at_mut(u);
    for gate in [&mut *i, &mut *f, &mut *o] {
        for v in gate.iter_mut() {
            *v = sigmoid(*v);
        }
    }
    for v in g.iter_mut() {
        *v = tanh(*v);
    }
    for ((c, h), (((&i, &f), &g), &o)) in c
        .iter_mut()
        .zip(h.iter_mut())
        .zip(i.iter().zip(f.iter()).zip(g.iter()).zip(o.iter()))
    {
        let next = f * *c + i * g;
        *c = next;
        *h = o * tanh(next);
    }
}

#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

#[inline(always)]
fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (exp(2.0 * x) + 1.0)
}

/// eˣ, branch-free: x = k·ln 2 + r with k an integer and |r| ≤ ln 2 / 2, eʳ by its Taylor
/// polynomial to degree 7 (relative error below 2·10⁻⁷ there), 2ᵏ from the exponent bits.
/// Arguments are clamped to [−87, 88], where eˣ is a normal f32.
#[inline(always)]
fn exp(x: f32) -> f32 {
    const LOG2_E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split so that k · LN2_HI is exact for the k that occur.
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // Adding and subtracting 1.5 · 2²³ rounds to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let shifted = x * LOG2_E + ROUND;
    let k = shifted - ROUND;
    let r = x - k * LN2_HI - k * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r / 5040.0))))));
    // k itself sits in the low bits of `shifted` (one binade for every k that occurs): read
    // there with integer arithmetic, which vectorises where a float-to-int cast would not.
    let k_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    p * f32::from_bits(k_bits.wrapping_add(127) << 23)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_nn::RNN;

    #[test]
    fn the_exponential_is_within_its_bound() {
        let mut worst = 0f64;
        let mut x = -87.0f32;
        while x <= 88.0 {
            let ours = f64::from(exp(x));
            let exact = f64::from(x).exp();
            worst = worst.max(((ours - exact) / exact).abs());
            x += 0.013;
        }
        assert!(worst < 2e-7, "relative error {worst}");
        assert_eq!(exp(-1000.0), exp(-87.0));
        assert!(tanh(50.0) == 1.0 && tanh(-50.0) == -1.0);
        assert!((sigmoid(0.0) - 0.5).abs() < 1e-7);
    }

    /// The fused forward against candle-nn's LSTM on the same random weights, for a single
    /// sample, a small batch and a batch through gemm.
    #[test]
    fn the_fused_lstm_is_candle_nns() {
        let (inputs, units, steps) = (6, 24, 30);
        let dev = Device::Cpu;
        let map = candle_nn::VarMap::new();
        let vb = candle_nn::VarBuilder::from_varmap(&map, candle_core::DType::F32, &dev);
        let reference =
            candle_nn::lstm(inputs, units, candle_nn::LSTMConfig::default(), vb).unwrap();
        let get = |name: &str| {
            map.data()
                .lock()
                .unwrap()
                .get(name)
                .unwrap()
                .as_tensor()
                .clone()
        };
        // Non-zero biases, so that their sum is tested.
        let bias = |name: &str| {
            let b = get(name);
            let shifted = Tensor::rand(-0.5f32, 0.5, b.shape(), &dev).unwrap();
            map.data()
                .lock()
                .unwrap()
                .get(name)
                .unwrap()
                .set(&shifted)
                .unwrap();
            shifted
        };
        let (b_ih, b_hh) = (bias("bias_ih_l0"), bias("bias_hh_l0"));
        let fused =
            FusedLstm::new(&get("weight_ih_l0"), &get("weight_hh_l0"), &b_ih, &b_hh).unwrap();
        for batch in [1, 5, 40] {
            let x = Tensor::randn(0f32, 1.0, (batch, steps, inputs), &dev).unwrap();
            let theirs = reference.seq(&x).unwrap();
            let theirs = theirs.last().unwrap().h().flatten_all().unwrap();
            let ours = fused.last_hidden(&x).unwrap().flatten_all().unwrap();
            let d = (theirs - ours)
                .unwrap()
                .abs()
                .unwrap()
                .max(0)
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(d < 1e-5, "batch {batch}: {d}");
        }
        assert!(
            fused
                .last_hidden(&Tensor::zeros((1, 3, 5), candle_core::DType::F32, &dev).unwrap())
                .is_err()
        );
    }
}
