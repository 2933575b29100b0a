//! Error reporting and exit codes.

use std::fmt;
use std::process::ExitCode;

use maps_experiment::{ExperimentError, MakePoolError};

/// A mistake in how the program was called (bad id, flag value, config key): exit code 2.
/// The message is one line; the hint says how to fix it.
#[derive(Debug)]
pub struct UsageError {
    pub message: String,
    pub hint: String,
}

impl UsageError {
    pub fn new(message: impl Into<String>, hint: impl Into<String>) -> Self {
        UsageError {
            message: message.into(),
            hint: hint.into(),
        }
    }

    /// Builds a usage error from a library error: from the message and hint of an error that
    /// carries them apart (an environment pool's [`MakePoolError::Setup`]), else from a text
    /// of the form `message\nhint: hint`.
    pub fn from_error(err: &(dyn std::error::Error + 'static)) -> Self {
        if let Some(ExperimentError::MakeEnv {
            task,
            source: MakePoolError::Setup { message, hint },
        }) = err.downcast_ref::<ExperimentError>()
        {
            return UsageError::new(format!("cannot make environment `{task}`: {message}"), hint);
        }
        let text = err.to_string();
        match text.split_once("\nhint: ") {
            Some((message, hint)) => UsageError::new(message, hint),
            None => UsageError::new(text, "see `maps --help`"),
        }
    }
}

impl fmt::Display for UsageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} (hint: {})", self.message, self.hint)
    }
}

impl std::error::Error for UsageError {}

/// Prints the error chain to stderr and picks the exit code: 2 for usage errors, 130 for a run
/// stopped by a signal (its checkpoint written), 1 otherwise. A message of several lines (a
/// worker's stderr tail, a traceback, a hint) keeps its lines under its own heading, indented.
pub fn report(err: &anyhow::Error) -> ExitCode {
    if let Some(stopped) = err.downcast_ref::<crate::runner::Stopped>() {
        eprintln!("{stopped}");
        return ExitCode::from(130);
    }
    if let Some(usage) = err.downcast_ref::<UsageError>() {
        eprintln!("error: {usage}");
        return ExitCode::from(2);
    }
    eprintln!("error: {}", indent(&err.to_string(), "  "));
    for cause in err.chain().skip(1) {
        eprintln!("  caused by: {}", indent(&cause.to_string(), "    "));
    }
    ExitCode::from(1)
}

/// `text` with every line after the first indented by `by`.
fn indent(text: &str, by: &str) -> String {
    text.replace('\n', &format!("\n{by}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pool_setup_error_gives_its_message_and_hint_as_they_are() {
        let e = ExperimentError::MakeEnv {
            task: "gym:ALE/Pong-v5".into(),
            source: MakePoolError::Setup {
                message: "Python package `ale-py` is missing".into(),
                hint: "pip install ale-py".into(),
            },
        };
        let usage = UsageError::from_error(&e);
        assert_eq!(
            usage.message,
            "cannot make environment `gym:ALE/Pong-v5`: Python package `ale-py` is missing"
        );
        assert_eq!(usage.hint, "pip install ale-py");
    }

    #[test]
    fn continuation_lines_are_indented() {
        assert_eq!(indent("a\nb\n  | c", "    "), "a\n    b\n      | c");
        assert_eq!(indent("one line", "  "), "one line");
    }
}
