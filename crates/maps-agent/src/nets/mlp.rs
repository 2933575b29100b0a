//! Multi-layer perceptrons with ELU activations (DreamerV2's heads and MLP encoder/decoder).

use tch::nn::Path;
use tch::Tensor;

use super::{Compute, Linear};

/// `layers` hidden Linear+ELU layers (`layers.{i}`), then an optional linear output layer
/// (`out`). Without an output layer the MLP is an encoder whose features are the last hidden
/// activations; with `layers = 0` and an output it is a single Linear layer.
#[derive(Debug)]
pub struct Mlp {
    pub hidden: Vec<Linear>,
    pub out: Option<Linear>,
}

impl Mlp {
    pub fn new(
        p: &Path,
        inputs: i64,
        layers: usize,
        units: i64,
        outputs: Option<i64>,
        compute: Compute,
    ) -> Self {
        let mut hidden = Vec::with_capacity(layers);
        let mut width = inputs;
        let lp = p / "layers";
        for i in 0..layers {
            hidden.push(Linear::new(&(&lp / i), width, units, compute));
            width = units;
        }
        let out = outputs.map(|o| Linear::new(&(p / "out"), width, o, compute));
        Mlp { hidden, out }
    }

    /// # Shapes
    /// `x: [..., inputs]` → `[..., outputs]` (or `[..., units]` without an output layer).
    pub fn forward(&self, x: &Tensor) -> Tensor {
        match self.hidden.first() {
            Some(first) => self.after_first(first.forward(x)),
            None => self.out.as_ref().expect("an MLP needs a layer").forward(x),
        }
    }

    /// [`Self::forward`] on features `[one-hot part, rest]` whose one-hot part (`groups` vectors
    /// of `classes` entries) is given by its class indices (see [`Linear::forward_onehot`]):
    /// for rollouts without gradients.
    ///
    /// # Shapes
    /// `index: [..., groups]` (int64), `rest: [..., inputs − groups·classes]` → `[..., outputs]`.
    pub fn forward_onehot(&self, index: &Tensor, classes: i64, rest: &Tensor) -> Tensor {
        let groups = *index.size().last().expect("index needs a group dimension");
        let first = self
            .hidden
            .first()
            .or(self.out.as_ref())
            .expect("an MLP needs a layer");
        let y = first.forward_onehot(&first.onehot_table(groups, classes), index, rest);
        if self.hidden.is_empty() {
            y
        } else {
            self.after_first(y)
        }
    }

    /// The rest of the MLP after the first hidden layer's product `y`.
    fn after_first(&self, y: Tensor) -> Tensor {
        let mut h = y.elu();
        for layer in &self.hidden[1..] {
            h = layer.forward(&h).elu();
        }
        match &self.out {
            Some(o) => o.forward(&h),
            None => h,
        }
    }
}
