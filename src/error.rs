//! The library's typed error. Every variant says where the problem is (a file,
//! a line, a parameter key) and what was expected, so the binary can print it
//! on one or two lines and exit with status 2.

use std::path::PathBuf;

/// Result alias used across gdamp.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong, with the place it went wrong.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A value on a given line of a text file is malformed.
    #[error("{path}:{line}: {msg}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The 1-based line number in the file.
        line: u64,
        /// What is wrong and what was expected.
        msg: String,
    },
    /// A file as a whole is unusable (empty, missing a column, too short...).
    #[error("{path}: {msg}")]
    File {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong and what was expected.
        msg: String,
    },
    /// A parameter (config key or command-line flag) has a bad value.
    #[error("parameter `{key}`: {msg}")]
    Param {
        /// The config key (`container.length_m`) or flag (`--box-length-m`).
        key: String,
        /// What is wrong and what was expected.
        msg: String,
    },
    /// Input that is wrong in a way not tied to one file or parameter.
    #[error("{0}")]
    Invalid(
        /// The message.
        String,
    ),
    /// A plot could not be drawn.
    #[error("plot {path}: {msg}")]
    Plot {
        /// The output file.
        path: PathBuf,
        /// The drawing backend's message.
        msg: String,
    },
}

impl Error {
    /// Shorthand for [`Error::Param`].
    pub fn param(key: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::Param {
            key: key.into(),
            msg: msg.into(),
        }
    }

    /// Shorthand for [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Shorthand for [`Error::File`].
    pub fn file(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::File {
            path: path.into(),
            msg: msg.into(),
        }
    }

    /// Shorthand for [`Error::Parse`].
    pub fn parse(path: impl Into<PathBuf>, line: u64, msg: impl Into<String>) -> Self {
        Error::Parse {
            path: path.into(),
            line,
            msg: msg.into(),
        }
    }

    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(msg: impl Into<String>) -> Self {
        Error::Invalid(msg.into())
    }
}
