//! Several environments of one task stepped together, with Gymnasium's vector semantics:
//! `autoreset_mode` NEXT_STEP (Gymnasium 1.x's default), as `gymnasium.vector.SyncVectorEnv`
//! does it.
//!
//! An environment whose episode ended (terminated or truncated) on one step is reset on the
//! next: that step ignores its action and returns the reset observation with reward 0 and both
//! flags false. The Python `maps.make_vec` steps this with the GIL released; it does no Python
//! work of its own.

use maps_env::doorkey::GridObs;
use maps_env::Env;

use crate::error::ApiError;
use crate::task::{self, TaskSpec};

/// `n` environments of one task and the latest observation of each.
pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    spec: TaskSpec,
    /// The environments whose episode ended on the last step: the next step resets them.
    autoreset: Vec<bool>,
    /// `[n, obs_len]`: what the last reset or step returned, environment by environment.
    obs: Vec<u8>,
    /// `[n, aux_len]`: each environment's grid record after the last call, when recorded.
    aux: Option<Vec<u8>>,
    /// Which environments were reset at least once (stepping one that was not is refused
    /// before any environment moves).
    was_reset: Vec<bool>,
}

impl std::fmt::Debug for VecEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VecEnv")
            .field("task", &self.spec.info.id)
            .field("num_envs", &self.envs.len())
            .finish_non_exhaustive()
    }
}

/// What one step returns besides the observations ([`VecEnv::obs`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepOut {
    pub reward: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
}

