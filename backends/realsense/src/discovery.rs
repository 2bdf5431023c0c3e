//! Which librealsense to load: the rig's `settings.library`, else the environment
//! variable [`ENV_VAR`], else the sonames a librealsense 2.53.1 install provides.

use std::path::{Path, PathBuf};

use crate::error::RealsenseError;
use crate::ffi::Library;

/// The environment variable naming the library when the rig file does not.
pub const ENV_VAR: &str = "FASTUMI_LIBREALSENSE";

/// Sonames tried last, most specific first: Intel's 2.53.1 packages install
/// `librealsense2.so.2.53`; a newer library also loads (API 2.x, x >= 53) and plays
/// recordings, but it no longer drives a live T265.
pub const SONAMES: &[&str] = &[
    "librealsense2.so.2.53",
    "librealsense2.so.2.53.1",
    "librealsense2.so",
    "librealsense2.dylib",
];

/// The candidates in the order they are tried: the configured library alone when set,
/// else the environment variable's alone when set, else [`SONAMES`].
pub fn candidates(configured: Option<&Path>, env: Option<&str>) -> Vec<PathBuf> {
    if let Some(p) = configured {
        return vec![p.to_path_buf()];
    }
    if let Some(e) = env.filter(|e| !e.trim().is_empty()) {
        return vec![PathBuf::from(e)];
    }
    SONAMES.iter().map(PathBuf::from).collect()
}

/// Loads the first candidate that works; the error lists each with why it failed and what
/// to install.
pub fn load(configured: Option<&Path>) -> Result<Library, RealsenseError> {
    let env = std::env::var(ENV_VAR).ok();
    let mut tried = Vec::new();
    for c in candidates(configured, env.as_deref()) {
        let origin = if configured.is_some() {
            "settings.library"
        } else if env.as_deref().is_some_and(|e| !e.trim().is_empty()) {
            ENV_VAR
        } else {
            "soname"
        };
        match Library::open(&c) {
            Ok(lib) => return Ok(lib),
            Err(e @ RealsenseError::ApiVersion { .. }) => return Err(e),
            Err(RealsenseError::Load { detail, .. }) => {
                // dlopen's message starts with the file name again.
                let prefix = format!("{}: ", c.display());
                let why = detail.strip_prefix(&prefix).unwrap_or(&detail);
                tried.push(format!("{} ({origin}): {why}", c.display()));
            }
            Err(e) => tried.push(format!("{} ({origin}): {e}", c.display())),
        }
    }
    Err(RealsenseError::NotFound { tried })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rig_setting_wins_then_the_environment_then_the_sonames() {
        let rig = Path::new("/opt/rs/librealsense2.so");
        assert_eq!(
            candidates(Some(rig), Some("/env/lib.so")),
            vec![rig.to_path_buf()]
        );
        assert_eq!(
            candidates(None, Some("/env/lib.so")),
            vec![PathBuf::from("/env/lib.so")]
        );
        let sonames = candidates(None, Some("  "));
        assert_eq!(
            sonames.first(),
            Some(&PathBuf::from("librealsense2.so.2.53"))
        );
        assert_eq!(sonames.len(), SONAMES.len());
    }

    #[test]
    fn an_absent_library_names_what_was_tried_and_what_to_install() {
        let missing = Path::new("/nonexistent/librealsense2.so.2.53");
        let e = load(Some(missing)).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("/nonexistent/librealsense2.so.2.53 (settings.library)"),
            "{text}"
        );
        assert!(text.contains("2.53.1"), "{text}");
        assert_eq!(
            fastumi_core::Error::from(e).kind(),
            fastumi_core::ErrorKind::Config
        );
    }

    #[test]
    fn a_file_that_is_not_a_library_is_refused_without_a_crash() {
        let dir = std::env::temp_dir().join(format!("fastumi-rs-notlib-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("librealsense2.so");
        std::fs::write(&f, b"#ROSBAG V2.0\nnot an ELF file").unwrap();
        let e = load(Some(&f)).unwrap_err();
        assert!(matches!(e, RealsenseError::NotFound { .. }), "{e}");
        assert!(e.to_string().contains(&f.display().to_string()), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
