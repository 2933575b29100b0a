//! Error reporting and exit codes.
//!
//! Every library error carries its message (`Display`), its hint and its exit class as data
//! ([`maps_error::Diagnostic`]). [`report`] walks the cause chain of the error a command
//! returned, finds each library error by its type ([`diagnostic`], one arm per type), and
//! prints every message once and then the hint; the outermost library error decides the exit
//! code.

use std::error::Error;
use std::fmt;
use std::process::ExitCode;

use maps_error::{Diagnostic, DynError, ExitClass};

/// A mistake in how the program was called that no library sees (a flag value, a task group
/// where one task is taken): exit code 2. The message is one line; the hint says how to fix it.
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
}

impl fmt::Display for UsageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl Error for UsageError {}

impl Diagnostic for UsageError {
    fn hint(&self) -> Option<String> {
        Some(self.hint.clone())
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Usage
    }
}

/// `e` as the shared error shape when it is one of the maps error types, found by its type:
/// one arm per type. `None` for anything else (a context line, a bare I/O error), which is a
/// message without a hint or class of its own.
pub fn diagnostic<'a>(e: &'a (dyn Error + 'static)) -> Option<&'a dyn Diagnostic> {
    macro_rules! arms {
        ($($t:ty),* $(,)?) => {
            $(if let Some(d) = e.downcast_ref::<$t>() {
                return Some(d);
            })*
        };
    }
    arms!(
        // The binary's own.
        UsageError,
        crate::tasks::MakeError,
        crate::slurm::SlurmError,
        // An error of a type its holder does not name (the agent's, an environment factory's).
        DynError,
        // The library crates', from the bottom layer up.
        maps_env::EnvError,
        maps_env::registry::RegistryError,
        maps_env::doorkey::DoorKeyConfigError,
        maps_env::grid_aux::AuxError,
        maps_env::fuzz::FuzzError,
        maps_env::conformance::ConformanceError,
        maps_replay::ReplayError,
        maps_augment::AugmentError,
        maps_augment::TaskError,
        maps_config::ConfigError,
        maps_config::UnknownComponent,
        maps_gym::GymError,
        maps_experiment::ExperimentError,
        maps_experiment::PoolError,
        maps_experiment::transfer::TransferError,
        maps_experiment::sweep::SweepError,
        maps_agent::agent::AgentError,
        maps_agent::checkpoint::CheckpointError,
        maps_agent::device::DeviceError,
        maps_eval::EvalError,
    );
    None
}

/// An error as it is reported: its class, each message of its cause chain once, and the hint.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Described {
    /// The class of the outermost library error in the chain; a failure when there is none.
    pub class: ExitClass,
    /// The messages of the chain, outermost first, none repeating one before it.
    pub messages: Vec<String>,
    /// The hint of the outermost library error that has one: wrapping errors give none where
    /// their cause knows better, so it is the hint of the operation that failed.
    pub hint: Option<String>,
}

/// Describes `err` and its cause chain.
pub fn describe(err: &anyhow::Error) -> Described {
    let chain: Vec<&(dyn Error + 'static)> = err.chain().collect();
    let class = chain
        .iter()
        .find_map(|e| diagnostic(*e))
        .map_or(ExitClass::Failure, |d| d.exit_class());
    let hint = chain
        .iter()
        .filter_map(|e| diagnostic(*e))
        .find_map(|d| d.hint());
    let mut messages: Vec<String> = Vec::new();
    for e in chain {
        let message = e.to_string();
        // A library error's message never holds its cause's text (ARCHITECTURE.md, errors), so
        // a message is dropped only when it is one shown already, whole: the message of an
        // error that passes its cause's on as its own. One that merely contains another's text
        // says something of its own and is kept.
        if !messages.contains(&message) {
            messages.push(message);
        }
    }
    Described {
        class,
        messages,
        hint,
    }
}

impl Described {
    /// The text for stderr. A usage error is its messages joined by `: ` and the hint in
    /// parentheses (a fallback pointing to `--help` when it has none):
    ///
    /// ```text
    /// error: cannot make environment `x`: unknown environment id `x` (hint: did you mean …)
    /// ```
    ///
    /// A failure is the outermost message, each cause on a `caused by:` line, then the hint;
    /// the lines of a message of several (a worker's stderr tail, a traceback) are indented
    /// under it:
    ///
    /// ```text
    /// error: the agent could not save itself to …/checkpoint.tmp/agent
    ///   caused by: cannot write …/agent.safetensors.tmp
    ///   caused by: No space left on device (os error 28)
    ///   hint: the disk is full: …
    /// ```
    pub fn render(&self) -> String {
        match self.class {
            ExitClass::Usage => format!(
                "error: {} (hint: {})",
                self.messages.join(": "),
                self.hint.as_deref().unwrap_or("see `maps --help`")
            ),
            ExitClass::Failure => {
                let mut out = String::new();
                for (i, message) in self.messages.iter().enumerate() {
                    if i == 0 {
                        out.push_str(&format!("error: {}", indent(message, "  ")));
                    } else {
                        out.push_str(&format!("\n  caused by: {}", indent(message, "    ")));
                    }
                }
                if let Some(hint) = &self.hint {
                    out.push_str(&format!("\n  hint: {}", indent(hint, "    ")));
                }
                out
            }
        }
    }

    /// One line for a run's log.txt: the messages joined by `; caused by: `, then the hint.
    pub fn log_line(&self) -> String {
        let mut line = self.messages.join("; caused by: ");
        if let Some(hint) = &self.hint {
            line.push_str(&format!("; hint: {hint}"));
        }
        line.replace('\n', " ")
    }
}

/// A run stopped by Ctrl-C or SIGTERM after writing its checkpoint: the program exits with 130,
/// as any program stopped by a signal, so that scripts and schedulers do not take the run for
/// finished. `maps sweep --index … --requeue` catches it to put its Slurm job back in the queue.
#[derive(Debug)]
pub struct Stopped {
    /// Where the run stopped: `step N` (training) or `update N` (pre-training).
    pub at: String,
}

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "stopped at {}; run the same command again to resume",
            self.at
        )
    }
}

