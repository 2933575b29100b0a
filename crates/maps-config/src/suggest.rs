//! "Did you mean" suggestions by edit distance.

/// The candidate closest to `word`, if it is close enough to be a plausible typo: at most a
/// third of the word's length in edits (and at least one edit allowed). Failing that, a
/// candidate that starts the word or that the word starts (`batchsize` → `batch`).
pub(crate) fn closest<'a>(
    word: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    let candidates: Vec<&str> = candidates.into_iter().collect();
    let limit = (word.chars().count() / 3).max(1);
    let near = candidates
        .iter()
        .map(|&c| (strsim::damerau_levenshtein(word, c), c))
        .filter(|&(d, _)| d <= limit)
        .min_by_key(|&(d, c)| (d, c.len()))
        .map(|(_, c)| c);
    near.or_else(|| {
        candidates
            .iter()
            .copied()
            .filter(|c| {
                c.len().min(word.len()) >= 4 && (word.starts_with(c) || c.starts_with(word))
            })
            .min_by_key(|c| c.len().abs_diff(word.len()))
    })
}

#[cfg(test)]
mod tests {
    use super::closest;

    #[test]
    fn finds_typos_and_rejects_strangers() {
        let keys = ["steps", "prefill", "train_every", "train_steps", "batch"];
        assert_eq!(closest("stpes", keys), Some("steps"));
        assert_eq!(closest("train_step", keys), Some("train_steps"));
        assert_eq!(closest("prefil", keys), Some("prefill"));
        assert_eq!(closest("batchsize", keys), Some("batch"));
        assert_eq!(closest("learning_rate", keys), None);
    }
}
