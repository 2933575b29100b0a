//! A dense layer with Glorot-uniform weights and zero bias (DreamerV2's initialisation).

use tch::nn::{Init, Path};
use tch::Tensor;

use super::{glorot_bound, Compute};

/// `y = x Wᵀ + b`, parameters `weight` `[out, in]` and `bias` `[out]`.
#[derive(Debug)]
pub struct Linear {
    pub weight: Tensor,
    pub bias: Tensor,
    compute: Compute,
}

impl Linear {
    pub fn new(p: &Path, inputs: i64, outputs: i64, compute: Compute) -> Self {
        let bound = glorot_bound(inputs, outputs);
        let weight = p.var(
            "weight",
            &[outputs, inputs],
            Init::Uniform {
                lo: -bound,
                up: bound,
            },
        );
        let bias = p.var("bias", &[outputs], Init::Const(0.0));
        Linear {
            weight,
            bias,
            compute,
        }
    }

    /// # Shapes
    /// `x: [..., in]` → `[..., out]`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let c = self.compute;
        c.back(
            c.cast(x)
                .linear(&c.cast(&self.weight), Some(c.cast(&self.bias))),
        )
    }

    /// The weight cast once for many products (one step of a recurrence after another): in
    /// bf16 the cast and its backward then happen once per sequence, not once per step, as
    /// autocast's weight cache does.
    pub(crate) fn prepare(&self) -> PreparedLinear {
        PreparedLinear {
            weight_t: self.compute.cast(&self.weight).tr(),
            bias: self.bias.shallow_clone(),
            compute: self.compute,
        }
    }

    /// The columns `start..start + len` of the weight, transposed and in the product format:
    /// the right operand of [`Tensor::addmm`] for a split product that is repeated many times
    /// (cast and transposed once per sequence instead of once per step).
    pub(crate) fn cols_t(&self, start: i64, len: i64) -> Tensor {
        self.compute.cast(&self.weight.narrow(1, start, len)).tr()
    }

    /// `acc + x · cols_t` in the product format, brought back to f32 (`acc` is f32).
    pub(crate) fn addmm_cols(&self, acc: &Tensor, x: &Tensor, cols_t: &Tensor) -> Tensor {
        match self.compute {
            Compute::F32 => acc.addmm(x, cols_t),
            Compute::Bf16 => acc + self.compute.cast(x).mm(cols_t).to_kind(tch::Kind::Float),
        }
    }

    /// The first `groups·classes` columns of the weight as a lookup table, for an input whose
    /// first part is `groups` one-hot vectors of `classes` entries (the RSSM's stochastic state).
    pub(crate) fn onehot_table(&self, groups: i64, classes: i64) -> OneHotTable {
        OneHotTable {
            table: self.weight.narrow(1, 0, groups * classes).tr().contiguous(),
            groups,
            classes,
        }
    }

    /// The layer over `[one-hot part, rest]` (the one-hot part first, as in the RSSM's features
    /// and the input of `img_in`), with the one-hot part given by its class indices: the same
    /// sum as the dense product, as `groups` row look-ups instead of `groups·classes`
    /// multiply-adds per output. Not differentiable in the one-hot part: for rollouts without
    /// gradients. The look-up is exact in f32 in both precisions.
    ///
    /// # Shapes
    /// `index: [..., groups]` (int64), `rest: [..., in − groups·classes]` → `[..., out]`.
    pub(crate) fn forward_onehot(
        &self,
        table: &OneHotTable,
        index: &Tensor,
        rest: &Tensor,
    ) -> Tensor {
        let start = table.groups * table.classes;
        let len = self.weight.size()[1] - start;
        table.lookup(index) + self.forward_cols(rest, start, len, true)
    }

    /// The product of `x` with the columns `cols` of the weight, without bias: lets a layer
    /// over a concatenation `[a, b]` be split into `W_a a + (W_b b + bias)`, so that the part
    /// that does not depend on the recurrence is computed once for a whole sequence.
    ///
    /// # Shapes
    /// `x: [..., cols.len()]` → `[..., out]`.
    pub fn forward_cols(&self, x: &Tensor, start: i64, len: i64, with_bias: bool) -> Tensor {
        let c = self.compute;
        let w = self.weight.narrow(1, start, len);
        let b = with_bias.then(|| c.cast(&self.bias));
        c.back(c.cast(x).linear(&c.cast(&w), b))
    }
}

/// A [`Linear`] whose weight is already transposed and cast (see [`Linear::prepare`]).
#[derive(Debug)]
pub struct PreparedLinear {
    weight_t: Tensor,
    bias: Tensor,
    compute: Compute,
}

impl PreparedLinear {
    /// # Shapes
    /// `x: [N, in]` → `[N, out]`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        match self.compute {
            Compute::F32 => self.bias.addmm(x, &self.weight_t),
            Compute::Bf16 => {
                self.compute
                    .cast(x)
                    .mm(&self.weight_t)
                    .to_kind(tch::Kind::Float)
                    + &self.bias
            }
        }
    }
}

/// Some columns of a weight, transposed, read by class index (see [`Linear::forward_onehot`]).
#[derive(Debug)]
pub struct OneHotTable {
    /// `[groups·classes, out]`.
    table: Tensor,
    groups: i64,
    classes: i64,
}

impl OneHotTable {
    /// `Σ_g table[g·classes + index[..., g]]`, one embedding bag per leading position.
    ///
    /// # Shapes
    /// `index: [..., groups]` (int64) → `[..., out]`.
    pub fn lookup(&self, index: &Tensor) -> Tensor {
        let mut shape = index.size();
        assert_eq!(shape.pop(), Some(self.groups), "one class index per group");
        let bags: i64 = shape.iter().product();
        let device = index.device();
        let group_start = Tensor::arange_start_step(
            0,
            self.groups * self.classes,
            self.classes,
            (tch::Kind::Int64, device),
        );
        let flat = (index + group_start).reshape([-1]);
        let offsets = Tensor::arange_start_step(
            0,
            bags * self.groups,
            self.groups,
            (tch::Kind::Int64, device),
        );
        let (sum, _, _, _) = Tensor::embedding_bag::<Tensor>(
            &self.table,
            &flat,
            &offsets,
            false,
            0,
            false,
            None,
            false,
        );
        shape.push(self.table.size()[1]);
        sum.reshape(shape)
    }
}
