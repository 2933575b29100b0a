//! Adam as DreamerV2 uses it (Keras-style epsilon), with global-norm clipping and decoupled
//! weight decay, one optimizer per parameter group (model, actor, critic).

use maps_config::WeightDecayKind;
use tch::{Kind, Tensor};

/// Settings of one optimizer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamConfig {
    pub lr: f64,
    pub eps: f64,
    /// Global-norm clipping threshold (0 disables it).
    pub clip: f64,
    pub weight_decay: f64,
    pub weight_decay_kind: WeightDecayKind,
    pub beta1: f64,
    pub beta2: f64,
}

/// Statistics of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepStats {
    /// Global norm of the gradients before clipping.
    pub grad_norm: f64,
}

/// Adam with the Keras formula
/// `p −= lr · √(1 − β₂ᵗ) / (1 − β₁ᵗ) · m / (√v + eps)`
/// (eps outside the bias correction, unlike PyTorch's Adam), gradients clipped to a global
/// norm first, and — with decoupled weight decay — `p −= wd · lr · p` applied before the Adam
/// update, as DreamerV2's optimizer does (for every parameter, biases and norms included).
#[derive(Debug)]
pub struct Adam {
    pub config: AdamConfig,
    /// `(name, parameter)` in a fixed order.
    pub params: Vec<(String, Tensor)>,
    /// First and second moments, one per parameter.
    pub m: Vec<Tensor>,
    pub v: Vec<Tensor>,
    /// Steps taken (t of the bias correction).
    pub step: i64,
}

impl Adam {
    pub fn new(config: AdamConfig, mut params: Vec<(String, Tensor)>) -> Self {
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let m = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let v = params.iter().map(|(_, p)| p.zeros_like()).collect();
        Adam {
            config,
            params,
            m,
            v,
            step: 0,
        }
    }

    /// Clears the gradients of this optimizer's parameters.
    pub fn zero_grad(&self) {
        for (_, p) in &self.params {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.detach_().zero_();
            }
        }
    }

    /// Global L2 norm of the current gradients (undefined gradients count as zero).
    pub fn grad_norm(&self) -> f64 {
        let sq: Vec<Tensor> = self
            .params
            .iter()
            .map(|(_, p)| p.grad())
            .filter(|g| g.defined())
            .map(|g| g.square().sum(Kind::Float))
            .collect();
        if sq.is_empty() {
            return 0.0;
        }
        Tensor::stack(&sq, 0)
            .sum(Kind::Float)
            .sqrt()
            .double_value(&[])
    }

    /// One update from the current gradients.
    pub fn step(&mut self) -> StepStats {
        let c = self.config;
        let grad_norm = self.grad_norm();
        let scale = if c.clip > 0.0 && grad_norm > c.clip {
            c.clip / grad_norm
        } else {
            1.0
        };
        self.step += 1;
        let t = self.step as i32;
        let lr_t = c.lr * (1.0 - c.beta2.powi(t)).sqrt() / (1.0 - c.beta1.powi(t));
        let decay = match c.weight_decay_kind {
            WeightDecayKind::Decoupled => c.weight_decay * c.lr,
            WeightDecayKind::None => 0.0,
        };
        tch::no_grad(|| {
            for (i, (_, p)) in self.params.iter().enumerate() {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let g = if scale != 1.0 { g * scale } else { g };
                let mut p = p.shallow_clone();
                if decay != 0.0 {
                    let _ = p.g_mul_scalar_(1.0 - decay);
                }
                let m = &mut self.m[i];
                let _ = m.g_mul_scalar_(c.beta1);
                let _ = m.g_add_(&(&g * (1.0 - c.beta1)));
                let v = &mut self.v[i];
                let _ = v.g_mul_scalar_(c.beta2);
                let _ = v.g_add_(&(g.square() * (1.0 - c.beta2)));
                let update = &*m / (v.sqrt() + c.eps) * lr_t;
                let _ = p.g_sub_(&update);
            }
        });
        StepStats { grad_norm }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(clip: f64, wd: f64) -> AdamConfig {
        AdamConfig {
            lr: 0.1,
            eps: 1e-5,
            clip,
            weight_decay: wd,
            weight_decay_kind: WeightDecayKind::Decoupled,
            beta1: 0.9,
            beta2: 0.999,
        }
    }

    #[test]
    fn two_steps_follow_the_keras_formula_by_hand() {
        let p = Tensor::from_slice(&[1.0f32, -2.0]).set_requires_grad(true);
        let mut opt = Adam::new(config(0.0, 0.0), vec![("p".into(), p.shallow_clone())]);
        let (mut x, mut m, mut v) = ([1.0f64, -2.0], [0.0f64; 2], [0.0f64; 2]);
        for t in 1..=2 {
            opt.zero_grad();
            // loss = Σ 3 p² → g = 6 p
            (p.square() * 3.0).sum(Kind::Float).backward();
            opt.step();
            let lr_t = 0.1 * (1.0 - 0.999f64.powi(t)).sqrt() / (1.0 - 0.9f64.powi(t));
            for i in 0..2 {
                let g = 6.0 * x[i];
                m[i] = 0.9 * m[i] + 0.1 * g;
                v[i] = 0.999 * v[i] + 0.001 * g * g;
                x[i] -= lr_t * m[i] / (v[i].sqrt() + 1e-5);
            }
        }
        for i in 0..2 {
            assert!(
                (p.double_value(&[i as i64]) - x[i]).abs() < 1e-5,
                "{} vs {}",
                p.double_value(&[i as i64]),
                x[i]
            );
        }
    }

    #[test]
    fn clipping_scales_to_the_global_norm_and_decay_shrinks_before_the_update() {
        // Gradients (3, 4) have norm 5; clip 1 gives (0.6, 0.8). With Adam's first step the
        // update is ±lr regardless of scale, so check the moments instead.
        let a = Tensor::from_slice(&[1.0f32]).set_requires_grad(true);
        let b = Tensor::from_slice(&[1.0f32]).set_requires_grad(true);
        let mut opt = Adam::new(
            config(1.0, 0.5),
            vec![
                ("a".into(), a.shallow_clone()),
                ("b".into(), b.shallow_clone()),
            ],
        );
        (&a * 3.0 + &b * 4.0).sum(Kind::Float).backward();
        let stats = opt.step();
        assert!((stats.grad_norm - 5.0).abs() < 1e-6);
        assert!((opt.m[0].double_value(&[0]) - 0.1 * 0.6).abs() < 1e-6);
        assert!((opt.m[1].double_value(&[0]) - 0.1 * 0.8).abs() < 1e-6);
        // p = (1 − wd·lr)·1 − lr·√(1−β₂)/(1−β₁) · m/(√v + eps)
        let (m, v) = (0.06f64, 0.001f64 * 0.36);
        let want = (1.0 - 0.5 * 0.1) - 0.1 * (0.001f64).sqrt() / 0.1 * m / (v.sqrt() + 1e-5);
        assert!((a.double_value(&[0]) - want).abs() < 1e-5);
    }
}