impl VecEnv {
    /// `seeds.len()` environments of task `id` (any id [`task::make`] takes), environment `i`
    /// seeded with `seeds[i]`, with observation `obs`; `record_aux` keeps each step's grid
    /// record ([`VecEnv::aux`]).
    pub fn new(
        id: &str,
        seeds: &[u64],
        obs: Option<GridObs>,
        record_aux: bool,
    ) -> Result<VecEnv, ApiError> {
        if seeds.is_empty() {
            return Err(ApiError::NoEnvs(0));
        }
        let envs = seeds
            .iter()
            .map(|&s| task::make(id, s, obs))
            .collect::<Result<Vec<_>, _>>()?;
        let spec = TaskSpec::of_env(envs[0].as_ref());
        let n = envs.len();
        Ok(VecEnv {
            obs: vec![0; n * spec.observation_space.len()],
            aux: (record_aux && spec.aux_len > 0).then(|| vec![0; n * spec.aux_len]),
            autoreset: vec![false; n],
            was_reset: vec![false; n],
            envs,
            spec,
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: a vector env has at least one environment.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The task's spaces and aux length.
    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    /// `[n, obs_len]` u8: every environment's latest observation, in the task's layout.
    pub fn obs(&self) -> &[u8] {
        &self.obs
    }

    /// `[n, aux_len]` u8: every environment's grid record after the last call, if recorded.
    pub fn aux(&self) -> Option<&[u8]> {
        self.aux.as_deref()
    }

    /// Gymnasium's `reset(seed=…, options={"reset_mask": mask})`: resets environment `i` with
    /// `seeds[i]` (`None` continues its stream) where `mask` is true (everywhere without a
    /// mask), and forgets their pending autoresets. The others keep their last observation.
    pub fn reset(&mut self, seeds: &[Option<u64>], mask: Option<&[bool]>) -> Result<(), ApiError> {
        let n = self.len();
        self.check_count("seeds", seeds.len())?;
        if let Some(m) = mask {
            self.check_count("reset_mask", m.len())?;
        }
        let len = self.spec.observation_space.len();
        for i in 0..n {
            if mask.is_some_and(|m| !m[i]) {
                continue;
            }
            let obs = self.envs[i].reset(seeds[i])?;
            self.obs[i * len..(i + 1) * len].copy_from_slice(&obs.data);
            self.autoreset[i] = false;
            self.was_reset[i] = true;
            self.record_aux(i);
        }
        Ok(())
    }

    /// One step of every environment: environment `i` takes `actions[i]`, or, when its episode
    /// ended on the previous step, is reset instead (its action ignored, reward 0, flags false).
    /// Every action is checked before any environment moves, so a refused call changes
    /// nothing.
    pub fn step(&mut self, actions: &[i64], out: &mut StepOut) -> Result<(), ApiError> {
        let n = self.len();
        self.check_count("actions", actions.len())?;
        if self.was_reset.contains(&false) {
            return Err(ApiError::Env(maps_env::EnvError::NotReset));
        }
        let n_actions = self.spec.n_actions;
        for (i, &a) in actions.iter().enumerate() {
            if !self.autoreset[i] && !(0..n_actions as i64).contains(&a) {
                return Err(ApiError::Action {
                    at: format!("environment {i}"),
                    action: a,
                    n: n_actions,
                });
            }
        }
        out.reward.resize(n, 0.0);
        out.terminated.resize(n, false);
        out.truncated.resize(n, false);
        let len = self.spec.observation_space.len();
        for i in 0..n {
            let dst = &mut self.obs[i * len..(i + 1) * len];
            if self.autoreset[i] {
                let obs = self.envs[i].reset(None)?;
                dst.copy_from_slice(&obs.data);
                out.reward[i] = 0.0;
                out.terminated[i] = false;
                out.truncated[i] = false;
                self.autoreset[i] = false;
            } else {
                let step = self.envs[i].step(actions[i] as usize)?;
                dst.copy_from_slice(&step.obs.data);
                out.reward[i] = step.reward;
                out.terminated[i] = step.terminated;
                out.truncated[i] = step.truncated;
                self.autoreset[i] = step.done();
            }
            self.record_aux(i);
        }
        Ok(())
    }

    fn check_count(&self, what: &'static str, got: usize) -> Result<(), ApiError> {
        if got == self.len() {
            Ok(())
        } else {
            Err(ApiError::Count {
                what,
                got,
                want: self.len(),
            })
        }
    }

    fn record_aux(&mut self, i: usize) {
        let len = self.spec.aux_len;
        if let (Some(buf), Some(a)) = (self.aux.as_mut(), self.envs[i].aux()) {
            buf[i * len..(i + 1) * len].copy_from_slice(&a);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maps_env::Observation;

    /// One environment stepped by hand with NEXT_STEP autoreset, for comparison.
    struct Reference {
        env: Box<dyn Env>,
        done: bool,
    }

    impl Reference {
        fn step(&mut self, a: usize) -> (Observation, f64, bool, bool) {
            if self.done {
                self.done = false;
                return (self.env.reset(None).unwrap(), 0.0, false, false);
            }
            let s = self.env.step(a).unwrap();
            self.done = s.done();
            (s.obs, s.reward, s.terminated, s.truncated)
        }
    }

    #[test]
    fn steps_reset_the_step_after_an_episode_ends() {
        let seeds = [3, 4, 5];
        let mut v = VecEnv::new("MiniGrid-DoorKey-5x5-v0", &seeds, None, true).unwrap();
        let mut refs: Vec<Reference> = seeds
            .iter()
            .map(|&s| Reference {
                env: task::make("MiniGrid-DoorKey-5x5-v0", s, None).unwrap(),
                done: false,
            })
            .collect();
        v.reset(&[None; 3], None).unwrap();
        for r in &mut refs {
            r.env.reset(None).unwrap();
        }
        let mut rng = maps_replay::Rng::new(1);
        let mut out = StepOut::default();
        let (mut ends, mut autoresets) = (0, 0);
        for _ in 0..900 {
            let actions: Vec<i64> = (0..3).map(|_| rng.index(7) as i64).collect();
            let pending: Vec<bool> = refs.iter().map(|r| r.done).collect();
            v.step(&actions, &mut out).unwrap();
            for (i, r) in refs.iter_mut().enumerate() {
                let (obs, reward, term, trunc) = r.step(actions[i] as usize);
                assert_eq!(&v.obs()[i * 147..(i + 1) * 147], &obs.data[..]);
                assert_eq!(
                    (out.reward[i], out.terminated[i], out.truncated[i]),
                    (reward, term, trunc)
                );
                assert_eq!(
                    &v.aux().unwrap()[i * 102..(i + 1) * 102],
                    &r.env.aux().unwrap()[..]
                );
                ends += usize::from(term || trunc);
                autoresets += usize::from(pending[i]);
            }
        }
        // 2,700 random steps at 250 steps per episode: about ten truncations, each followed by
        // an autoreset step.
        assert!(ends >= 8 && autoresets >= 8, "{ends} {autoresets}");
    }

    #[test]
    fn masked_resets_keep_the_other_observations_and_seeds_reproduce() {
        let mut v = VecEnv::new("microgrid", &[1, 2], None, false).unwrap();
        assert!(v.aux().is_none());
        v.reset(&[Some(7), Some(7)], None).unwrap();
        let (a, b) = (v.obs()[..147].to_vec(), v.obs()[147..].to_vec());
        assert_eq!(a, b, "the same seed gives the same layout");
        let mut out = StepOut::default();
        v.step(&[1, 1], &mut out).unwrap();
        let turned = v.obs()[147..].to_vec();
        v.reset(&[Some(7), None], Some(&[true, false])).unwrap();
        assert_eq!(&v.obs()[..147], &a[..]);
        assert_eq!(
            &v.obs()[147..],
            &turned[..],
            "an unmasked env keeps its observation"
        );
    }

    #[test]
    fn refused_calls_change_nothing() {
        let mut v = VecEnv::new("microgrid", &[1, 2], None, false).unwrap();
        let mut out = StepOut::default();
        let e = v.step(&[0, 0], &mut out).unwrap_err();
        assert!(
            matches!(e, ApiError::Env(maps_env::EnvError::NotReset)),
            "{e}"
        );
        v.reset(&[None, None], None).unwrap();
        let before = v.obs().to_vec();
        for bad in [vec![2, 7], vec![-1, 2]] {
            let e = v.step(&bad, &mut out).unwrap_err();
            assert!(matches!(e, ApiError::Action { .. }), "{e}");
        }
        assert!(matches!(
            v.step(&[2], &mut out).unwrap_err(),
            ApiError::Count { .. }
        ));
        assert_eq!(v.obs(), &before[..]);
        assert!(matches!(
            VecEnv::new("microgrid", &[], None, false).unwrap_err(),
            ApiError::NoEnvs(0)
        ));
    }
}
