//! What the examples share.

use std::path::PathBuf;

/// The flexcrank binary of the same build as the running example
/// (target/<profile>/flexcrank beside target/<profile>/examples/).
///
/// # Panics
/// If the example does not run from a cargo target directory.
pub fn flexcrank_exe() -> PathBuf {
    let me = std::env::current_exe().expect("own path");
    me.parent()
        .and_then(|p| p.parent())
        .expect("an example under target/<profile>/examples")
        .join("flexcrank")
}
