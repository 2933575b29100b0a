//! Score normalisation per task, so that scores can be aggregated across tasks (spec §8):
//! grid tasks by their maximum return 1, Atari games by the random and human scores of the
//! Atari-57 table, anything else left as it is (and said so in the report).

/// How a task's returns map to normalised scores: `(return − low) / (high − low)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Normalizer {
    pub low: f64,
    pub high: f64,
    /// What the bounds are, for the report ("grid: max return 1", "Atari-57 random/human").
    pub source: String,
    /// Whether the bounds are known (false: identity, the raw return).
    pub known: bool,
}

impl Normalizer {
    /// The normalised score of a return.
    pub fn score(&self, ret: f64) -> f64 {
        (ret - self.low) / (self.high - self.low)
    }
}

/// The normaliser of a task id: MiniGrid DoorKey tasks (`microgrid`, `macrogrid`,
/// `MiniGrid-DoorKey-*`, with or without `+augmentation`s) have returns in [0, 1]; Atari games
/// (`gym:ALE/<Game>-v5`, also `<Game>NoFrameskip-v4` and augmented ids) use
/// [`ATARI_57`]; other tasks keep their raw return.
pub fn normalizer(task: &str) -> Normalizer {
    if is_grid(task) {
        return Normalizer {
            low: 0.0,
            high: 1.0,
            source: "grid task: returns lie in [0, 1]".into(),
            known: true,
        };
    }
    if let Some(game) = atari_game(task) {
        if let Some(&(_, random, human)) = atari_57(&game) {
            return Normalizer {
                low: random,
                high: human,
                source: format!("Atari-57 {game}: random {random}, human {human}"),
                known: true,
            };
        }
        return Normalizer {
            low: 0.0,
            high: 1.0,
            source: format!("{game} is not in the Atari-57 table: raw return"),
            known: false,
        };
    }
    Normalizer {
        low: 0.0,
        high: 1.0,
        source: "unknown task: raw return".into(),
        known: false,
    }
}

/// Whether a task is one of the MiniGrid DoorKey worlds (maximum return 1).
pub fn is_grid(task: &str) -> bool {
    let base = task.split('+').next().unwrap_or(task);
    matches!(base, "microgrid" | "macrogrid") || base.starts_with("MiniGrid-DoorKey-")
}

/// The range a task's returns, and so its normalised AUC, lie in when it is bounded: [0, 1]
/// on grid tasks; `None` elsewhere (Atari returns and human-normalised scores are not).
pub fn return_bounds(task: &str) -> Option<(f64, f64)> {
    is_grid(task).then_some((0.0, 1.0))
}

/// The range of a difference of two values in `[lo, hi]`: `[lo − hi, hi − lo]` ([−1, 1] for
/// scores in [0, 1]).
pub fn difference_bounds((lo, hi): (f64, f64)) -> (f64, f64) {
    (lo - hi, hi - lo)
}

/// The Atari game of a Gymnasium task id, e.g. `gym:ALE/SpaceInvaders-v5+invert` →
/// `SpaceInvaders`.
pub fn atari_game(task: &str) -> Option<String> {
    let id = task.strip_prefix("gym:")?;
    let id = id.split('+').next().unwrap_or(id);
    let name = id.strip_prefix("ALE/").unwrap_or(id);
    let name = name.split('-').next()?;
    let name = name
        .strip_suffix("NoFrameskip")
        .or_else(|| name.strip_suffix("Deterministic"))
        .unwrap_or(name);
    (!name.is_empty()).then(|| name.to_string())
}

/// The Atari-57 row of a game (matched ignoring case and underscores).
pub fn atari_57(game: &str) -> Option<&'static (&'static str, f64, f64)> {
    let key = |s: &str| s.to_ascii_lowercase().replace('_', "");
    let wanted = key(game);
    ATARI_57.iter().find(|(name, _, _)| key(name) == wanted)
}

/// The default time-to-threshold threshold of a task: 0.9 on grid tasks, none elsewhere.
pub fn default_threshold(task: &str) -> Option<f64> {
    is_grid(task).then_some(0.9)
}