impl std::error::Error for Stopped {}

/// Prints the error to stderr ([`Described::render`]) and picks the exit code: 2 for usage
/// errors, 1 for failures, 130 for a run stopped by a signal (its checkpoint written).
pub fn report(err: &anyhow::Error) -> ExitCode {
    if let Some(stopped) = err.downcast_ref::<Stopped>() {
        eprintln!("{stopped}");
        return ExitCode::from(130);
    }
    let described = describe(err);
    eprintln!("{}", described.render());
    ExitCode::from(described.class.code())
}

/// The text `maps` prints for `err` when it is a usage error (exit code 2), else `None`.
#[cfg(test)]
pub(crate) fn usage_text(err: &anyhow::Error) -> Option<String> {
    let described = describe(err);
    (described.class == ExitClass::Usage).then(|| described.render())
}

/// `text` with every line after the first indented by `by`.
fn indent(text: &str, by: &str) -> String {
    text.replace('\n', &format!("\n{by}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    use maps_experiment::ExperimentError;

    #[test]
    fn a_usage_error_is_one_line_of_its_messages_and_hint() {
        let e = anyhow::Error::new(maps_env::registry::RegistryError::UnknownId {
            id: "microgird".into(),
            suggestion: Some("microgrid".into()),
        })
        .context("cannot make environment `microgird`");
        let d = describe(&e);
        assert_eq!(d.class, ExitClass::Usage);
        let text = d.render();
        assert!(
            text.starts_with(
                "error: cannot make environment `microgird`: unknown environment id \
                 `microgird` (hint: did you mean `microgrid`? Known ids: microgrid"
            ),
            "{text}"
        );
        assert_eq!(text.lines().count(), 1, "{text}");
    }

    #[test]
    fn a_failure_shows_each_cause_once_and_the_hint_of_the_failed_operation() {
        let full = std::io::Error::from(std::io::ErrorKind::StorageFull);
        let e = anyhow::Error::new(ExperimentError::Io {
            action: "cannot write",
            path: "/run/metrics.jsonl".into(),
            source: full,
        });
        let d = describe(&e);
        assert_eq!(d.class, ExitClass::Failure);
        assert_eq!(d.messages.len(), 2, "{d:?}");
        let text = d.render();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "error: cannot write /run/metrics.jsonl");
        assert!(lines[1].starts_with("  caused by: "), "{text}");
        assert!(lines[2].starts_with("  hint: the disk is full"), "{text}");
        assert_eq!(lines.len(), 3, "{text}");
    }

    /// A wrapper that shows its cause's message as its own (its `Display` is the cause's).
    #[derive(Debug)]
    struct SameText(std::io::Error);

    impl fmt::Display for SameText {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            self.0.fmt(f)
        }
    }

    impl Error for SameText {
        fn source(&self) -> Option<&(dyn Error + 'static)> {
            Some(&self.0)
        }
    }

    #[test]
    fn a_message_shown_already_is_not_repeated() {
        let e = anyhow::Error::new(SameText(std::io::Error::other("boom"))).context("cannot go on");
        assert_eq!(describe(&e).messages, ["cannot go on", "boom"]);
    }

    /// Issue 31: a cause whose message is part of another's text is a message of its own (the
    /// substring test dropped it).
    #[test]
    fn a_cause_whose_text_another_contains_is_kept() {
        let e = anyhow::Error::new(std::io::Error::other("truncated"))
            .context("cannot read /run/replay/truncated-chunk.bin");
        assert_eq!(
            describe(&e).messages,
            ["cannot read /run/replay/truncated-chunk.bin", "truncated"]
        );
        let e = anyhow::Error::new(std::io::Error::other("cannot write x")).context("cannot write");
        assert_eq!(describe(&e).messages, ["cannot write", "cannot write x"]);
    }

    #[test]
    fn an_error_of_no_maps_type_is_a_failure_without_a_hint() {
        let e = anyhow::anyhow!("something broke");
        let d = describe(&e);
        assert_eq!((d.class, d.hint.as_deref()), (ExitClass::Failure, None));
        assert_eq!(d.render(), "error: something broke");
    }

    #[test]
    fn continuation_lines_are_indented() {
        assert_eq!(indent("a\nb\n  | c", "    "), "a\n    b\n      | c");
        assert_eq!(indent("one line", "  "), "one line");
    }
}
