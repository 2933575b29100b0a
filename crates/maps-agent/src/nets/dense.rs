//! A stack of dense layers with ELU activations, forward and backward without autograd.
//!
//! The world model's MLPs (encoder, decoder, heads) and the RSSM's prior are such stacks:
//! hidden layers each followed by an ELU, then an optional linear output layer. On the CPU in
//! f32 [`Layers::forward`] keeps each layer's output and [`Layers::backward`] carries a
//! gradient from the top back down: the products through libtorch's matrix products, ELU's
//! backward from its output in one Rust pass.

use tch::{Kind, Tensor};

use super::{cpu, Linear, Mlp};

/// Hidden layers (each followed by an ELU) and an optional linear output layer.
#[derive(Clone, Copy)]
pub(crate) struct Layers<'a> {
    pub hidden: &'a [Linear],
    pub out: Option<&'a Linear>,
}

/// What [`Layers::forward`] kept: the input and each layer's output, `[N, ·]`.
#[derive(Debug)]
pub(crate) struct Forward {
    pub input: Tensor,
    pub outputs: Vec<Tensor>,
}

impl Forward {
    /// The stack's output.
    pub fn out(&self) -> &Tensor {
        self.outputs.last().unwrap_or(&self.input)
    }
}

impl<'a> Layers<'a> {
    pub fn of(mlp: &'a Mlp) -> Self {
        Layers {
            hidden: &mlp.hidden,
            out: mlp.out.as_ref(),
        }
    }

    fn each(&self) -> impl DoubleEndedIterator<Item = (&'a Linear, bool)> + '_ {
        let hidden = self.hidden.iter().map(|l| (l, true));
        hidden.chain(self.out.map(|l| (l, false)))
    }

    /// The stack on `input` `[N, F]`. `None` unless `input` is a contiguous CPU f32 tensor.
    pub fn forward(&self, input: &Tensor) -> Option<Forward> {
        let input = input.detach();
        cpu::floats(&input)?;
        tch::no_grad(|| {
            let mut outputs: Vec<Tensor> = Vec::with_capacity(self.hidden.len() + 1);
            for (layer, elu) in self.each() {
                let x = outputs.last().unwrap_or(&input);
                let mut y = layer.bias.addmm(x, &layer.weight.tr());
                if elu {
                    cpu::elu(cpu::floats_mut(&mut y));
                }
                outputs.push(y);
            }
            Some(Forward { input, outputs })
        })
    }

    /// From `g` = dL/d output `[N, O]` (owned and contiguous: its memory is overwritten): dL/d input (when
    /// `input_grad`) and `(parameter, dL/d parameter)` for each parameter that requires a
    /// gradient.
    pub fn backward(
        &self,
        fwd: &Forward,
        mut g: Tensor,
        input_grad: bool,
    ) -> (Option<Tensor>, Vec<(Tensor, Tensor)>) {
        tch::no_grad(|| {
            let mut grads = Vec::new();
            let mut take = |p: &Tensor, grad: Tensor| {
                if p.requires_grad() {
                    grads.push((p.shallow_clone(), grad));
                }
            };
            let layers: Vec<_> = self.each().collect();
            let mut g_input = None;
            for (i, &(layer, elu)) in layers.iter().enumerate().rev() {
                if elu {
                    let y = cpu::floats(&fwd.outputs[i]).expect("the forward's outputs");
                    cpu::elu_backward(cpu::floats_mut(&mut g), y);
                }
                let x = if i == 0 {
                    &fwd.input
                } else {
                    &fwd.outputs[i - 1]
                };
                take(&layer.weight, g.tr().mm(x));
                take(&layer.bias, g.sum_dim_intlist(0, false, Kind::Float));
                if i > 0 || input_grad {
                    g = g.mm(&layer.weight);
                    if i == 0 {
                        g_input = Some(g.shallow_clone());
                    }
                }
            }
            (g_input, grads)
        })
    }
}
