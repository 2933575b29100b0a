//! Categorical distributions over one-hot vectors: the RSSM's stochastic state and the actor.
//!
//! Sampling takes its uniform noise as an argument. Production code draws it with
//! `Tensor::rand`; the parity tests feed the same noise to this code and to the PyTorch
//! reference, so that both draw identical samples (the "noise hook").

use tch::{Kind, Tensor};

use crate::nets::cpu;

/// A one-hot sample by inverse CDF: class `k` is drawn when `cdf[k-1] ≤ u < cdf[k]`, with
/// straight-through gradients (`sample + probs − stopgrad(probs)`).
///
/// # Shapes
/// `logits: [..., C]`, `uniform: [...]` in `[0, 1)` → `[..., C]`.
pub fn sample_onehot_st(logits: &Tensor, uniform: &Tensor) -> Tensor {
    let probs = logits.softmax(-1, Kind::Float);
    // The index search records no autograd nodes: only `probs` carries the gradient.
    let onehot = tch::no_grad(|| sample_onehot(&probs, uniform));
    straight_through(&onehot, &probs)
}

/// `sample + probs − stopgrad(probs)`: the value of `sample`, the gradient of `probs`.
pub fn straight_through(sample: &Tensor, probs: &Tensor) -> Tensor {
    sample + probs - probs.detach()
}

/// A one-hot sample from class probabilities by inverse CDF, without gradient.
///
/// # Shapes
/// `probs: [..., C]`, `uniform: [...]` → `[..., C]`.
pub fn sample_onehot(probs: &Tensor, uniform: &Tensor) -> Tensor {
    let classes = *probs
        .size()
        .last()
        .expect("probabilities need a class dimension");
    // On the CPU one pass in Rust, the same draw as the ops below (nets/cpu.rs).
    if let Some(onehot) = cpu::sample_onehot(probs, uniform, classes as usize) {
        return onehot;
    }
    sample_index_ops(probs, uniform, classes)
        .one_hot(classes)
        .to_kind(Kind::Float)
}

/// The class index drawn by [`sample_onehot`] (the same draw), without gradient.
///
/// # Shapes
/// `probs: [..., C]`, `uniform: [...]` → `[...]` (int64).
pub fn sample_index(probs: &Tensor, uniform: &Tensor) -> Tensor {
    let classes = *probs
        .size()
        .last()
        .expect("probabilities need a class dimension");
    if let Some(index) = cpu::sample_index(probs, uniform, classes as usize) {
        return index;
    }
    sample_index_ops(probs, uniform, classes)
}

/// [`sample_index`] as libtorch ops (on a GPU, or a tensor the CPU kernel does not take).
pub(crate) fn sample_index_ops(probs: &Tensor, uniform: &Tensor, classes: i64) -> Tensor {
    let cdf = probs.detach().cumsum(-1, Kind::Float);
    cdf.lt_tensor(&uniform.unsqueeze(-1))
        .sum_dim_intlist(-1, false, Kind::Int64)
        .clamp_max(classes - 1)
}

/// The most likely class as a one-hot vector.
///
/// # Shapes
/// `logits: [..., C]` → `[..., C]`.
pub fn mode_onehot(logits: &Tensor) -> Tensor {
    let classes = *logits.size().last().expect("logits need a class dimension");
    logits
        .argmax(-1, false)
        .one_hot(classes)
        .to_kind(Kind::Float)
}

/// `KL(p ‖ q) = Σ_c p_c (log p_c − log q_c)` between categoricals given by logits.
///
/// # Shapes
/// `p_logits, q_logits: [..., C]` → `[...]`.
pub fn categorical_kl(p_logits: &Tensor, q_logits: &Tensor) -> Tensor {
    let log_p = p_logits.log_softmax(-1, Kind::Float);
    let log_q = q_logits.log_softmax(-1, Kind::Float);
    (log_p.exp() * (&log_p - log_q)).sum_dim_intlist(-1, false, Kind::Float)
}

/// Entropy `−Σ_c p_c log p_c`.
///
/// # Shapes
/// `logits: [..., C]` → `[...]`.
pub fn entropy(logits: &Tensor) -> Tensor {
    let log_p = logits.log_softmax(-1, Kind::Float);
    -(log_p.exp() * log_p).sum_dim_intlist(-1, false, Kind::Float)
}

