//! The real librealsense for the tests: `FASTUMI_LIBREALSENSE` (set by `.ci/run`, or by
//! hand after `scripts/fetch-librealsense.sh`). Without it the tests skip loudly; under CI
//! (`CI` set) they fail.

#![allow(dead_code)]

use std::path::PathBuf;

use fastumi_realsense::Library;

pub fn library() -> Option<Library> {
    let path = std::env::var_os(fastumi_realsense::discovery::ENV_VAR).map(PathBuf::from);
    let under_ci = std::env::var_os("CI").is_some();
    match path {
        Some(p) => match Library::open(&p) {
            Ok(lib) => Some(lib),
            Err(e) => panic!(
                "{} = {} does not load: {e}",
                fastumi_realsense::discovery::ENV_VAR,
                p.display()
            ),
        },
        None if under_ci => panic!(
            "CI is set but {} is not: .ci/run must fetch librealsense 2.53.1 (backends/realsense/scripts/fetch-librealsense.sh)",
            fastumi_realsense::discovery::ENV_VAR
        ),
        None => {
            eprintln!(
                "SKIPPED: {} is not set; run backends/realsense/scripts/fetch-librealsense.sh DIR and export it to run this test against librealsense",
                fastumi_realsense::discovery::ENV_VAR
            );
            None
        }
    }
}

pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fastumi-realsense-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}
