//! What the agent believes about the data it trains on, logged with every update so that a
//! relapse after take-off can be read from `metrics.jsonl` (docs/learning-check.md): the reward
//! and discount heads on the goal transitions of the batch, the critic against the returns the
//! batch's episodes really got, and the policy's entropy on real states.
//!
//! Everything here is computed without gradients and without drawing random numbers, so a
//! run's training is the same with or without these metrics. The numbers are plain means over
//! the batch's steps; a metric whose steps the batch lacks (no goal reached in it, say) is
//! left out of that update rather than reported as 0.

use maps_config::RewardTransform;
use maps_replay::SequenceBatch;
use tch::{Kind, Tensor};

/// How the episode of a batch step ends inside its sequence, as far as the sequence shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ending {
    /// The episode reaches a terminal step with a positive reward (DoorKey's goal).
    Success,
    /// It reaches a terminal step without reward.
    Failure,
    /// It is cut by the time limit (the next step starts a new episode, this one is not
    /// terminal): nothing more is earned.
    Timeout,
    /// The sequence ends first: the return is not known.
    Unknown,
}

/// Per batch step (batch-major, `b * length + t`): how its episode ends and, when it ends in
/// the sequence, the discounted return from that step,
/// `G_t = r̃_t + γ (1 − terminal_t) G_{t+1}` with `r̃` the transformed reward — the quantity the
/// critic's λ-return target estimates (the reward of arriving at a state belongs to it, as in
/// imagination).
#[derive(Clone, Debug, PartialEq)]
pub struct Outcomes {
    pub ending: Vec<Ending>,
    /// `G_t` where the ending is known, 0 otherwise.
    pub real_return: Vec<f64>,
}

/// The reward as the reward head and the critic see it.
pub fn transform(reward: f32, how: RewardTransform) -> f64 {
    match how {
        RewardTransform::Tanh => f64::from(reward).tanh(),
        RewardTransform::None => f64::from(reward),
    }
}

/// The endings and real returns of every step of `batch`, walking each sequence backwards.
pub fn outcomes(batch: &SequenceBatch, discount: f64, how: RewardTransform) -> Outcomes {
    let (b, t) = (batch.batch, batch.length);
    let mut ending = vec![Ending::Unknown; b * t];
    let mut real_return = vec![0.0; b * t];
    for s in 0..b {
        let mut next: (Ending, f64) = (Ending::Unknown, 0.0);
        for k in (0..t).rev() {
            let i = s * t + k;
            let r = transform(batch.reward[i], how);
            let episode_ends_here = k + 1 == t || batch.is_first[i + 1];
            next = if batch.is_terminal[i] {
                let how_ended = if batch.reward[i] > 0.0 {
                    Ending::Success
                } else {
                    Ending::Failure
                };
                (how_ended, r)
            } else if episode_ends_here {
                // The last step of the sequence continues past it; a new episode at k + 1
                // without a terminal step at k is a time limit.
                if k + 1 == t {
                    (Ending::Unknown, 0.0)
                } else {
                    (Ending::Timeout, r)
                }
            } else {
                (next.0, r + discount * next.1)
            };
            ending[i] = next.0;
            real_return[i] = if next.0 == Ending::Unknown {
                0.0
            } else {
                next.1
            };
        }
    }
    Outcomes {
        ending,
        real_return,
    }
}

/// Mean of the values where `mask` holds, as a named metric; nothing when it never holds.
fn masked_mean(name: &str, values: &[f64], mask: impl Fn(usize) -> bool) -> Option<(String, f64)> {
    let (sum, n) = values
        .iter()
        .enumerate()
        .filter(|(i, _)| mask(*i))
        .fold((0.0, 0usize), |(s, n), (_, v)| (s + v, n + 1));
    (n > 0).then(|| (name.to_string(), sum / n as f64))
}

/// A `[T, B]` tensor as a batch-major `Vec` (`b * T + t`).
fn batch_major(x: &Tensor) -> Vec<f64> {
    Vec::try_from(
        x.detach()
            .transpose(0, 1)
            .contiguous()
            .reshape([-1])
            .to_kind(Kind::Double)
            .to_device(tch::Device::Cpu),
    )
    .expect("a [T, B] tensor of floats")
}