/// Random and human scores on the Atari-57 games: (game, random, human). Each is the average
/// undiscounted return of a uniformly random policy and of a professional game tester, with
/// 1–30 no-op starts and episodes capped at 108,000 frames. Source: DeepMind's DQN Zoo
/// (`dqn_zoo/atari_data.py`), the table the human-normalised scores of rliable's Atari
/// results and Dopamine's baselines use. Galaxian is not one of the 57 games and has no entry.
pub const ATARI_57: &[(&str, f64, f64)] = &[
    ("alien", 227.8, 7127.7),
    ("amidar", 5.8, 1719.5),
    ("assault", 222.4, 742.0),
    ("asterix", 210.0, 8503.3),
    ("asteroids", 719.1, 47388.7),
    ("atlantis", 12850.0, 29028.1),
    ("bank_heist", 14.2, 753.1),
    ("battle_zone", 2360.0, 37187.5),
    ("beam_rider", 363.9, 16926.5),
    ("berzerk", 123.7, 2630.4),
    ("bowling", 23.1, 160.7),
    ("boxing", 0.1, 12.1),
    ("breakout", 1.7, 30.5),
    ("centipede", 2090.9, 12017.0),
    ("chopper_command", 811.0, 7387.8),
    ("crazy_climber", 10780.5, 35829.4),
    ("defender", 2874.5, 18688.9),
    ("demon_attack", 152.1, 1971.0),
    ("double_dunk", -18.6, -16.4),
    ("enduro", 0.0, 860.5),
    ("fishing_derby", -91.7, -38.7),
    ("freeway", 0.0, 29.6),
    ("frostbite", 65.2, 4334.7),
    ("gopher", 257.6, 2412.5),
    ("gravitar", 173.0, 3351.4),
    ("hero", 1027.0, 30826.4),
    ("ice_hockey", -11.2, 0.9),
    ("jamesbond", 29.0, 302.8),
    ("kangaroo", 52.0, 3035.0),
    ("krull", 1598.0, 2665.5),
    ("kung_fu_master", 258.5, 22736.3),
    ("montezuma_revenge", 0.0, 4753.3),
    ("ms_pacman", 307.3, 6951.6),
    ("name_this_game", 2292.3, 8049.0),
    ("phoenix", 761.4, 7242.6),
    ("pitfall", -229.4, 6463.7),
    ("pong", -20.7, 14.6),
    ("private_eye", 24.9, 69571.3),
    ("qbert", 163.9, 13455.0),
    ("riverraid", 1338.5, 17118.0),
    ("road_runner", 11.5, 7845.0),
    ("robotank", 2.2, 11.9),
    ("seaquest", 68.4, 42054.7),
    ("skiing", -17098.1, -4336.9),
    ("solaris", 1236.3, 12326.7),
    ("space_invaders", 148.0, 1668.7),
    ("star_gunner", 664.0, 10250.0),
    ("surround", -10.0, 6.5),
    ("tennis", -23.8, -8.3),
    ("time_pilot", 3568.0, 5229.2),
    ("tutankham", 11.4, 167.6),
    ("up_n_down", 533.4, 11693.2),
    ("venture", 0.0, 1187.5),
    ("video_pinball", 16256.9, 17667.9),
    ("wizard_of_wor", 563.5, 4756.5),
    ("yars_revenge", 3092.9, 54576.9),
    ("zaxxon", 32.5, 9173.3),
];

/// Published Space Invaders scores at 5M agent steps that thesis Table 5.1 compares with:
/// (method, mean, ±) as printed there.
pub const PUBLISHED_SPACE_INVADERS_5M: &[(&str, f64, f64)] = &[
    ("DQN", 808.0, 38.0),
    ("C51", 1035.0, 30.0),
    ("Rainbow", 1086.0, 81.0),
    ("IQN", 1602.0, 153.0),
    ("DreamerV2", 1141.0, 295.0),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_families() {
        assert!(is_grid("microgrid+hflip"));
        assert!(is_grid("MiniGrid-DoorKey-8x8-v0"));
        assert!(!is_grid("gym:ALE/SpaceInvaders-v5"));
        assert_eq!(
            atari_game("gym:ALE/SpaceInvaders-v5+invert").as_deref(),
            Some("SpaceInvaders")
        );
        assert_eq!(
            atari_game("gym:DemonAttackNoFrameskip-v4").as_deref(),
            Some("DemonAttack")
        );
        let n = normalizer("gym:ALE/SpaceInvaders-v5");
        assert_eq!((n.low, n.high), (148.0, 1668.7));
        assert!((n.score(1668.7) - 1.0).abs() < 1e-12);
        assert_eq!(normalizer("gym:ALE/Phoenix-v5").low, 761.4);
        assert_eq!(normalizer("gym:ALE/DemonAttack-v5").high, 1971.0);
        assert!(!normalizer("gym:ALE/Galaxian-v5").known);
        assert_eq!(ATARI_57.len(), 57);
        assert_eq!(default_threshold("macrogrid"), Some(0.9));
        assert_eq!(default_threshold("gym:ALE/Pong-v5"), None);
    }
}
