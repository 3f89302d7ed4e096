//! The one error type of the core. Every message names the thing that is wrong (file, line, array,
//! parameter) and what was expected, so the Python layer can show it as it is.

use std::path::{Path, PathBuf};

/// Errors raised by vdtex-core. The Python bindings map each variant to one exception class
/// (`rust/python/src/errors.rs`).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A mesh could not be read or is not a usable surface.
    #[error("{0}")]
    Mesh(String),
    /// A camera's intrinsics, pose or size are invalid.
    #[error("{0}")]
    Camera(String),
    /// No usable GPU adapter, or the GPU reported an error.
    #[error("{0}")]
    Gpu(String),
    /// An argument has the wrong shape, size or value.
    #[error("{0}")]
    Value(String),
    /// An argument has the wrong type (a number where a name was expected, a bool for an integer).
    #[error("{0}")]
    Type(String),
    /// A file is truncated, corrupt or not in the expected format.
    #[error("{0}")]
    Format(String),
    /// A build or view would need more memory than is available or allowed.
    #[error("{0}")]
    Memory(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// The I/O error of `path`, for `map_err`: `.map_err(Error::io(path))`.
    pub fn io(path: &Path) -> impl Fn(std::io::Error) -> Error + Copy + '_ {
        move |source| Error::Io { path: path.to_path_buf(), source }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
