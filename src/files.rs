//! Files that appear whole: written under a temporary name and renamed, so
//! a reader sees the old file or the complete new one, never a torn one.

use std::path::{Path, PathBuf};

/// A file could not be written, with the OS's reason as its source.
#[derive(Debug, thiserror::Error)]
#[error("cannot {what} {}", path.display())]
pub struct FileError {
    /// What was being done ("write", "rename into place").
    pub what: &'static str,
    /// The file.
    pub path: PathBuf,
    /// The OS error.
    #[source]
    pub source: std::io::Error,
}

/// The temporary name a file is written under before it is renamed:
/// `<dest>.partial`.
pub fn partial_path(dest: &Path) -> PathBuf {
    let mut tmp = dest.as_os_str().to_owned();
    tmp.push(".partial");
    PathBuf::from(tmp)
}

/// Writes `bytes` to `dest` through `<dest>.partial` and a rename.
///
/// # Errors
/// [`FileError`] naming the file and the operation that failed.
pub fn write_atomic(dest: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let tmp = partial_path(dest);
    std::fs::write(&tmp, bytes).map_err(|source| FileError {
        what: "write",
        path: tmp.clone(),
        source,
    })?;
    std::fs::rename(&tmp, dest).map_err(|source| FileError {
        what: "rename into place",
        path: dest.to_path_buf(),
        source,
    })
}
