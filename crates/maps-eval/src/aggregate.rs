//! rliable's aggregate metrics (Agarwal et al. 2021, `rliable.metrics` 1.2.0) on a score
//! matrix of runs × tasks: interquartile mean, mean, median, optimality gap, probability of
//! improvement and score distributions (performance profiles). Each function is defined as
//! rliable defines it; `tests/rliable.rs` compares them with rliable itself.

/// Normalised scores of one method: for each task, the scores of its runs (seeds). rliable's
/// `num_runs × num_tasks` matrix, stored by task so that tasks may have different numbers of
/// runs; with equal numbers every function here equals rliable's on that matrix.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScoreMatrix {
    /// `tasks[m][n]`: the score of run n on task m.
    pub tasks: Vec<Vec<f64>>,
}

impl ScoreMatrix {
    /// From rliable's layout: `rows[n][m]` is run n on task m.
    pub fn from_rows(rows: &[Vec<f64>]) -> Self {
        let m = rows.first().map_or(0, Vec::len);
        ScoreMatrix {
            tasks: (0..m)
                .map(|t| rows.iter().map(|r| r[t]).collect())
                .collect(),
        }
    }

    /// Every score, task after task.
    pub fn pooled(&self) -> impl Iterator<Item = f64> + '_ {
        self.tasks.iter().flatten().copied()
    }

    /// Number of scores in all.
    pub fn len(&self) -> usize {
        self.tasks.iter().map(Vec::len).sum()
    }

    /// Whether there are no scores at all.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn task_means(&self) -> Vec<f64> {
        self.tasks.iter().map(|t| crate::stats::mean(t)).collect()
    }
}

/// Interquartile mean: the mean of the middle 50% of all scores pooled over runs and tasks,
/// as `scipy.stats.trim_mean(scores, 0.25, axis=None)`: sort, cut `⌊0.25·N⌋` scores from each
/// end, average the rest.
pub fn iqm(scores: &ScoreMatrix) -> f64 {
    let mut v: Vec<f64> = scores.pooled().collect();
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    crate::stats::mean(&v[cut..v.len() - cut])
}

/// Mean over tasks of the per-task mean score (`aggregate_mean`).
pub fn mean(scores: &ScoreMatrix) -> f64 {
    crate::stats::mean(&scores.task_means())
}

/// Median over tasks of the per-task mean score (`aggregate_median`).
pub fn median(scores: &ScoreMatrix) -> f64 {
    crate::stats::median(&scores.task_means())
}

/// Optimality gap: `γ − mean(min(score, γ))` over all runs and tasks (`aggregate_optimality_gap`,
/// γ = 1 for normalised scores). Lower is better.
pub fn optimality_gap(scores: &ScoreMatrix, gamma: f64) -> f64 {
    let n = scores.len() as f64;
    let capped: Vec<f64> = scores.pooled().map(|s| s.min(gamma)).collect();
    gamma - crate::stats::sum(&capped) / n
}

/// The four aggregates in the order rliable's papers show them: IQM, median, mean,
/// optimality gap (γ = 1).
pub fn aggregates(scores: &ScoreMatrix) -> Vec<f64> {
    vec![
        iqm(scores),
        median(scores),
        mean(scores),
        optimality_gap(scores, 1.0),
    ]
}

/// Names of [`aggregates`]' outputs.
pub const AGGREGATE_NAMES: [&str; 4] = ["IQM", "median", "mean", "optimality gap"];

/// Probability of improvement P(X > Y): for each task the Mann–Whitney U statistic of X's runs
/// against Y's divided by `n_x · n_y` (pairs with `x > y` count 1, ties ½), averaged over tasks;
/// a task whose two score lists are identical counts ½ (rliable's
/// `probability_of_improvement`). Both matrices must list the same tasks in the same order.
pub fn probability_of_improvement(x: &ScoreMatrix, y: &ScoreMatrix) -> f64 {
    assert_eq!(
        x.tasks.len(),
        y.tasks.len(),
        "probability of improvement needs the same tasks on both sides"
    );
    let per_task: Vec<f64> = x
        .tasks
        .iter()
        .zip(&y.tasks)
        .map(|(xs, ys)| {
            if xs == ys {
                return 0.5;
            }
            let mut u = 0.0;
            for a in xs {
                for b in ys {
                    if a > b {
                        u += 1.0;
                    } else if a == b {
                        u += 0.5;
                    }
                }
            }
            u / (xs.len() * ys.len()) as f64
        })
        .collect();
    crate::stats::mean(&per_task)
}

/// Score distribution (the performance profile rliable recommends): for each threshold τ, the
/// fraction of all runs on all tasks whose score is strictly above τ
/// (`score_distributions(scores, tau_list)`).
pub fn score_distribution(scores: &ScoreMatrix, taus: &[f64]) -> Vec<f64> {
    let n = scores.len() as f64;
    taus.iter()
        .map(|&tau| scores.pooled().filter(|&s| s > tau).count() as f64 / n)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(rows: &[&[f64]]) -> ScoreMatrix {
        ScoreMatrix::from_rows(&rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>())
    }

    #[test]
    fn iqm_cuts_a_quarter_from_each_end() {
        // 8 scores: drop 2 from each end.
        let s = m(&[&[1.0, 100.0], &[2.0, 3.0], &[4.0, 5.0], &[-50.0, 6.0]]);
        assert_eq!(iqm(&s), (2.0 + 3.0 + 4.0 + 5.0) / 4.0);
        // 5 scores: ⌊1.25⌋ = 1 from each end.
        let s = m(&[&[1.0], &[2.0], &[3.0], &[4.0], &[10.0]]);
        assert_eq!(iqm(&s), 3.0);
    }

    #[test]
    fn mean_median_gap_by_hand() {
        let s = m(&[&[0.0, 1.0, 2.0], &[1.0, 1.0, 0.5]]);
        assert_eq!(mean(&s), (0.5 + 1.0 + 1.25) / 3.0);
        assert_eq!(median(&s), 1.0);
        assert_eq!(
            optimality_gap(&s, 1.0),
            1.0 - (0.0 + 1.0 + 1.0 + 1.0 + 1.0 + 0.5) / 6.0
        );
    }

    #[test]
    fn improvement_counts_ties_half() {
        let x = m(&[&[1.0], &[2.0]]);
        let y = m(&[&[1.0], &[0.0], &[3.0]]);
        // pairs: (1,1) ½, (1,0) 1, (1,3) 0, (2,1) 1, (2,0) 1, (2,3) 0 → 3.5 / 6.
        assert_eq!(probability_of_improvement(&x, &y), 3.5 / 6.0);
        assert_eq!(probability_of_improvement(&x, &x), 0.5);
    }

    #[test]
    fn profile_is_strictly_above() {
        let s = m(&[&[0.0, 0.5], &[1.0, 1.0]]);
        assert_eq!(
            score_distribution(&s, &[0.0, 0.5, 1.0]),
            vec![0.75, 0.5, 0.0]
        );
    }
}
