//! Behaviour learning in imagination: the actor and critic, λ-returns, the slow critic
//! (spec §2, "Imagination" to "Critic").

use maps_config::{ActorAlignment, BehaviorConfig, HeadsConfig};
use tch::nn::Path;
use tch::{Kind, Tensor};

use crate::dist::{entropy, log_prob_onehot, normal_log_prob, sample_onehot_st};
use crate::nets::{Compute, Mlp};
use crate::rssm::State;
use crate::world_model::WorldModel;

/// The uniform noise one imagination consumes (the sampling hook of the parity tests).
#[derive(Debug)]
pub struct ImagNoise {
    /// `[H, N]`: one action sample per step.
    pub action: Tensor,
    /// `[H, N, S]` (`[H − 1, N, S]` suffices for the release alignment): prior samples.
    pub stoch: Tensor,
}

impl ImagNoise {
    /// Fresh noise from libtorch's generator.
    pub fn rand(horizon: i64, n: i64, stoch: i64, device: tch::Device) -> Self {
        ImagNoise {
            action: Tensor::rand([horizon, n], (Kind::Float, device)),
            stoch: Tensor::rand([horizon, n, stoch], (Kind::Float, device)),
        }
    }
}

/// What one behaviour loss computation returns.
#[derive(Debug)]
pub struct BehaviorOutput {
    pub actor_loss: Tensor,
    pub critic_loss: Tensor,
    /// λ-returns `[H − 1, N]` (release) or `[H, N]` (tf).
    pub target: Tensor,
    /// `cumprod([1, disc[:-1]])`, `[H, N]` (release) or `[H + 1, N]` (tf).
    pub weight: Tensor,
    /// Mean policy entropy over the imagined states the actor loss uses.
    pub entropy: Tensor,
    /// Mean imagined reward.
    pub reward: Tensor,
}

/// The actor (`actor`), critic (`critic`) and slow critic (`slow_critic`), MLPs on the model
/// features. The slow critic is a hard copy of the critic every `slow_critic_update` updates,
/// starting with the first (as DreamerV2: before that it has its own initialisation).
#[derive(Debug)]
pub struct ActorCritic {
    pub actor: Mlp,
    pub critic: Mlp,
    pub slow_critic: Mlp,
    /// Critic updates so far (drives the slow-critic copies).
    pub updates: i64,
}

impl ActorCritic {
    pub fn new(
        root: &Path,
        feat: i64,
        actions: i64,
        heads: &HeadsConfig,
        compute: Compute,
    ) -> Self {
        let (l, u) = (heads.layers, heads.units as i64);
        let actor = Mlp::new(&(root / "actor"), feat, l, u, Some(actions), compute);
        let critic = Mlp::new(&(root / "critic"), feat, l, u, Some(1), compute);
        let slow_critic = Mlp::new(&(root / "slow_critic"), feat, l, u, Some(1), compute);
        for p in mlp_params(&slow_critic) {
            let _ = p.set_requires_grad(false);
        }
        ActorCritic {
            actor,
            critic,
            slow_critic,
            updates: 0,
        }
    }

