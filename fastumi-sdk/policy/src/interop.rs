//! Test support: the Python peers of the interop tests (`peers/`), found and started the
//! same way by this crate's tests and `fastumi run`'s end-to-end tests.
//!
//! Like `fastumi_tests::python_with`: the interpreter named by an environment variable
//! (else `python3`) must import the modules; without them the test returns early after a
//! loud notice, except under CI (`CI` set), where `.ci/run` installs them and a missing one
//! is a failure.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

/// An interpreter from `$var` (else `python3`) that imports every module, or `None`.
pub fn python_from(var: &str, modules: &[&str]) -> Option<PathBuf> {
    let python = std::env::var_os(var)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("python3"));
    let probe = format!("import {}", modules.join(", "));
    let ok = Command::new(&python)
        .args(["-c", &probe])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if ok {
        return Some(python);
    }
    let msg = format!(
        "{} cannot `{probe}`: run .ci/run, or set {var} to a Python that has them",
        python.display()
    );
    if std::env::var_os("CI").is_some() {
        panic!("{msg}");
    }
    eprintln!("\n!!!!!!!! SKIPPED interop check: {msg} !!!!!!!!\n");
    None
}

/// A peer script of `peers/`.
pub fn peer(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("peers")
        .join(name)
}

/// A child process killed when dropped.
pub struct Peer {
    /// The process.
    pub child: Child,
    /// The port it listens on (127.0.0.1).
    pub port: u16,
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `peers/openpi_server.py` with `args` and reads the port it prints; panics (it is
/// for tests) when it cannot.
pub fn openpi_server(python: &PathBuf, args: &[&str]) -> Peer {
    let mut child = Command::new(python)
        .arg(peer("openpi_server.py"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", python.display()));
    let Some(stdout) = child.stdout.take() else {
        panic!("no stdout from the openpi server")
    };
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .unwrap_or_else(|e| panic!("reading the server's port: {e}"));
    let port = line.trim().parse().unwrap_or_else(|_| {
        let _ = child.kill();
        panic!("the server printed {line:?}, not a port")
    });
    Peer { child, port }
}
