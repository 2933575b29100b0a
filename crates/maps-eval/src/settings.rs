//! The training settings that decide what a learning curve means: the random prefill, the
//! budget, the evaluation cadence and the episodes per evaluation, read from each run's
//! config.toml. Within one figure every arm should have trained with the same ones (issue 16:
//! "a figure whose arms trained differently" is not a comparison); [`differences`] says
//! where they do not.

use std::collections::BTreeSet;

/// One run's settings (`None`: its config.toml does not have the key).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Settings {
    /// `train.prefill`: agent steps of the uniformly random policy before the first update.
    pub prefill: Option<u64>,
    /// `train.steps`: the budget, prefill included.
    pub budget: Option<u64>,
    /// `train.eval_every`: agent steps between evaluations.
    pub eval_every: Option<u64>,
    /// `train.eval_episodes`: greedy episodes per evaluation.
    pub eval_episodes: Option<u64>,
}

/// The settings' column headings in the report's tables, in [`Settings::fields`] order.
pub const NAMES: [&str; 4] = ["prefill", "budget", "eval every", "eval episodes"];

/// The settings' config.toml keys, in [`Settings::fields`] order.
pub const KEYS: [&str; 4] = [
    "train.prefill",
    "train.steps",
    "train.eval_every",
    "train.eval_episodes",
];

impl Settings {
    /// The four values in [`NAMES`] order.
    pub fn fields(&self) -> [Option<u64>; 4] {
        [
            self.prefill,
            self.budget,
            self.eval_every,
            self.eval_episodes,
        ]
    }
}

/// The distinct known values of setting `k` ([`NAMES`] index) over some runs, ascending, and
/// whether some run does not have it.
pub fn values(runs: &[Settings], k: usize) -> (Vec<u64>, bool) {
    let known: BTreeSet<u64> = runs.iter().filter_map(|s| s.fields()[k]).collect();
    let unknown = runs.iter().any(|s| s.fields()[k].is_none());
    (known.into_iter().collect(), unknown)
}

/// Setting `k` of some runs for a table: `5000`, `5000, 20000` when the runs differ, `—` when
/// none has it, `5000 (1 run: —)` when some lack it.
pub fn describe(runs: &[Settings], k: usize) -> String {
    let (known, unknown) = values(runs, k);
    let list = known
        .iter()
        .map(u64::to_string)
        .collect::<Vec<_>>()
        .join(", ");
    match (known.is_empty(), unknown) {
        (true, _) => "—".into(),
        (false, false) => list,
        (false, true) => {
            let missing = runs.iter().filter(|s| s.fields()[k].is_none()).count();
            format!("{list} ({missing} run(s): —)")
        }
    }
}

/// One warning per setting in which the runs of one task's methods differ (only known values
/// count: a config without the key says nothing). `methods` lists each method with its runs'
/// settings.
pub fn differences(task: &str, methods: &[(&str, &[Settings])]) -> Vec<String> {
    let mut out = Vec::new();
    for (k, key) in KEYS.iter().enumerate() {
        let all: BTreeSet<u64> = methods
            .iter()
            .flat_map(|(_, runs)| values(runs, k).0)
            .collect();
        if all.len() < 2 {
            continue;
        }
        let per_method: Vec<String> = methods
            .iter()
            .filter(|(_, runs)| !values(runs, k).0.is_empty())
            .map(|(m, runs)| format!("{m} {}", describe(runs, k)))
            .collect();
        out.push(format!(
            "{task}: the methods trained with different `{key}` ({}): its figures compare arms that trained differently",
            per_method.join("; ")
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(prefill: u64, budget: u64) -> Settings {
        Settings {
            prefill: Some(prefill),
            budget: Some(budget),
            eval_every: Some(2500),
            eval_episodes: None,
        }
    }

    #[test]
    fn describes_and_finds_differences() {
        let a = [s(5000, 80_000), s(5000, 80_000)];
        let b = [s(20_000, 80_000), s(5000, 80_000), Settings::default()];
        assert_eq!(describe(&a, 0), "5000");
        assert_eq!(describe(&b, 0), "5000, 20000 (1 run(s): —)");
        assert_eq!(describe(&a, 3), "—");
        let w = differences("microgrid", &[("scratch", &b), ("S+P+R", &a)]);
        assert_eq!(
            w,
            vec!["microgrid: the methods trained with different `train.prefill` (scratch 5000, 20000 (1 run(s): —); S+P+R 5000): its figures compare arms that trained differently"]
        );
        // Alike (unknown values do not count): no warning.
        assert!(differences(
            "microgrid",
            &[("scratch", &a), ("x", &[Settings::default()])]
        )
        .is_empty());
    }
}