    /// Imagines `horizon` steps from `start` (detached; `N` states) with the world model frozen,
    /// and returns the actor and critic losses. `start_terminal` `[N]` (0/1) is only read by the
    /// tf alignment, which replaces the first predicted discount by the true one.
    pub fn losses(
        &self,
        wm: &WorldModel,
        start: &State,
        start_terminal: &Tensor,
        noise: &ImagNoise,
        cfg: &BehaviorConfig,
    ) -> BehaviorOutput {
        let horizon = cfg.horizon as i64;
        let release = cfg.actor_alignment == ActorAlignment::Release;
        let (lam, eta) = (cfg.lambda, cfg.actor_entropy);
        // Nothing below needs gradients except the actor and critic forwards at the end: the
        // REINFORCE estimator treats the sampled actions and the returns as constants.
        let (feat, action, target, weight, value, reward, policy) = tch::no_grad(|| {
            // The imagined stochastic states are exact one-hot samples; the rollout and the
            // heads that need no gradient read them by class index (`forward_onehot`), the
            // actor and critic, which are trained, by the dense features.
            let rssm = &wm.rssm;
            let classes = rssm.sizes.classes;
            let weights = rssm.imagination_weights();
            let start = start.detach();
            let mut deter = start.deter.shallow_clone();
            let mut index = rssm.stoch_index(&start.stoch);
            let mut feats = vec![start.feat()];
            let mut indices = vec![index.shallow_clone()];
            let mut actions = vec![];
            // The actor's logits at the first H − 1 states are exactly the ones its loss needs
            // (in both alignments), so they are computed once, with gradients, here.
            let mut policy = vec![];
            if !release {
                let n = deter.size()[0];
                actions.push(Tensor::zeros(
                    [n, rssm.sizes.actions],
                    (Kind::Float, deter.device()),
                ));
            }
            for k in 0..horizon {
                let feat_k = feats.last().unwrap();
                let logits = if k < horizon - 1 {
                    let logits = tch::with_grad(|| self.actor.forward(feat_k));
                    policy.push(logits.shallow_clone());
                    logits.detach()
                } else {
                    self.actor.forward(feat_k)
                };
                let a = sample_onehot_st(&logits, &noise.action.get(k));
                // Release: H states, the action taken at state k stored at k, the last
                // successor dropped. tf: H + 1 states, the action that led to state k at k.
                if !release || k < horizon - 1 {
                    (deter, index) =
                        rssm.img_step_index(&weights, &deter, &index, &a, &noise.stoch.get(k));
                    feats.push(Tensor::cat(
                        &[rssm.stoch_onehot(&index), deter.shallow_clone()],
                        -1,
                    ));
                    indices.push(index.shallow_clone());
                }
                actions.push(a);
            }
            let feat = Tensor::stack(&feats, 0);
            let action = Tensor::stack(&actions, 0);
            // The features are `[one-hot, deter]`: the heads read the indices and a view of h.
            let stoch_flat = rssm.sizes.stoch_flat();
            let deter = feat.narrow(-1, stoch_flat, feat.size()[2] - stoch_flat);
            let index = Tensor::stack(&indices, 0);
            let head = |m: &Mlp| m.forward_onehot(&index, classes, &deter).squeeze_dim(-1);
            let reward = head(&wm.reward);
            let mut disc = head(&wm.discount).sigmoid();
            if !release {
                let first = (start_terminal.neg() + 1.0) * cfg.discount;
                disc = Tensor::cat(&[first.unsqueeze(0), disc.narrow(0, 1, horizon)], 0);
            }
            let value = head(&self.slow_critic);
            let len = feat.size()[0];
            let target = lambda_return(
                &reward.narrow(0, 0, len - 1),
                &value.narrow(0, 0, len - 1),
                &disc.narrow(0, 0, len - 1),
                &value.get(len - 1),
                lam,
            );
            let weight = Tensor::cat(
                &[disc.narrow(0, 0, 1).ones_like(), disc.narrow(0, 0, len - 1)],
                0,
            )
            .cumprod(0, Kind::Float);
            (
                feat,
                action,
                target,
                weight,
                value,
                reward.mean(Kind::Float),
                policy,
            )
        });
        // Stacked with gradients enabled, so that the actor loss reaches the actor.
        let policy = Tensor::stack(&policy, 0);
        let len = feat.size()[0];
        let v = self
            .critic
            .forward(&feat.narrow(0, 0, len - 1))
            .squeeze_dim(-1);
        let ent = entropy(&policy);
        let actor_loss = if release {
            // Online critic as baseline, advantage at the action's own index t.
            let logp = log_prob_onehot(&policy, &action.narrow(0, 0, len - 1));
            let objective = logp * (&target - v.detach()) + &ent * eta;
            -(weight.narrow(0, 0, len - 1) * objective).mean(Kind::Float)
        } else {
            // Slow critic as baseline; the return of the action taken at t is target[t + 1].
            let logp = log_prob_onehot(&policy, &action.narrow(0, 1, len - 2));
            let baseline = value.narrow(0, 0, len - 2);
            let objective = logp * (target.narrow(0, 1, len - 2) - baseline) + &ent * eta;
            -(weight.narrow(0, 0, len - 2) * objective).mean(Kind::Float)
        };
        let critic_loss =
            -(normal_log_prob(&v, &target) * weight.narrow(0, 0, len - 1)).mean(Kind::Float);
        BehaviorOutput {
            actor_loss,
            critic_loss,
            target,
            weight,
            entropy: ent.detach().mean(Kind::Float),
            reward,
        }
    }