/// `log p(x)` of a one-hot `x` (treated as a constant).
///
/// # Shapes
/// `logits: [..., C]`, `onehot: [..., C]` → `[...]`.
pub fn log_prob_onehot(logits: &Tensor, onehot: &Tensor) -> Tensor {
    (logits.log_softmax(-1, Kind::Float) * onehot.detach()).sum_dim_intlist(-1, false, Kind::Float)
}

/// `log N(x; mean, 1)` elementwise.
pub fn normal_log_prob(mean: &Tensor, x: &Tensor) -> Tensor {
    let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    -0.5 * (x - mean).square() - half_log_2pi
}

/// `log Bernoulli(x; σ(logits))` elementwise, for soft targets `x ∈ [0, 1]` too.
pub fn bernoulli_log_prob(logits: &Tensor, x: &Tensor) -> Tensor {
    // x·log σ(l) + (1 − x)·log σ(−l), written with softplus for stability.
    let not_x = x.neg() + 1.0;
    -(x * logits.neg().softplus() + not_x * logits.softplus())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vals(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(t.flatten(0, -1)).unwrap()
    }

    #[test]
    fn inverse_cdf_picks_the_class_whose_interval_holds_u() {
        // probs 0.2, 0.5, 0.3 → cdf 0.2, 0.7, 1.0
        let logits = Tensor::from_slice(&[0.2f32, 0.5, 0.3])
            .log()
            .unsqueeze(0)
            .repeat([4, 1]);
        let u = Tensor::from_slice(&[0.0f32, 0.19, 0.2, 0.99]);
        let s = sample_onehot_st(&logits, &u);
        assert_eq!(
            vals(&s.argmax(-1, false).to_kind(Kind::Float)),
            vec![0.0, 0.0, 1.0, 2.0]
        );
        // The straight-through sample has the value of the one-hot sample (up to rounding).
        let onehot = s.argmax(-1, false).one_hot(3).to_kind(Kind::Float);
        assert!((&s - onehot).abs().max().double_value(&[]) < 1e-6);
    }

    #[test]
    fn straight_through_gradient_is_the_gradient_of_the_probabilities() {
        let logits = Tensor::from_slice(&[0.1f32, -0.4, 0.7]).set_requires_grad(true);
        let w = Tensor::from_slice(&[1.0f32, 2.0, 3.0]);
        let s = sample_onehot_st(&logits, &Tensor::from(0.5f32));
        (&s * &w).sum(Kind::Float).backward();
        let g = vals(&logits.grad());
        // d/dl Σ w·softmax(l) = p ⊙ (w − p·w)
        let p = vals(&logits.softmax(-1, Kind::Float));
        let pw: f32 = p.iter().zip([1.0f32, 2.0, 3.0]).map(|(a, b)| a * b).sum();
        for (i, wi) in [1.0f32, 2.0, 3.0].iter().enumerate() {
            assert!((g[i] - p[i] * (wi - pw)).abs() < 1e-6, "{g:?}");
        }
    }

    #[test]
    fn kl_and_entropy_match_hand_values() {
        let p = Tensor::from_slice(&[0.5f32, 0.5]).log();
        let q = Tensor::from_slice(&[0.25f32, 0.75]).log();
        // 0.5 ln(0.5/0.25) + 0.5 ln(0.5/0.75)
        let want = 0.5 * 2f64.ln() + 0.5 * (2.0f64 / 3.0).ln();
        assert!((categorical_kl(&p, &q).double_value(&[]) - want).abs() < 1e-6);
        assert!((entropy(&p).double_value(&[]) - 2f64.ln()).abs() < 1e-6);
        assert!(categorical_kl(&p, &p).double_value(&[]).abs() < 1e-7);
    }

    #[test]
    fn bernoulli_log_prob_accepts_soft_targets() {
        let l = Tensor::from_slice(&[0.3f32]);
        let x = Tensor::from_slice(&[0.99f32]);
        let s = 1.0 / (1.0 + (-0.3f64).exp());
        let want = 0.99 * s.ln() + 0.01 * (1.0 - s).ln();
        assert!((bernoulli_log_prob(&l, &x).double_value(&[0]) - want).abs() < 1e-6);
    }
}
