//! Shared test helpers: grid worlds with their aux records, episodes recorded as sequences.

#![allow(dead_code)]

use maps_augment::Rng;
use maps_env::doorkey::{DoorKey, DoorKeyConfig, GridObs};
use maps_env::{Env, ObsKind};
use maps_replay::Sequence;

pub fn doorkey(size: usize, obs: GridObs, seed: u64) -> Box<dyn Env> {
    Box::new(DoorKey::new(DoorKeyConfig::new(size, obs), seed))
}

pub fn microgrid(seed: u64) -> Box<dyn Env> {
    doorkey(5, GridObs::Symbolic, seed)
}

pub fn macrogrid(seed: u64) -> Box<dyn Env> {
    doorkey(8, GridObs::Rgb, seed)
}

/// Actions that move around a lot: mostly forward and turns, some pickups and toggles.
pub fn random_actions(n: usize, seed: u64) -> Vec<usize> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| [0, 1, 2, 2, 2, 3, 5][rng.index(7)])
        .collect()
}

/// Plays `actions` from `reset(Some(seed))` and records the episode (continuing with resets
/// after episode ends) as one sequence, aux included.
pub fn record(env: &mut dyn Env, seed: u64, actions: &[usize]) -> Sequence {
    let space = env.observation_space();
    let first = env.reset(Some(seed)).unwrap();
    let aux_len = env.aux().map_or(0, |a| a.len());
    let len = actions.len() + 1;
    let mut seq = Sequence::zeros(len, space.kind, space.shape, aux_len);
    let n = space.len();
    let put = |seq: &mut Sequence, t: usize, obs: &[u8], aux: Option<Vec<u8>>| {
        seq.obs[t * n..(t + 1) * n].copy_from_slice(obs);
        if let Some(a) = aux {
            seq.aux[t * aux_len..(t + 1) * aux_len].copy_from_slice(&a);
        }
    };
    put(&mut seq, 0, &first.data, env.aux());
    seq.is_first[0] = true;
    let mut done = false;
    for (i, &a) in actions.iter().enumerate() {
        let t = i + 1;
        if done {
            let obs = env.reset(None).unwrap();
            put(&mut seq, t, &obs.data, env.aux());
            seq.is_first[t] = true;
            done = false;
            continue;
        }
        let step = env.step(a).unwrap();
        put(&mut seq, t, &step.obs.data, env.aux());
        seq.action[t] = a as u32;
        seq.reward[t] = step.reward as f32;
        seq.is_last[t] = step.done();
        seq.is_terminal[t] = step.terminated;
        done = step.done();
    }
    seq
}

/// A synthetic "Atari-like" RGB or gray sequence: smooth gradients with moving blobs.
pub fn image_sequence(kind: ObsKind, len: usize, seed: u64) -> Sequence {
    let c = if kind == ObsKind::Gray { 1 } else { 3 };
    let shape = [64, 64, c];
    let mut seq = Sequence::zeros(len, kind, shape, 0);
    let mut rng = Rng::new(seed);
    for t in 0..len {
        let (bx, by) = (rng.index(60), rng.index(60));
        let frame = seq.obs_at_mut(t);
        for y in 0..64 {
            for x in 0..64 {
                for k in 0..c {
                    let blob = (x / 4 == bx / 4 && y / 4 == by / 4) as u8 * 120;
                    frame[(y * 64 + x) * c + k] = ((x * 2 + y + k * 40) as u8).wrapping_add(blob);
                }
            }
        }
        seq.is_first[t] = t == 0;
        seq.action[t] = if t == 0 { 0 } else { rng.index(18) as u32 };
    }
    seq
}
