//! "Did you mean" suggestions for mistyped names.

/// Levenshtein distance between two strings, counted in chars.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.chars().enumerate() {
        cur[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitute = prev[j] + usize::from(ca != cb);
            cur[j + 1] = substitute.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// The candidate closest to `name` (case-insensitive), if it is close enough to be a plausible
/// typo: within a third of the longer length, or a case-insensitive prefix/substring match.
pub fn closest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let lower = name.to_lowercase();
    let mut best: Option<(usize, &str)> = None;
    for cand in candidates {
        let cl = cand.to_lowercase();
        let d = if cl.contains(&lower) || lower.contains(&cl) {
            0
        } else {
            edit_distance(&lower, &cl)
        };
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, cand));
        }
    }
    best.filter(|&(d, cand)| d <= name.chars().count().max(cand.chars().count()) / 3)
        .map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("same", "same"), 0);
    }

    #[test]
    fn suggestions() {
        let ids = [
            "MiniGrid-DoorKey-5x5-v0",
            "MiniGrid-DoorKey-8x8-v0",
            "microgrid",
            "macrogrid",
        ];
        assert_eq!(closest("microgird", ids), Some("microgrid"));
        assert_eq!(
            closest("MiniGrid-DoorKey-5x5-v1", ids),
            Some("MiniGrid-DoorKey-5x5-v0")
        );
        assert_eq!(closest("doorkey-8x8", ids), Some("MiniGrid-DoorKey-8x8-v0"));
        assert_eq!(closest("cartpole", ids), None);
    }
}