    /// Counts one critic update; copies the critic into the slow critic on updates
    /// `0, k, 2k, …` (`k = slow_critic_update`), after the critic's optimizer step.
    pub fn after_critic_step(&mut self, slow_critic_update: usize) {
        if self.updates % slow_critic_update as i64 == 0 {
            tch::no_grad(|| {
                for (mut d, s) in mlp_params(&self.slow_critic)
                    .into_iter()
                    .zip(mlp_params(&self.critic))
                {
                    d.copy_(&s);
                }
            });
        }
        self.updates += 1;
    }
}

/// The parameters of an MLP in layer order (weight, bias, …).
fn mlp_params(m: &Mlp) -> Vec<Tensor> {
    m.hidden
        .iter()
        .chain(m.out.iter())
        .flat_map(|l| [l.weight.shallow_clone(), l.bias.shallow_clone()])
        .collect()
}

/// λ-returns, computed backwards from the bootstrap value:
/// `R_t = r_t + d_t · ((1 − λ) · v_{t+1} + λ · R_{t+1})`, with `v_T = R_T = bootstrap`.
///
/// # Shapes
/// `reward, value, pcont: [T, N]`, `bootstrap: [N]` → `[T, N]`.
pub fn lambda_return(
    reward: &Tensor,
    value: &Tensor,
    pcont: &Tensor,
    bootstrap: &Tensor,
    lambda: f64,
) -> Tensor {
    let t_len = reward.size()[0];
    let next_values = Tensor::cat(&[value.narrow(0, 1, t_len - 1), bootstrap.unsqueeze(0)], 0);
    let inputs = reward + pcont * next_values * (1.0 - lambda);
    let mut agg = bootstrap.shallow_clone();
    let mut out = Vec::with_capacity(t_len as usize);
    for t in (0..t_len).rev() {
        agg = inputs.get(t) + pcont.get(t) * lambda * &agg;
        out.push(agg.shallow_clone());
    }
    out.reverse();
    Tensor::stack(&out, 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lambda_returns_match_hand_computation() {
        // T = 2, N = 1: R_1 = r_1 + d_1 · b; R_0 = r_0 + d_0 · ((1 − λ) v_1 + λ R_1).
        let (r0, r1, v0, v1, d0, d1, b, lam) = (1.0, 2.0, 0.5, 0.25, 0.9, 0.8, 3.0, 0.95);
        let reward = Tensor::from_slice(&[r0 as f32, r1 as f32]).unsqueeze(1);
        let value = Tensor::from_slice(&[v0 as f32, v1 as f32]).unsqueeze(1);
        let pcont = Tensor::from_slice(&[d0 as f32, d1 as f32]).unsqueeze(1);
        let boot = Tensor::from_slice(&[b as f32]);
        let ret = lambda_return(&reward, &value, &pcont, &boot, lam);
        let big_r1 = r1 + d1 * b;
        let big_r0 = r0 + d0 * ((1.0 - lam) * v1 + lam * big_r1);
        assert!((ret.double_value(&[1, 0]) - big_r1).abs() < 1e-5);
        assert!((ret.double_value(&[0, 0]) - big_r0).abs() < 1e-5);
    }

    #[test]
    fn lambda_zero_is_the_one_step_return_and_lambda_one_the_monte_carlo_return() {
        let reward = Tensor::from_slice(&[1.0f32, 1.0, 1.0]).unsqueeze(1);
        let value = Tensor::from_slice(&[10.0f32, 20.0, 30.0]).unsqueeze(1);
        let pcont = Tensor::from_slice(&[0.5f32, 0.5, 0.5]).unsqueeze(1);
        let boot = Tensor::from_slice(&[40.0f32]);
        let one_step = lambda_return(&reward, &value, &pcont, &boot, 0.0);
        let want = [1.0 + 0.5 * 20.0, 1.0 + 0.5 * 30.0, 1.0 + 0.5 * 40.0];
        for (t, w) in want.iter().enumerate() {
            assert!((one_step.double_value(&[t as i64, 0]) - w).abs() < 1e-5);
        }
        let mc = lambda_return(&reward, &value, &pcont, &boot, 1.0);
        assert!((mc.double_value(&[0, 0]) - (1.0 + 0.5 + 0.25 + 0.125 * 40.0)).abs() < 1e-5);
    }
}
