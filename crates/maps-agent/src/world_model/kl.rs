//! KL balancing with a hand-written backward: one pass over the posterior's and the prior's
//! logits for the value, each step's KL and both gradients.
//!
//! Through autograd, [`super::kl_balance`] computes `KL(post ‖ prior)` twice (once for each
//! side's stop-gradient), each a chain of log-softmaxes, an exponential, products and
//! reductions, and replays every one backward. Both halves have the same value; only their
//! gradients differ, and those have closed forms per group of classes:
//! `∂KL/∂post = p ⊙ (log p − log q − KL)` and `∂KL/∂prior = q − p`. CPU f32 only.

use tch::Tensor;

use crate::nets::cpu;

/// The balanced KL loss and what goes with it.
#[derive(Debug)]
pub(crate) struct KlPass {
    /// `balance · max(v, free) + (1 − balance) · max(v, free)` for the mean KL `v`: a scalar.
    pub loss: Tensor,
    /// The mean KL `v` (summed over the stochastic variables, averaged over the steps).
    pub value: Tensor,
    /// Each step's KL, summed over the stochastic variables, `[T, B]`.
    pub per_step: Tensor,
    /// The gradients of `scale ×` the loss at the posterior's and the prior's logits,
    /// `[T, B, S, C]`.
    pub g_post: Tensor,
    pub g_prior: Tensor,
}

/// [`super::kl_balance`] on logits `[T, B, S, C]`, value and gradients, without autograd;
/// the gradients are those of `scale ×` the loss (the world model's `kl_scale`). `None` when a
/// tensor is not on the CPU in f32 or the shapes differ.
pub(crate) fn kl_balance_pass(
    post_logits: &Tensor,
    prior_logits: &Tensor,
    balance: f64,
    free: f64,
    scale: f64,
) -> Option<KlPass> {
    let size = post_logits.size();
    if size.len() != 4 || prior_logits.size() != size {
        return None;
    }
    let (post, prior) = (
        post_logits.detach().contiguous(),
        prior_logits.detach().contiguous(),
    );
    let (a, b) = (cpu::floats(&post)?, cpu::floats(&prior)?);
    let (steps, classes) = (size[0] * size[1], size[3] as usize);
    let mut per_step = cpu::output(&[size[0], size[1]]);
    let mut g_post = cpu::output(&size);
    let mut g_prior = cpu::output(&size);
    let value = {
        let (gp, gq) = (cpu::floats_mut(&mut g_post), cpu::floats_mut(&mut g_prior));
        // p and q into the gradients' buffers, and log p − log q per class.
        let mut log_ratio = vec![0f32; a.len()];
        log_softmax_ratio(a, b, classes, gp, gq, &mut log_ratio);
        let kl = per_group_dot(gp, &log_ratio, classes);
        // ∂KL/∂prior = q − p, ∂KL/∂post = p ⊙ (log p − log q − KL), group by group.
        for (g, &kl) in kl.iter().enumerate() {
            let k = g * classes..(g + 1) * classes;
            let (p, q, lr) = (&mut gp[k.clone()], &mut gq[k.clone()], &log_ratio[k]);
            for c in 0..classes {
                q[c] -= p[c];
                p[c] *= lr[c] - kl;
            }
        }
        let kl_steps = cpu::floats_mut(&mut per_step);
        let groups = kl.len() / kl_steps.len().max(1);
        let mut total = 0f64;
        for (step, kl) in kl_steps.iter_mut().zip(kl.chunks_exact(groups.max(1))) {
            *step = kl.iter().sum();
            total += f64::from(*step);
        }
        total / steps.max(1) as f64
    };
    // clamp_min's gradient passes where the value is at or above the floor.
    let on = if value >= free { 1.0 } else { 0.0 };
    let per = scale * on / steps.max(1) as f64;
    let (post_scale, prior_scale) = (((1.0 - balance) * per) as f32, (balance * per) as f32);
    cpu::floats_mut(&mut g_post)
        .iter_mut()
        .for_each(|g| *g *= post_scale);
    cpu::floats_mut(&mut g_prior)
        .iter_mut()
        .for_each(|g| *g *= prior_scale);
    Some(KlPass {
        loss: Tensor::from(value.max(free) as f32),
        value: Tensor::from(value as f32),
        per_step,
        g_post,
        g_prior,
    })
}

