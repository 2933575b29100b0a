//! The world model's likelihood heads (decoder, reward, discount) with a hand-written backward.
//!
//! Each head is an MLP of ELU layers whose loss is a mean negative log-likelihood over the
//! batch and time. Through autograd a head and its loss record some twenty nodes (products,
//! ELUs, the likelihood's element-wise chain and its reductions), each a pass over `T·B` rows
//! with its own allocation. [`head_pass`] computes the same loss and its gradients in one
//! forward and one backward ([`Layers`]) with the likelihood's gradient in one pass. It returns
//! the gradients at the head's input and at its weights; [`super::WorldModel::loss`] hands
//! them to autograd as `Σ ⟨p, dL/dp⟩`, the way the RSSM's tape does.
//!
//! The maths is that of `Mlp::forward` with [`normal_log_prob`](crate::dist::normal_log_prob)
//! or [`bernoulli_log_prob`](crate::dist::bernoulli_log_prob); the tests below compare the
//! two. CPU f32 only: elsewhere the world model keeps autograd.

use tch::{Kind, Tensor};

use crate::dist::{bernoulli_log_prob, normal_log_prob};
use crate::nets::dense::Layers;
use crate::nets::{cpu, Mlp};

/// The likelihood of a head's target given its output, the two `[…, O]` alike.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Likelihood {
    /// `N(target; mean = output, 1)`, summed over the `O` outputs.
    Normal,
    /// `Bernoulli(target; σ(output))` for soft targets in `[0, 1]` (`O = 1`).
    Bernoulli,
}

impl Likelihood {
    /// The negative log-likelihood summed over the last dimension, through autograd.
    pub(crate) fn nll(self, out: &Tensor, target: &Tensor) -> Tensor {
        let log_prob = match self {
            Likelihood::Normal => normal_log_prob(out, target),
            Likelihood::Bernoulli => bernoulli_log_prob(out, target),
        };
        -log_prob.sum_dim_intlist(-1, false, Kind::Float)
    }
}

/// One head's loss terms and gradients.
#[derive(Debug)]
pub(crate) struct HeadPass {
    /// The negative log-likelihood of each row, `[N]`.
    pub nll: Tensor,
    /// The head's output (a mean or logits), `[N, O]`.
    pub out: Tensor,
    /// `d(scale · mean nll)/d input`, `[N, F]`; `None` when `input_grad` was false.
    pub g_input: Option<Tensor>,
    /// `(parameter, d(scale · mean nll)/d parameter)` for each trainable parameter.
    pub grads: Vec<(Tensor, Tensor)>,
}

/// The head `mlp` on `input` `[N, F]` with the loss `scale · mean_rows nll` of `target`
/// `[N, O]`, forward and backward, without autograd. `None` when a tensor is not a contiguous CPU f32 one, or the
/// MLP has no output layer.
pub(crate) fn head_pass(
    mlp: &Mlp,
    input: &Tensor,
    target: &Tensor,
    likelihood: Likelihood,
    scale: f64,
    input_grad: bool,
) -> Option<HeadPass> {
    mlp.out.as_ref()?;
    let layers = Layers::of(mlp);
    let fwd = layers.forward(input)?;
    let (nll, g) = nll_and_gradient(fwd.out(), target, likelihood, scale)?;
    let (g_input, grads) = layers.backward(&fwd, g, input_grad);
    Some(HeadPass {
        nll,
        out: fwd.out().shallow_clone(),
        g_input,
        grads,
    })
}

