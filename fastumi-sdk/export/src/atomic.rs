//! Outputs appear whole or not at all: everything is written under a temporary name next
//! to the target and renamed at the end, so a crash never leaves a directory or file that
//! looks complete. (A shared atomic-write helper is planned in fastumi-sdk; until it lands
//! this crate does it here.)

use std::path::{Path, PathBuf};

use fastumi_sdk::{Error, Result};

/// `<target>.partial-<pid>`, in the target's directory (so the rename stays on one file
/// system).
pub fn partial_path(target: &Path) -> PathBuf {
    let mut name = target.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".partial-{}", std::process::id()));
    target.with_file_name(name)
}

/// Refuses an existing target: an export never overwrites.
pub fn refuse_existing(target: &Path, flag: &str) -> Result<()> {
    if target.exists() {
        return Err(Error::config(
            flag,
            format!("{} already exists", target.display()),
        ));
    }
    Ok(())
}

/// Renames the finished `partial` to `target`, syncing the parent directory.
pub fn commit(partial: &Path, target: &Path) -> Result<()> {
    std::fs::rename(partial, target).map_err(|e| Error::io("renaming", partial, e))?;
    if let Some(dir) = target.parent().filter(|d| !d.as_os_str().is_empty())
        && let Ok(d) = std::fs::File::open(dir)
    {
        // Best effort: some file systems refuse fsync on a directory.
        let _ = d.sync_all();
    }
    Ok(())
}
