//! The shape every maps library error has: a message, a hint and an exit class, as data.
//!
//! A library error's `Display` is its message alone: what went wrong, in one or more lines,
//! without its causes (they follow through [`std::error::Error::source`]) and without a hint.
//! The hint, what to do about it, is [`Diagnostic::hint`], and whether the user must fix how
//! the program was called or the run failed is [`Diagnostic::exit_class`]. The binary walks
//! an error's cause chain, prints every message once, then the hint of the outermost error
//! that has one, and exits with the class of the outermost library error.
//!
//! This crate has no dependencies and no code of the pipeline, so that every library crate
//! (maps-eval and maps-config included, which depend on no other maps crate) can implement
//! the trait.

use std::error::Error;
use std::fmt;

/// How a failed command ends: a mistake in how it was called, or a run that failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ExitClass {
    /// A bad id, flag value, configuration key or input file: the user must fix the command
    /// (exit code 2).
    Usage,
    /// The command was right but the work failed: a worker died, the disk filled, a run
    /// diverged (exit code 1).
    Failure,
}

impl ExitClass {
    /// The process exit code of the class: 2 for [`ExitClass::Usage`], 1 for
    /// [`ExitClass::Failure`].
    pub const fn code(self) -> u8 {
        match self {
            ExitClass::Usage => 2,
            ExitClass::Failure => 1,
        }
    }
}

/// A library error: its message (`Display`), what to do about it, and its exit class.
///
/// Implemented by every error type of the maps library crates. Wrapping errors return `None`
/// from [`Diagnostic::hint`] where their cause knows better, so that the hint shown is the one
/// of the operation that failed.
pub trait Diagnostic: Error {
    /// What went wrong: the `Display` text, without causes and without a hint.
    fn message(&self) -> String {
        self.to_string()
    }

    /// What to do about it, when the error knows (one sentence or a few, no `hint:` prefix).
    fn hint(&self) -> Option<String>;

    /// Usage (exit code 2) or failure (exit code 1).
    fn exit_class(&self) -> ExitClass;

    /// True for [`ExitClass::Usage`].
    fn is_usage(&self) -> bool {
        self.exit_class() == ExitClass::Usage
    }
}

/// A library error of a type its holder does not name (an agent's checkpoint error behind the
/// `Agent` trait, an environment factory's error), kept whole.
///
/// It is transparent: its message, hint, class and causes are the inner error's, and
/// [`DynError::downcast_ref`] gives the inner error back.
pub struct DynError(Box<dyn Diagnostic + Send + Sync + 'static>);

impl DynError {
    /// Wraps `error`.
    pub fn new(error: impl Diagnostic + Send + Sync + 'static) -> Self {
        DynError(Box::new(error))
    }

    /// The inner error as the shared shape.
    pub fn inner(&self) -> &(dyn Diagnostic + Send + Sync + 'static) {
        &*self.0
    }

    /// The inner error, if it is a `T`.
    pub fn downcast_ref<T: Error + 'static>(&self) -> Option<&T> {
        let inner: &(dyn Error + 'static) = &*self.0;
        inner.downcast_ref::<T>()
    }
}

impl fmt::Debug for DynError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(&*self.0, f)
    }
}

impl fmt::Display for DynError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&*self.0, f)
    }
}

impl Error for DynError {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        self.0.source()
    }
}

impl Diagnostic for DynError {
    fn message(&self) -> String {
        self.0.message()
    }
    fn hint(&self) -> Option<String> {
        self.0.hint()
    }
    fn exit_class(&self) -> ExitClass {
        self.0.exit_class()
    }
}

/// The first [`std::io::Error`] in `error`'s cause chain (itself included), e.g. to tell a
/// full disk from other failures of a write.
pub fn io_cause<'a>(error: &'a (dyn Error + 'static)) -> Option<&'a std::io::Error> {
    let mut next = Some(error);
    while let Some(e) = next {
        if let Some(io) = e.downcast_ref::<std::io::Error>() {
            return Some(io);
        }
        next = e.source();
    }
    None
}

/// `error`'s message and those of its causes, joined by `: ` on one line of text (a message of
/// several lines keeps them), each message once: the form of an error inside another text, e.g.
/// a warning that a run was skipped. A message is left out only when it equals one before it
/// (an error that passes its cause's message on as its own), never because another contains it.
pub fn chain_message(error: &(dyn Error + 'static)) -> String {
    let mut messages: Vec<String> = Vec::new();
    let mut next = Some(error);
    while let Some(e) = next {
        let message = e.to_string();
        if !messages.contains(&message) {
            messages.push(message);
        }
        next = e.source();
    }
    messages.join(": ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct Outer(std::io::Error);
    impl fmt::Display for Outer {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            write!(f, "cannot write x")
        }
    }
    impl Error for Outer {
        fn source(&self) -> Option<&(dyn Error + 'static)> {
            Some(&self.0)
        }
    }
    impl Diagnostic for Outer {
        fn hint(&self) -> Option<String> {
            Some("free space".into())
        }
        fn exit_class(&self) -> ExitClass {
            ExitClass::Failure
        }
    }

    #[test]
    fn a_dyn_error_is_its_inner_error() {
        let full = std::io::Error::from(std::io::ErrorKind::StorageFull);
        let e = DynError::new(Outer(full));
        assert_eq!(e.to_string(), "cannot write x");
        assert_eq!(e.message(), "cannot write x");
        assert_eq!(e.hint().as_deref(), Some("free space"));
        assert_eq!(
            (e.exit_class(), e.exit_class().code()),
            (ExitClass::Failure, 1)
        );
        assert!(e.downcast_ref::<Outer>().is_some());
        // Its cause is the inner error's cause: the message is not repeated in the chain.
        let kind = io_cause(e.source().unwrap()).map(|io| io.kind());
        assert_eq!(kind, Some(std::io::ErrorKind::StorageFull));
        assert_eq!(io_cause(&e).map(|io| io.kind()), kind);
        assert_eq!(ExitClass::Usage.code(), 2);
        assert_eq!(chain_message(&e), "cannot write x: no storage space");
    }

    /// A cause whose text is part of the outer message is still shown; one whose message is the
    /// outer one's, whole, is not.
    #[test]
    fn chain_message_drops_only_equal_messages() {
        let short = std::io::Error::other("x");
        assert_eq!(chain_message(&Outer(short)), "cannot write x: x");
        let same = std::io::Error::other("cannot write x");
        assert_eq!(chain_message(&Outer(same)), "cannot write x");
    }
}