/// The world model's beliefs on the batch it just trained on. `reward_pred` and
/// `discount_prob` are the heads' means `[T, B]` (the reward in its transformed scale, the
/// discount as the Bernoulli mean, whose target is `γ` or 0):
///
/// - `goal_share`: the share of the batch's steps that earn a reward (how much success the
///   replay holds, as the model sees it);
/// - `reward_pred_goal` / `reward_target_goal`: the predicted and the true (transformed) reward
///   on those steps;
/// - `reward_pred_other`, `reward_pred_other_max`: the prediction on the other steps (a
///   reward that is not there is what imagination can exploit);
/// - `discount_pred_terminal`: the predicted discount on terminal steps (target 0), and
///   `discount_pred_other_min`, the lowest on the others (target `γ`).
pub fn model_beliefs(
    batch: &SequenceBatch,
    reward_pred: &Tensor,
    discount_prob: &Tensor,
    how: RewardTransform,
) -> Vec<(String, f64)> {
    let reward = batch_major(reward_pred);
    let discount = batch_major(discount_prob);
    let goal = |i: usize| batch.reward[i] > 0.0;
    let other = |i: usize| batch.reward[i] == 0.0 && !batch.is_first[i];
    let target: Vec<f64> = batch.reward.iter().map(|&r| transform(r, how)).collect();
    let steps = batch.reward.len().max(1) as f64;
    let mut out = vec![(
        "goal_share".to_string(),
        batch.reward.iter().filter(|&&r| r > 0.0).count() as f64 / steps,
    )];
    out.extend(masked_mean("reward_pred_goal", &reward, goal));
    out.extend(masked_mean("reward_target_goal", &target, goal));
    out.extend(masked_mean("reward_pred_other", &reward, other));
    let other_max = (0..reward.len())
        .filter(|&i| other(i))
        .map(|i| reward[i])
        .fold(f64::NEG_INFINITY, f64::max);
    if other_max.is_finite() {
        out.push(("reward_pred_other_max".into(), other_max));
    }
    out.extend(masked_mean("discount_pred_terminal", &discount, |i| {
        batch.is_terminal[i]
    }));
    let other_min = (0..discount.len())
        .filter(|&i| !batch.is_terminal[i])
        .map(|i| discount[i])
        .fold(f64::INFINITY, f64::min);
    if other_min.is_finite() {
        out.push(("discount_pred_other_min".into(), other_min));
    }
    out
}

