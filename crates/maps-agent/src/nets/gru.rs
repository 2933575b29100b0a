//! DreamerV2's GRU cell with layer normalisation.

use tch::nn::{Init, Path};
use tch::Tensor;

use super::{Compute, Linear};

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
        let parts = parts.layer_norm(
            [3 * self.deter],
            Some(&self.norm_weight),
            Some(&self.norm_bias),
            self.eps,
            false,
        );
        let chunks = parts.chunk(3, -1);
        let reset = chunks[0].sigmoid();
        let cand = (&reset * &chunks[1]).tanh();
        let update = (&chunks[2] - 1.0).sigmoid();
        // update · cand + (1 − update) · h, as one fused op.
        h.lerp_tensor(&cand, &update)
    }
}
