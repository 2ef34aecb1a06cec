//! One error type for everything a user can get wrong or the machine can refuse.
//! Every variant prints as one line that names the problem.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A run.toml or command-line parameter is malformed or out of range.
    #[error("parameter `{key}`: {msg}")]
    Param { key: String, msg: String },
    /// The parameter file could not be parsed.
    #[error("{path}: {msg}")]
    ParamFile { path: PathBuf, msg: String },
    /// A snapshot is missing, truncated or inconsistent.
    #[error("snapshot {path}: {msg}")]
    Snapshot { path: PathBuf, msg: String },
    /// A file-system operation failed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The physics cannot proceed (e.g. the h–ρ iteration failed).
    #[error("{0}")]
    Physics(String),
    /// The command cannot be carried out as asked.
    #[error("{0}")]
    Usage(String),
    /// The job needs more memory than the machine has available.
    #[error("{0}")]
    Memory(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn param(key: &str, msg: impl Into<String>) -> Self {
        Error::Param {
            key: key.to_string(),
            msg: msg.into(),
        }
    }

    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    pub fn snapshot(path: impl Into<PathBuf>, msg: impl std::fmt::Display) -> Self {
        Error::Snapshot {
            path: path.into(),
            msg: msg.to_string(),
        }
    }
}
