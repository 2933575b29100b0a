//! Network building blocks. Each block creates its parameters under a `tch::nn::Path`, so a
//! parameter's name is its module path (`world_model.rssm.gru.linear.weight`): those names are
//! the checkpoint format and the component-transfer interface (spec §6).

pub mod conv;
pub(crate) mod cpu;
pub(crate) mod dense;
pub mod gru;
pub mod linear;
pub mod mlp;
pub(crate) mod packed;

pub use conv::{ConvDecoder, ConvEncoder};
pub use gru::LayerNormGru;
pub use linear::{Linear, OneHotTable, PreparedLinear};
pub use mlp::Mlp;

/// Number format of the matrix products (config `agent.precision`).
///
/// `Bf16` is autocast-style mixed precision: inputs and weights are rounded to bfloat16 for the
/// matrix product only; weights, activations, normalisations and every reduction stay f32.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compute {
    F32,
    Bf16,
}

impl Compute {
    /// Rounds a tensor to the product format (no-op for f32).
    pub(crate) fn cast(self, t: &tch::Tensor) -> tch::Tensor {
        match self {
            Compute::F32 => t.shallow_clone(),
            Compute::Bf16 => t.to_kind(tch::Kind::BFloat16),
        }
    }

    /// Brings a product back to f32.
    pub(crate) fn back(self, t: tch::Tensor) -> tch::Tensor {
        match self {
            Compute::F32 => t,
            Compute::Bf16 => t.to_kind(tch::Kind::Float),
        }
    }
}

/// Glorot (Xavier) uniform initialisation bound `sqrt(6 / (fan_in + fan_out))`.
pub(crate) fn glorot_bound(fan_in: i64, fan_out: i64) -> f64 {
    (6.0 / (fan_in + fan_out) as f64).sqrt()
}
