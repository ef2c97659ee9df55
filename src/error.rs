//! One error type for the library, shaped so that every message a user sees names
//! the file, the place in it and what to do about it.

use std::path::{Path, PathBuf};

/// Errors raised by tanglekit's library functions.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The operating system refused a read or a write.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An input file is readable but its contents are unusable.
    #[error("{path}: {place}: {problem} ({fix})")]
    BadInput {
        path: PathBuf,
        place: String,
        problem: String,
        fix: String,
    },
    /// Arguments or in-memory data that cannot be used, with no file to blame.
    #[error("{0}")]
    Invalid(String),
    /// A numerical computation went somewhere it cannot come back from.
    #[error("numerical failure: {0}")]
    Numerical(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    pub(crate) fn bad_input(
        path: impl AsRef<Path>,
        place: impl Into<String>,
        problem: impl Into<String>,
        fix: impl Into<String>,
    ) -> Self {
        Error::BadInput {
            path: path.as_ref().to_path_buf(),
            place: place.into(),
            problem: problem.into(),
            fix: fix.into(),
        }
    }

    /// The same error with another `fix`, for a caller that knows better what to do
    /// than the reader it called (an ensemble member's file is fixed by rerunning the
    /// member, not the command that wrote it). Errors without a fix pass unchanged.
    pub(crate) fn with_fix(self, fix: impl Into<String>) -> Self {
        match self {
            Error::BadInput {
                path,
                place,
                problem,
                ..
            } => Error::BadInput {
                path,
                place,
                problem,
                fix: fix.into(),
            },
            other => other,
        }
    }
}