/// The softmaxes `p`, `q` of each group of `classes` logits `a`, `b`, and `log p − log q`.
/// Pass by pass over all groups at once: a reduction over one group's classes is a chain of
/// dependent additions, while the same reduction for many groups side by side is not, and the
/// element-wise passes vectorise.
fn log_softmax_ratio(
    a: &[f32],
    b: &[f32],
    classes: usize,
    p: &mut [f32],
    q: &mut [f32],
    log_ratio: &mut [f32],
) {
    let groups = a.len() / classes;
    let (mut max_a, mut max_b) = (
        vec![f32::NEG_INFINITY; groups],
        vec![f32::NEG_INFINITY; groups],
    );
    for c in 0..classes {
        for g in 0..groups {
            max_a[g] = max_a[g].max(a[g * classes + c]);
            max_b[g] = max_b[g].max(b[g * classes + c]);
        }
    }
    for g in 0..groups {
        let k = g * classes..(g + 1) * classes;
        let (ma, mb) = (max_a[g], max_b[g]);
        for (e, &x) in p[k.clone()].iter_mut().zip(&a[k.clone()]) {
            *e = cpu::exp(x - ma);
        }
        for (e, &x) in q[k.clone()].iter_mut().zip(&b[k]) {
            *e = cpu::exp(x - mb);
        }
    }
    let (sum_a, sum_b) = (per_group_sum(p, classes), per_group_sum(q, classes));
    for g in 0..groups {
        let k = g * classes..(g + 1) * classes;
        let (ia, ib) = (1.0 / sum_a[g], 1.0 / sum_b[g]);
        // log p − log q = (a − max_a − ln Σa) − (b − max_b − ln Σb).
        let shift = (max_b[g] + sum_b[g].ln()) - (max_a[g] + sum_a[g].ln());
        for c in k {
            p[c] *= ia;
            q[c] *= ib;
            log_ratio[c] = a[c] - b[c] + shift;
        }
    }
}

/// `Σ_c x[g·classes + c]` for every group `g`.
fn per_group_sum(x: &[f32], classes: usize) -> Vec<f32> {
    let groups = x.len() / classes;
    let mut sum = vec![0f32; groups];
    for c in 0..classes {
        for g in 0..groups {
            sum[g] += x[g * classes + c];
        }
    }
    sum
}

/// `Σ_c x·y` over each group of `classes`.
fn per_group_dot(x: &[f32], y: &[f32], classes: usize) -> Vec<f32> {
    let groups = x.len() / classes;
    let mut dot = vec![0f32; groups];
    for c in 0..classes {
        for g in 0..groups {
            dot[g] += x[g * classes + c] * y[g * classes + c];
        }
    }
    dot
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    fn max_err(a: &Tensor, b: &Tensor) -> f64 {
        (a - b).abs().max().double_value(&[])
    }

    fn check(free: f64) {
        tch::manual_seed(5);
        let opts = (Kind::Float, Device::Cpu);
        let post = (Tensor::randn([3, 4, 5, 6], opts) * 2.0).set_requires_grad(true);
        let prior = (Tensor::randn([3, 4, 5, 6], opts) * 2.0).set_requires_grad(true);
        let pass = kl_balance_pass(&post, &prior, 0.8, free, 1.0).expect("CPU f32 logits");
        let (loss, _, per_step) = super::super::kl_balance(&post, &prior, 0.8, free);
        loss.backward();
        assert!((pass.loss.double_value(&[]) - loss.double_value(&[])).abs() < 1e-5);
        assert!(max_err(&pass.per_step, &per_step) < 1e-5);
        assert!(
            max_err(&pass.g_post, &post.grad()) < 1e-6,
            "posterior gradient"
        );
        assert!(
            max_err(&pass.g_prior, &prior.grad()) < 1e-6,
            "prior gradient"
        );
    }

    #[test]
    fn the_balanced_kl_matches_autograd() {
        check(0.0);
    }

    #[test]
    fn free_nats_above_the_kl_stop_its_gradient() {
        check(100.0);
        let post = Tensor::zeros([1, 1, 2, 3], (Kind::Float, Device::Cpu));
        let pass = kl_balance_pass(&post, &post, 0.8, 1.0, 1.0).unwrap();
        assert_eq!(pass.loss.double_value(&[]), 1.0);
        assert_eq!(pass.g_post.abs().max().double_value(&[]), 0.0);
    }
}
