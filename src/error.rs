//! The crate's error type. Scene errors name the file and, where there is one, the line.

use std::fmt;
use std::path::{Path, PathBuf};

/// Every error the library reports.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written. The system's message is part of this error's
    /// text and deliberately not its `source()`, so that a chain printer (anyhow's `{:#}`)
    /// does not print it twice.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        cause: std::io::Error,
    },
    /// A scene, mesh or material file is malformed or describes something we cannot render.
    #[error("{location}: {message}")]
    Scene {
        /// File (and line) of the problem.
        location: Location,
        /// What is wrong, in words a user can act on.
        message: String,
    },
    /// A render or method parameter is out of range.
    #[error("invalid parameter: {0}")]
    Param(String),
    /// The requested back end is not compiled into this binary.
    #[error("{0}")]
    BackendUnavailable(String),
    /// Embree reported an error (through its error callback or a null handle).
    #[error("Embree: {0}")]
    Embree(String),
    /// An image or report could not be encoded.
    #[error("{}: {message}", path.display())]
    Output {
        /// The file being written.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// A place in a file: the path and an optional 1-based line number.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    /// The file.
    pub path: PathBuf,
    /// The 1-based line, when known.
    pub line: Option<usize>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{line}", self.path.display()),
            None => write!(f, "{}", self.path.display()),
        }
    }
}

impl Error {
    /// A scene error at `path`, optionally at `line`.
    pub fn scene(path: &Path, line: Option<usize>, message: impl Into<String>) -> Self {
        Error::Scene {
            location: Location {
                path: path.to_path_buf(),
                line,
            },
            message: message.into(),
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            cause: source,
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
