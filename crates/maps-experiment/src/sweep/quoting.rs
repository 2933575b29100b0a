//! Quoting for the shell: the command lines of a sweep's listing and of its job scripts.

/// The arguments quoted for a shell where needed.
pub fn shell_words(args: &[String]) -> String {
    args.iter()
        .map(|a| {
            if !a.is_empty()
                && a.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+".contains(c))
            {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// `s` with characters a shell or a file name could trip on replaced by `_`.
pub(super) fn shell_safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.+:/=,".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}
