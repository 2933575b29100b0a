//! DreamerV2's GRU cell with layer normalisation.

use tch::nn::{Init, Path};
use tch::{Kind, Tensor};

use super::{cpu, Compute, Linear};

/// One Linear over `[input, h]` to `3·deter` (`linear`), LayerNorm on those pre-activations
/// (`norm`, with gain and bias), split into reset, candidate and update parts:
/// `reset = σ(r)`, `cand = tanh(reset · c)`, `update = σ(u − 1)`,
/// `h' = update · cand + (1 − update) · h`.
#[derive(Debug)]
pub struct LayerNormGru {
    pub linear: Linear,
    pub norm_weight: Tensor,
    pub norm_bias: Tensor,
    pub inputs: i64,
    pub deter: i64,
    pub eps: f64,
}

impl LayerNormGru {
    pub fn new(p: &Path, inputs: i64, deter: i64, eps: f64, compute: Compute) -> Self {
        let linear = Linear::new(&(p / "linear"), inputs + deter, 3 * deter, compute);
        let np = p / "norm";
        let norm_weight = np.var("weight", &[3 * deter], Init::Const(1.0));
        let norm_bias = np.var("bias", &[3 * deter], Init::Const(0.0));
        LayerNormGru {
            linear,
            norm_weight,
            norm_bias,
            inputs,
            deter,
            eps,
        }
    }

    /// # Shapes
    /// `x: [B, inputs]`, `h: [B, deter]` → `h': [B, deter]`.
    pub fn forward(&self, x: &Tensor, h: &Tensor) -> Tensor {
        let parts = self.linear.forward(&Tensor::cat(&[x, h], -1));
        self.finish(&parts, h)
    }

    /// [`Self::forward`] with the linear layer prepared once for a whole sequence.
    pub(crate) fn forward_prepared(
        &self,
        linear: &super::PreparedLinear,
        x: &Tensor,
        h: &Tensor,
    ) -> Tensor {
        let parts = linear.forward(&Tensor::cat(&[x, h], -1));
        self.finish(&parts, h)
    }

    /// The cell given its pre-activations `linear([x, h])`.
    pub(crate) fn finish(&self, parts: &Tensor, h: &Tensor) -> Tensor {
        self.cell(parts, h).out
    }

    /// [`Self::finish`], keeping the values that [`Self::cell_backward`] reads.
    pub(crate) fn cell(&self, pre: &Tensor, h: &Tensor) -> GruValues {
        let (norm, mean, rstd) = pre.native_layer_norm(
            [3 * self.deter],
            Some(&self.norm_weight),
            Some(&self.norm_bias),
            self.eps,
        );
        let chunks = norm.chunk(3, -1);
        let reset = chunks[0].sigmoid();
        let cand = (&reset * &chunks[1]).tanh();
        let update = (&chunks[2] - 1.0).sigmoid();
        // update · cand + (1 − update) · h, as one fused op.
        let out = h.lerp_tensor(&cand, &update);
        GruValues {
            pre: pre.shallow_clone(),
            mean,
            rstd,
            norm: norm.shallow_clone(),
            reset,
            cand,
            update,
            out,
        }
    }

    /// The gradients of [`Self::cell`] for `g_out = dL/dh'`, by hand (no autograd).
    ///
    /// # Shapes
    /// `h: [B, deter]` (the cell's input state), `g_out: [B, deter]` → [`GruGrads`].
    pub(crate) fn cell_backward(&self, v: &GruValues, h: &Tensor, g_out: &Tensor) -> GruGrads {
        let step = cpu::GruStep {
            pre: &v.pre,
            mean: &v.mean,
            rstd: &v.rstd,
            norm: &v.norm,
            reset: &v.reset,
            cand: &v.cand,
            update: &v.update,
            h,
            gain: &self.norm_weight,
        };
        if let Some((g_norm, g_pre, g_h, normalized)) = cpu::gru_cell_backward(&step, g_out) {
            return GruGrads {
                g_norm,
                g_pre,
                g_h,
                normalized,
            };
        }
        self.cell_backward_ops(v, h, g_out)
    }