/// Each row's negative log-likelihood `[N]` and the gradient of `scale · mean_rows nll` at the
/// output `[N, O]`, in one pass.
fn nll_and_gradient(
    out: &Tensor,
    target: &Tensor,
    likelihood: Likelihood,
    scale: f64,
) -> Option<(Tensor, Tensor)> {
    let size = out.size();
    let (rows, width) = (size[0], size[1]);
    let target = target.contiguous();
    let (o, y) = (cpu::floats(out)?, cpu::floats(&target)?);
    if y.len() != o.len() {
        return None;
    }
    let mut nll = cpu::output(&[rows]);
    let mut grad = cpu::output(&[rows, width]);
    {
        let (nll_rows, g) = (cpu::floats_mut(&mut nll), cpu::floats_mut(&mut grad));
        let per_row = (scale / rows.max(1) as f64) as f32;
        let w = width as usize;
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        for (r, value) in nll_rows.iter_mut().enumerate() {
            let cols = r * w..(r + 1) * w;
            let (o, y, g) = (&o[cols.clone()], &y[cols.clone()], &mut g[cols]);
            *value = if likelihood == Likelihood::Normal {
                // −log N(y; o, 1) = ½ (o − y)² + ½ log 2π.
                let mut sum = 0f64;
                for k in 0..w {
                    let d = o[k] - y[k];
                    sum += f64::from(d * d);
                    g[k] = d * per_row;
                }
                (0.5 * sum + w as f64 * half_log_2pi) as f32
            } else {
                // −log Bernoulli(y; σ(l)) = softplus(l) − y·l, gradient σ(l) − y.
                let mut sum = 0f32;
                for k in 0..w {
                    let l = o[k];
                    sum += l.max(0.0) + (-l.abs()).exp().ln_1p() - y[k] * l;
                    g[k] = (cpu::sigmoid(l) - y[k]) * per_row;
                }
                sum
            };
        }
    }
    Some((nll, grad))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::Compute;
    use tch::nn::VarStore;
    use tch::Device;

    fn close(name: &str, a: &Tensor, b: &Tensor, tol: f64) {
        let err = (a - b).abs().max().double_value(&[]);
        let scale = b.abs().max().double_value(&[]).max(1e-6);
        assert!(
            err <= tol * scale,
            "{name}: max error {err} (scale {scale})"
        );
    }

    /// The same loss through `Mlp::forward` and autograd.
    fn autograd(mlp: &Mlp, input: &Tensor, target: &Tensor, normal: bool, scale: f64) -> Tensor {
        let out = mlp.forward(input);
        let nll = if normal {
            -normal_log_prob(&out, target).sum_dim_intlist(-1, false, Kind::Float)
        } else {
            -bernoulli_log_prob(&out, target).sum_dim_intlist(-1, false, Kind::Float)
        };
        (nll.mean(Kind::Float) * scale).backward();
        nll
    }

    fn check(layers: usize, outputs: i64, likelihood: Likelihood) {
        let normal = likelihood == Likelihood::Normal;
        tch::manual_seed(3);
        let vs = VarStore::new(Device::Cpu);
        let mlp = Mlp::new(&vs.root(), 12, layers, 16, Some(outputs), Compute::F32);
        let input =
            (Tensor::randn([40, 12], (Kind::Float, Device::Cpu)) * 2.0).set_requires_grad(true);
        let target = if normal {
            Tensor::randn([40, outputs], (Kind::Float, Device::Cpu))
        } else {
            Tensor::rand([40, outputs], (Kind::Float, Device::Cpu)) * 0.99
        };
        let pass = head_pass(&mlp, &input, &target, likelihood, 5.0, true).expect("a CPU f32 head");
        let nll = autograd(&mlp, &input, &target, normal, 5.0);
        close("nll", &pass.nll, &nll, 1e-6);
        close(
            "input gradient",
            pass.g_input.as_ref().unwrap(),
            &input.grad(),
            1e-5,
        );
        assert_eq!(pass.grads.len(), 2 * (layers + 1));
        for (p, g) in &pass.grads {
            close("weight gradient", g, &p.grad(), 1e-5);
        }
    }

    #[test]
    fn a_normal_head_matches_autograd() {
        check(1, 7, Likelihood::Normal);
        check(2, 3, Likelihood::Normal);
    }

    #[test]
    fn a_bernoulli_head_matches_autograd() {
        check(1, 1, Likelihood::Bernoulli);
    }

    #[test]
    fn a_single_layer_head_matches_autograd() {
        check(0, 1, Likelihood::Normal);
    }

    #[test]
    fn frozen_weights_get_no_gradient() {
        let vs = VarStore::new(Device::Cpu);
        let mlp = Mlp::new(&vs.root(), 4, 1, 8, Some(1), Compute::F32);
        let _ = mlp.hidden[0].weight.set_requires_grad(false);
        let input = Tensor::randn([5, 4], (Kind::Float, Device::Cpu));
        let target = Tensor::zeros([5, 1], (Kind::Float, Device::Cpu));
        let pass = head_pass(&mlp, &input, &target, Likelihood::Normal, 1.0, false).unwrap();
        assert!(pass.g_input.is_none());
        assert_eq!(pass.grads.len(), 3);
        assert!(pass.grads.iter().all(|(p, _)| p.requires_grad()));
    }
}
