//! Evaluation episodes with the greedy policy, and their summary statistics.

use maps_replay::rng::derive_seed;
use serde::{Deserialize, Serialize};

use crate::agent::{ActMode, Agent};
use crate::error::ExperimentError;
use crate::pool::{EnvPool, PoolError};

/// One finished evaluation episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalEpisode {
    /// The episode's index in the run's sequence of evaluation episodes (fixes its seed).
    pub index: u64,
    pub ret: f64,
    pub length: u64,
}

/// Runs `episodes` episodes on environment 0 of `pool` acting in `mode` (in-training
/// evaluations use [`ActMode::Eval`], the greedy policy), numbered from `first_index`. Episode `i` is reset with `derive_seed(seed, purpose, i)`, so the same seed
/// and purpose give the same layouts whenever the evaluation runs. The agent sees env index 0
/// in `mode`.
pub fn evaluate(
    agent: &mut dyn Agent,
    pool: &mut dyn EnvPool,
    episodes: u64,
    seed: u64,
    purpose: &str,
    first_index: u64,
    mode: ActMode,
) -> Result<Vec<EvalEpisode>, ExperimentError> {
    let task = pool.id().to_string();
    let failed = |source| ExperimentError::Env {
        task: task.clone(),
        source,
    };
    let mut out = Vec::with_capacity(episodes as usize);
    for index in first_index..first_index + episodes {
        let mut obs = one(pool.reset(&[(0, derive_seed(seed, purpose, index))])).map_err(failed)?;
        let mut is_first = true;
        let (mut ret, mut length) = (0.0, 0u64);
        loop {
            let actions = agent.act(mode, std::slice::from_ref(&obs), &[is_first]);
            let &[action] = actions.as_slice() else {
                return Err(ExperimentError::AgentContract {
                    got: actions.len(),
                    expected: 1,
                });
            };
            let step = one(pool.step(&[(0, action)])).map_err(failed)?;
            ret += step.reward;
            length += 1;
            is_first = false;
            let done = step.done();
            obs = step.obs;
            if done {
                break;
            }
        }
        out.push(EvalEpisode { index, ret, length });
    }
    Ok(out)
}

/// The single result of a one-environment pool call.
fn one<T>(results: Result<Vec<T>, PoolError>) -> Result<T, PoolError> {
    let mut results = results?;
    if results.len() != 1 {
        return Err(PoolError::Count {
            got: results.len(),
            expected: 1,
        });
    }
    Ok(results.pop().expect("one result"))
}

/// Mean and spread of episode returns.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReturnStats {
    pub episodes: u64,
    pub mean: f64,
    /// Sample standard deviation (n − 1 in the denominator; 0 for one episode).
    pub std: f64,
    /// Half-width of the normal-approximation 95% interval of the mean, 1.96 · std / √n.
    pub ci95: f64,
    pub min: f64,
    pub max: f64,
    pub mean_length: f64,
}

impl ReturnStats {
    /// Statistics of the episodes' returns; `None` when there are none.
    pub fn of(episodes: &[EvalEpisode]) -> Option<Self> {
        let n = episodes.len();
        if n == 0 {
            return None;
        }
        let returns: Vec<f64> = episodes.iter().map(|e| e.ret).collect();
        let mean = returns.iter().sum::<f64>() / n as f64;
        let std = if n > 1 {
            (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        Some(ReturnStats {
            episodes: n as u64,
            mean,
            std,
            ci95: 1.96 * std / (n as f64).sqrt(),
            min: returns.iter().copied().fold(f64::INFINITY, f64::min),
            max: returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            mean_length: episodes.iter().map(|e| e.length as f64).sum::<f64>() / n as f64,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_known_returns() {
        let eps: Vec<EvalEpisode> = [1.0, 2.0, 3.0, 4.0]
            .iter()
            .enumerate()
            .map(|(i, &r)| EvalEpisode {
                index: i as u64,
                ret: r,
                length: 10,
            })
            .collect();
        let s = ReturnStats::of(&eps).unwrap();
        assert_eq!((s.mean, s.min, s.max, s.mean_length), (2.5, 1.0, 4.0, 10.0));
        assert!((s.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((s.ci95 - 1.96 * s.std / 2.0).abs() < 1e-12);
        assert!(ReturnStats::of(&[]).is_none());
    }
}