    /// [`Self::cell_backward`] as libtorch ops, for tensors that [`cpu::gru_cell_backward`]
    /// does not take (a GPU's).
    pub(crate) fn cell_backward_ops(&self, v: &GruValues, h: &Tensor, g_out: &Tensor) -> GruGrads {
        let d = self.deter;
        let g_update = g_out * (&v.cand - h);
        let g_cand = g_out * &v.update;
        let g_h = g_out - &g_cand;
        // cand = tanh(reset · c): the gradient of the product, then of each factor.
        let g_product = Tensor::tanh_backward(&g_cand, &v.cand);
        let g_norm = Tensor::cat(
            &[
                Tensor::sigmoid_backward(&(&g_product * v.norm.narrow(1, d, d)), &v.reset),
                &g_product * &v.reset,
                Tensor::sigmoid_backward(&g_update, &v.update),
            ],
            -1,
        );
        // LayerNorm: with x̂ = (pre − mean)·rstd and g = g_norm·γ,
        // dL/dpre = rstd · (g − mean(g) − x̂ · mean(g · x̂)).
        let hat = v.normalized();
        let g = &g_norm * &self.norm_weight;
        let g_pre = (&g
            - g.mean_dim(-1, true, Kind::Float)
            - &hat * (&g * &hat).mean_dim(-1, true, Kind::Float))
            * &v.rstd;
        GruGrads {
            g_norm,
            g_pre,
            g_h,
            normalized: hat,
        }
    }
}

/// What one step of [`LayerNormGru::cell`] computed.
#[derive(Debug)]
pub(crate) struct GruValues {
    /// The pre-activations `linear([x, h])`, `[B, 3·deter]`.
    pub pre: Tensor,
    /// LayerNorm's mean and reciprocal standard deviation, `[B, 1]`.
    pub mean: Tensor,
    pub rstd: Tensor,
    /// LayerNorm's output with gain and bias, `[B, 3·deter]`: the reset, candidate (`c`) and
    /// update parts.
    norm: Tensor,
    reset: Tensor,
    cand: Tensor,
    update: Tensor,
    /// `h'`.
    pub out: Tensor,
}

impl GruValues {
    /// LayerNorm's `x̂ = (pre − mean) · rstd`, before gain and bias.
    pub fn normalized(&self) -> Tensor {
        (&self.pre - &self.mean) * &self.rstd
    }
}

/// The gradients of one [`LayerNormGru::cell`] step.
#[derive(Debug)]
pub(crate) struct GruGrads {
    /// dL/d(normalised pre-activations with gain and bias), `[B, 3·deter]`: with
    /// [`GruValues::normalized`] it gives the gain's and bias' gradients.
    pub g_norm: Tensor,
    /// dL/dpre, `[B, 3·deter]`: the linear layer's output gradient.
    pub g_pre: Tensor,
    /// The part of dL/dh that does not pass through the linear layer, `[B, deter]`.
    pub g_h: Tensor,
    /// [`GruValues::normalized`] of the step.
    pub normalized: Tensor,
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::VarStore;
    use tch::Device;

    /// The Rust kernel and the libtorch ops give the same gradients, on a LayerNorm gain and
    /// bias away from their initial 1 and 0.
    #[test]
    fn the_cpu_kernel_matches_the_libtorch_ops() {
        tch::manual_seed(7);
        let vs = VarStore::new(Device::Cpu);
        let mut gru = LayerNormGru::new(&vs.root(), 5, 6, 1e-3, Compute::F32);
        tch::no_grad(|| {
            gru.norm_weight
                .copy_(&(Tensor::rand([18], (Kind::Float, Device::Cpu)) + 0.5));
            gru.norm_bias
                .copy_(&Tensor::randn([18], (Kind::Float, Device::Cpu)));
        });
        let (x, h) = (
            Tensor::randn([4, 5], (Kind::Float, Device::Cpu)),
            Tensor::randn([4, 6], (Kind::Float, Device::Cpu)),
        );
        let g_out = Tensor::randn([4, 6], (Kind::Float, Device::Cpu));
        tch::no_grad(|| {
            let v = gru.cell(&gru.linear.forward(&Tensor::cat(&[&x, &h], -1)), &h);
            let (fused, ops) = (
                gru.cell_backward(&v, &h, &g_out),
                gru.cell_backward_ops(&v, &h, &g_out),
            );
            let pairs = [
                ("g_norm", &fused.g_norm, &ops.g_norm),
                ("g_pre", &fused.g_pre, &ops.g_pre),
                ("g_h", &fused.g_h, &ops.g_h),
                ("x̂", &fused.normalized, &ops.normalized),
            ];
            for (name, a, b) in pairs {
                cpu::assert_close(name, a, b);
            }
        });
    }
}
