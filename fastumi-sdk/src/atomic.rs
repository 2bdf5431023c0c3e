//! Atomic outputs: a file appears under its final name only when it is complete.
//!
//! Every writer of a file another program (or a later run) will trust goes through here:
//! it writes `<name>.tmp` next to the destination, fsyncs it (when asked), renames it over
//! the destination and fsyncs the directory, so a crash or a full disk at any moment leaves
//! either the old state or the complete new file, never a file that looks complete but is
//! not. A failed write removes its temporary file. Directories (a Zarr store) are written
//! the same way: [`write_dir_with`].
//!
//! ```no_run
//! use std::io::Write;
//! # fn main() -> fastumi_sdk::Result<()> {
//! fastumi_sdk::atomic::write_bytes("out/summary.json", b"{}", true)?;
//! fastumi_sdk::atomic::write_file("out/table.csv", true, |f| {
//!     writeln!(f, "a,b").map_err(|e| fastumi_sdk::Error::io("writing", "out/table.csv", e))
//! })?;
//! # Ok(()) }
//! ```

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The temporary name a file is written under before its rename (`<name>.tmp`, same
/// directory, so the rename never crosses filesystems).
pub fn temp_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Makes a rename in `path`'s directory durable; a directory that cannot be opened is not
/// an error (some filesystems do not allow it).
pub fn sync_parent(path: &Path) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Runs `write(tmp)`, which must create and fill the file at `tmp`; then fsyncs it (when
/// `fsync`), renames it to `path` and fsyncs the directory. On any error `tmp` is removed
/// and `path` is left as it was.
pub fn write_with<F>(path: &Path, tmp: &Path, fsync: bool, write: F) -> Result<()>
where
    F: FnOnce(&Path) -> Result<()>,
{
    let result = write(tmp).and_then(|()| {
        if fsync {
            File::open(tmp)
                .and_then(|f| f.sync_all())
                .map_err(|e| Error::io("syncing", tmp, e))?;
        }
        std::fs::rename(tmp, path).map_err(|e| Error::io("renaming into place", path, e))
    });
    match result {
        Ok(()) => {
            if fsync {
                sync_parent(path);
            }
            Ok(())
        }
        Err(e) => {
            let _ = std::fs::remove_file(tmp);
            Err(e)
        }
    }
}

/// Writes `path` through a buffered writer on its temporary file (see [`write_with`]).
pub fn write_file<F>(path: impl AsRef<Path>, fsync: bool, fill: F) -> Result<()>
where
    F: FnOnce(&mut BufWriter<File>) -> Result<()>,
{
    let path = path.as_ref();
    let tmp = temp_path(path);
    write_with(path, &tmp, fsync, |tmp| {
        let file = File::create(tmp).map_err(|e| Error::io("creating", tmp, e))?;
        let mut w = BufWriter::with_capacity(1 << 16, file);
        fill(&mut w)?;
        w.flush().map_err(|e| Error::io("writing", tmp, e))
    })
}

/// Writes `bytes` to `path` atomically (see [`write_with`]).
pub fn write_bytes(path: impl AsRef<Path>, bytes: &[u8], fsync: bool) -> Result<()> {
    let path = path.as_ref();
    write_file(path, fsync, |w| {
        w.write_all(bytes)
            .map_err(|e| Error::io("writing", temp_path(path), e))
    })
}

/// Like [`write_with`] for a directory (a Zarr store): `write(tmp)` fills the directory
/// `<path>.tmp` (removed first if a crashed run left one); it is renamed to `path` only
/// when complete. An existing `path` is replaced only after the new one is complete.
pub fn write_dir_with<F>(path: &Path, write: F) -> Result<()>
where
    F: FnOnce(&Path) -> Result<()>,
{
    let tmp = temp_path(path);
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| Error::io("removing", &tmp, e))?;
    }
    let result = write(&tmp).and_then(|()| {
        if path.exists() {
            // rename(2) cannot replace a non-empty directory: move the old one aside first.
            let old = path.with_file_name(format!(
                "{}.old",
                path.file_name()
                    .map(|n| n.to_string_lossy())
                    .unwrap_or_default()
            ));
            let _ = std::fs::remove_dir_all(&old);
            std::fs::rename(path, &old).map_err(|e| Error::io("moving aside", path, e))?;
            std::fs::rename(&tmp, path).map_err(|e| Error::io("renaming into place", path, e))?;
            let _ = std::fs::remove_dir_all(&old);
            Ok(())
        } else {
            std::fs::rename(&tmp, path).map_err(|e| Error::io("renaming into place", path, e))
        }
    });
    match result {
        Ok(()) => {
            sync_parent(path);
            Ok(())
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            Err(e)
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("fastumi-atomic-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_failed_write_leaves_neither_a_temp_file_nor_a_changed_destination() {
        let d = dir("fail");
        let p = d.join("x.json");
        write_bytes(&p, b"old", true).unwrap();
        let err = write_file(&p, true, |w| {
            w.write_all(b"half").unwrap();
            Err(Error::invalid_data("test", "stopped half way"))
        })
        .unwrap_err();
        assert!(err.to_string().contains("stopped half way"), "{err}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert!(!temp_path(&p).exists());
        write_bytes(&p, b"new", false).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_full_disk_is_an_io_error_naming_the_temp_file() {
        let d = dir("full");
        let p = d.join("y.bin");
        std::os::unix::fs::symlink("/dev/full", temp_path(&p)).unwrap();
        let err = write_bytes(&p, &[7u8; 1 << 17], true).unwrap_err();
        assert_eq!(err.kind(), crate::ErrorKind::Io);
        assert!(err.to_string().contains("y.bin.tmp"), "{err}");
        assert!(!p.exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_directory_is_replaced_only_when_the_new_one_is_complete() {
        let d = dir("dir");
        let p = d.join("store.zarr");
        write_dir_with(&p, |t| {
            std::fs::create_dir_all(t).unwrap();
            std::fs::write(t.join("a"), b"1").unwrap();
            Ok(())
        })
        .unwrap();
        let err = write_dir_with(&p, |t| {
            std::fs::create_dir_all(t).unwrap();
            Err(Error::invalid_data("test", "export failed"))
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read(p.join("a")).unwrap(), b"1");
        assert!(!temp_path(&p).exists());
        write_dir_with(&p, |t| {
            std::fs::create_dir_all(t).unwrap();
            std::fs::write(t.join("b"), b"2").unwrap();
            Ok(())
        })
        .unwrap();
        assert!(!p.join("a").exists());
        assert_eq!(std::fs::read(p.join("b")).unwrap(), b"2");
        let _ = std::fs::remove_dir_all(&d);
    }
}
