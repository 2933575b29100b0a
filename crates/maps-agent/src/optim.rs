//! Adam as DreamerV2 uses it (Keras-style epsilon), with global-norm clipping and decoupled
//! weight decay, one optimizer per parameter group (model, actor, critic).

use maps_config::WeightDecayKind;
use tch::{Kind, Tensor};

use crate::nets::cpu;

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
            if !g.defined() {
                continue;
            }
            // SAFETY: a gradient is a tensor of its own, and nothing reads it between steps.
            match unsafe { cpu::floats_in_place(&mut g) } {
                Some(values) => values.fill(0.0),
                None => {
                    let _ = g.detach_().zero_();
                }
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
        let k = Coefficients {
            scale,
            keep: 1.0 - decay,
            beta1: c.beta1,
            beta2: c.beta2,
            eps: c.eps,
            lr_t,
        };
        tch::no_grad(|| {
            for (i, (_, p)) in self.params.iter_mut().enumerate() {
                let g = p.grad();
                if g.defined() && !update_in_place(p, &g, &mut self.m[i], &mut self.v[i], &k) {
                    update_with_ops(p, &g, &mut self.m[i], &mut self.v[i], &k);
                }
            }
        });
        StepStats { grad_norm }
    }
}

/// One step's scalars; `scale` 1 skips the clipping's product and `keep` 1 the decay's.
struct Coefficients {
    scale: f64,
    /// `1 − wd·lr`.
    keep: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    lr_t: f64,
}

/// One parameter's update with libtorch's ops, on any device and type.
fn update_with_ops(p: &Tensor, g: &Tensor, m: &mut Tensor, v: &mut Tensor, k: &Coefficients) {
    let g = if k.scale != 1.0 {
        g * k.scale
    } else {
        g.shallow_clone()
    };
    let mut p = p.shallow_clone();
    if k.keep != 1.0 {
        let _ = p.g_mul_scalar_(k.keep);
    }
    let _ = m.g_mul_scalar_(k.beta1);
    let _ = m.g_add_(&(&g * (1.0 - k.beta1)));
    let _ = v.g_mul_scalar_(k.beta2);
    let _ = v.g_add_(&(g.square() * (1.0 - k.beta2)));
    let update = &*m / (v.sqrt() + k.eps) * k.lr_t;
    let _ = p.g_sub_(&update);
}

/// [`update_with_ops`] as two passes over contiguous CPU f32 memory, where `p`, `g`, `m` and
/// `v` all are (`false` otherwise, nothing done). The same operations in the same order, each
/// scalar rounded to f32 and each result rounded as libtorch's f32 kernels do, so the two give
/// the same bits (a test checks it); a parameter costs two passes and one op instead of a
/// dozen ops, each with its dispatch and a temporary.
fn update_in_place(
    p: &mut Tensor,
    g: &Tensor,
    m: &mut Tensor,
    v: &mut Tensor,
    k: &Coefficients,
) -> bool {
    let Some(g) = cpu::floats(g) else {
        return false;
    };
    let n = g.len();
    type Slices<'a> = (&'a mut [f32], &'a mut [f32], &'a mut [f32]);
    fn moments<'a>(p: &'a mut Tensor, m: &'a mut Tensor, v: &'a mut Tensor) -> Option<Slices<'a>> {
        // SAFETY: a parameter and its two moments are three tensors of their own (the
        // moments were made by `zeros_like`), none of them the gradient's storage; inside
        // `no_grad` after the backward, nothing else reads or writes them while these slices
        // live (each call's slices are dead before the next op or call).
        unsafe {
            Some((
                cpu::floats_in_place(p)?,
                cpu::floats_in_place(m)?,
                cpu::floats_in_place(v)?,
            ))
        }
    }
    let Some((pv, mv, vv)) =
        moments(p, m, v).filter(|(p, m, v)| [p.len(), m.len(), v.len()] == [n; 3])
    else {
        return false;
    };
    let f = |x: f64| x as f32;
    let (scale, keep, beta1, beta2) = (f(k.scale), f(k.keep), f(k.beta1), f(k.beta2));
    let (rest1, rest2, eps, lr_t) = (f(1.0 - k.beta1), f(1.0 - k.beta2), f(k.eps), f(k.lr_t));
    for i in 0..n {
        let g = if scale != 1.0 { g[i] * scale } else { g[i] };
        if keep != 1.0 {
            pv[i] *= keep;
        }
        mv[i] = mv[i] * beta1 + g * rest1;
        vv[i] = vv[i] * beta2 + (g * g) * rest2;
    }
    // libtorch's `sqrt` (MKL's vector maths on the CPU) is not always the correctly rounded
    // one that Rust's is: taking it keeps the bits of the ops' update.
    let root = v.sqrt();
    let (Some(root), Some((pv, mv, _))) = (cpu::floats(&root), moments(p, m, v)) else {
        unreachable!("the same tensors as above, and a new contiguous one")
    };
    for i in 0..n {
        pv[i] -= mv[i] / (root[i] + eps) * lr_t;
    }
    true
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

    /// The passes over memory against the libtorch ops, bit for bit: with and without
    /// clipping's scale and weight decay, over values of many magnitudes.
    #[test]
    fn the_update_in_place_is_the_ops_update_bit_for_bit() {
        tch::manual_seed(3);
        let (b1, b2) = (0.9f64, 0.999f64);
        for (scale, keep) in [
            (1.0, 1.0),
            (0.37, 1.0),
            (1.0, 1.0 - 1e-6 * 3e-4),
            (0.5, 0.99),
        ] {
            let k = Coefficients {
                scale,
                keep,
                beta1: b1,
                beta2: b2,
                eps: 1e-5,
                lr_t: 3e-4 * (1.0 - b2.powi(7)).sqrt() / (1.0 - b1.powi(7)),
            };
            let values = || Tensor::randn([4097], (Kind::Float, tch::Device::Cpu));
            let g = values() * values().exp();
            let (mut p, mut m) = (values(), values() * 0.1);
            let mut v = values().square() * 0.01;
            let (mut m_ops, mut v_ops, p_ops) = (m.copy(), v.copy(), p.copy());
            update_with_ops(&p_ops, &g, &mut m_ops, &mut v_ops, &k);
            assert!(update_in_place(&mut p, &g, &mut m, &mut v, &k));
            for (name, a, b) in [("p", &p, &p_ops), ("m", &m, &m_ops), ("v", &v, &v_ops)] {
                let (a, b) = (cpu::floats(a).unwrap(), cpu::floats(b).unwrap());
                let differ = a
                    .iter()
                    .zip(b)
                    .filter(|(x, y)| x.to_bits() != y.to_bits())
                    .count();
                assert_eq!(differ, 0, "{name}: {differ} of {} values differ", a.len());
            }
        }
    }

    #[test]
    fn a_strided_parameter_takes_the_ops() {
        let k = Coefficients {
            scale: 1.0,
            keep: 1.0,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
            lr_t: 0.1,
        };
        let mut p = Tensor::ones([3, 4], (Kind::Float, tch::Device::Cpu)).tr();
        let g = p.ones_like();
        let (mut m, mut v) = (p.zeros_like(), p.zeros_like());
        assert!(!update_in_place(&mut p, &g, &mut m, &mut v, &k));
        assert_eq!(m.sum(Kind::Float).double_value(&[]), 0.0);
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