/// The critic's and the actor's beliefs on the batch's real states: `value` and
/// `entropy` `[N]` for the imagination starts, which are every step but the last of each
/// sequence in batch-major order (`b * (T − 1) + t`).
///
/// - `value_post`: the mean critic value over them;
/// - `value_success` / `return_success`: value and real return `G_t` on the steps of episodes
///   that reach the goal inside their sequence;
/// - `value_timeout`: the value on steps of episodes that run out of time inside their
///   sequence (their real return is 0 but for the reward of their last step);
/// - `actor_entropy_post`: the policy's entropy on real states (`actor_entropy` is on
///   imagined ones).
pub fn value_beliefs(
    outcomes: &Outcomes,
    length: usize,
    value: &Tensor,
    entropy: &Tensor,
) -> Vec<(String, f64)> {
    let value: Vec<f64> = Vec::try_from(
        value
            .detach()
            .to_kind(Kind::Double)
            .to_device(tch::Device::Cpu),
    )
    .expect("an [N] tensor of values");
    let per_seq = length - 1;
    // Index into the batch's steps of the n-th start.
    let step = |n: usize| (n / per_seq) * length + n % per_seq;
    let ending = |n: usize| outcomes.ending[step(n)];
    let real: Vec<f64> = (0..value.len())
        .map(|n| outcomes.real_return[step(n)])
        .collect();
    let mut out = vec![
        ("value_post".to_string(), mean(&value)),
        (
            "actor_entropy_post".to_string(),
            entropy.detach().mean(Kind::Float).double_value(&[]),
        ),
    ];
    out.extend(masked_mean("value_success", &value, |n| {
        ending(n) == Ending::Success
    }));
    out.extend(masked_mean("return_success", &real, |n| {
        ending(n) == Ending::Success
    }));
    out.extend(masked_mean("value_timeout", &value, |n| {
        ending(n) == Ending::Timeout
    }));
    out
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use maps_env::ObsKind;

    /// One sequence of `rewards` with the given flags, observations empty.
    fn batch(rewards: &[f32], first: &[bool], terminal: &[bool]) -> SequenceBatch {
        let t = rewards.len();
        let mut b = SequenceBatch::empty(ObsKind::Symbolic, [1, 1, 1], t);
        b.batch = 1;
        b.obs = vec![0; t];
        b.action = vec![0; t];
        b.reward = rewards.to_vec();
        b.is_first = first.to_vec();
        b.is_last = vec![false; t];
        b.is_terminal = terminal.to_vec();
        b.task = vec![0];
        b
    }

    #[test]
    fn returns_follow_each_episode_to_its_end_inside_the_sequence() {
        // Steps 0–2: an episode that reaches the goal at step 2 (reward 0.8); steps 3–4: one
        // cut by the time limit at 4 (step 5 starts another); step 5: unknown.
        let b = batch(
            &[0.0, 0.0, 0.8, 0.0, 0.0, 0.0],
            &[true, false, false, true, false, true],
            &[false, false, true, false, false, false],
        );
        let o = outcomes(&b, 0.5, RewardTransform::None);
        use Ending::*;
        assert_eq!(
            o.ending,
            vec![Success, Success, Success, Timeout, Timeout, Unknown]
        );
        // G_2 = 0.8, G_1 = 0 + 0.5·0.8, G_0 = 0.5·0.4.
        let expected = [0.2, 0.4, 0.8, 0.0, 0.0, 0.0];
        for (got, want) in o.real_return.iter().zip(expected) {
            // The rewards are f32: 0.8 is 0.800000011920929.
            assert!((got - want).abs() < 1e-7, "{:?}", o.real_return);
        }
        let tanh = outcomes(&b, 0.5, RewardTransform::Tanh);
        assert!((tanh.real_return[2] - 0.8f64.tanh()).abs() < 1e-7);
        // A terminal step without reward is a failure.
        let f = outcomes(
            &batch(&[0.0, 0.0], &[true, false], &[false, true]),
            0.9,
            RewardTransform::None,
        );
        assert_eq!(f.ending, vec![Failure, Failure]);
    }

    #[test]
    fn model_beliefs_are_means_over_the_masked_steps() {
        let b = batch(
            &[0.0, 0.0, 1.0, 0.0],
            &[true, false, false, true],
            &[false, false, true, false],
        );
        // [T, B] with B = 1.
        let reward = Tensor::from_slice(&[0.1f32, 0.3, 0.7, 0.2]).reshape([4, 1]);
        let discount = Tensor::from_slice(&[0.99f32, 0.97, 0.1, 0.98]).reshape([4, 1]);
        let m: std::collections::BTreeMap<String, f64> =
            model_beliefs(&b, &reward, &discount, RewardTransform::None)
                .into_iter()
                .collect();
        let close = |k: &str, v: f64| assert!((m[k] - v).abs() < 1e-6, "{k}: {} vs {v}", m[k]);
        close("goal_share", 0.25);
        close("reward_pred_goal", 0.7);
        close("reward_target_goal", 1.0);
        // The other steps: 1 only (0 and 3 start episodes).
        close("reward_pred_other", 0.3);
        close("reward_pred_other_max", 0.3);
        close("discount_pred_terminal", 0.1);
        close("discount_pred_other_min", 0.97);
        // No goal in the batch: the goal metrics are absent, not 0.
        let none = batch(&[0.0, 0.0], &[true, false], &[false, false]);
        let r = Tensor::from_slice(&[0.0f32, 0.0]).reshape([2, 1]);
        let keys: Vec<String> = model_beliefs(&none, &r, &r, RewardTransform::None)
            .into_iter()
            .map(|(k, _)| k)
            .collect();
        assert!(!keys
            .iter()
            .any(|k| k.contains("goal_") && k != "goal_share"));
    }

    #[test]
    fn value_beliefs_index_the_starts_of_each_sequence() {
        // Two sequences of 3 steps: starts are steps 0, 1 of each.
        let mut b = batch(
            &[0.0, 0.0, 1.0],
            &[true, false, false],
            &[false, false, true],
        );
        b.batch = 2;
        b.reward.extend([0.0, 0.0, 0.0]);
        b.is_first.extend([true, false, true]);
        b.is_terminal.extend([false, false, false]);
        let o = outcomes(&b, 0.5, RewardTransform::None);
        let value = Tensor::from_slice(&[0.4f32, 0.6, 0.9, 0.3]);
        let entropy = Tensor::from_slice(&[1.0f32, 1.0, 0.5, 0.5]);
        let m: std::collections::BTreeMap<String, f64> =
            value_beliefs(&o, 3, &value, &entropy).into_iter().collect();
        // Sequence 0 succeeds: starts 0, 1 with returns 0.25, 0.5; sequence 1 times out at
        // step 1 (step 2 starts another episode).
        assert!((m["value_success"] - 0.5).abs() < 1e-6);
        assert!((m["return_success"] - 0.375).abs() < 1e-12);
        assert!((m["value_timeout"] - 0.6).abs() < 1e-6);
        assert!((m["value_post"] - 0.55).abs() < 1e-6);
        assert!((m["actor_entropy_post"] - 0.75).abs() < 1e-6);
    }
}
