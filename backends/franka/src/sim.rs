//! franka-sim (PyPI `franka-sim`, a MuJoCo server of the libfranka protocol) on loopback, for
//! tests, the benchmark and the example.
//!
//! [`FrankaSim::start`] runs `sim/serve.py` (franka-sim's Python API, bound to 127.0.0.1 on
//! free ports, its gripper server on a port of its own) with `$FR3_MJCF` set to the meshless
//! FR3 model next to it (`sim/fr3_meshless.xml`) unless the caller set one, waits until the
//! server really answers (a libfranka connect and a state read: the port is bound before
//! physics is ready), and kills it when dropped.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fastumi_core::{Error, Result};

/// The environment variable naming the Python interpreter that has franka-sim.
pub const PYTHON_ENV: &str = "FASTUMI_FRANKA_PYTHON";

/// The meshless FR3 MJCF shipped with this crate.
pub fn fr3_mjcf() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sim/fr3_meshless.xml")
}

fn serve_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sim/serve.py")
}

/// The interpreter with franka-sim: `$FASTUMI_FRANKA_PYTHON`, else `python3`, if
/// `import franka_sim` works there; otherwise an error saying how to get one.
pub fn python() -> Result<PathBuf> {
    let python = std::env::var_os(PYTHON_ENV)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("python3"));
    let ok = Command::new(&python)
        .args(["-c", "import franka_sim"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if ok {
        Ok(python)
    } else {
        Err(Error::config(
            "franka-sim",
            format!(
                "{} cannot `import franka_sim`: pip install franka-sim into a venv of its own (it pins numpy 1.26) and set {PYTHON_ENV} to its python",
                python.display()
            ),
        ))
    }
}

/// For tests: the interpreter, or `None` after a loud notice; under CI (`CI` set) a
/// missing franka-sim is a failure, because `.ci/run` installs it.
pub fn python_or_skip(test: &str) -> Option<PathBuf> {
    match python() {
        Ok(p) => Some(p),
        Err(e) => {
            if std::env::var_os("CI").is_some() {
                panic!("{test}: {e}");
            }
            eprintln!("\n!!!!!!!! SKIPPED {test}: {e} !!!!!!!!\n");
            None
        }
    }
}

/// How to start the simulator.
#[derive(Debug, Clone)]
pub struct FrankaSimOptions {
    /// The interpreter with franka-sim.
    pub python: PathBuf,
    /// Abort motions whose commands break the FCI's position, velocity, acceleration or
    /// jerk limits (`--enforce-motion-limits`): what provokes a reflex. Off by default:
    /// under load it gives false reflexes on long motions.
    pub enforce_motion_limits: bool,
    /// Abort on a run of lost command cycles (`--enforce-comm-constraints`).
    pub enforce_comm_constraints: bool,
    /// An object of this width (m) sits between the Hand's fingers, so a grasp at it
    /// succeeds; `None`: an empty hand, every grasp closes on nothing.
    pub gripper_object_width_m: Option<f64>,
    /// How long to wait for the server to answer.
    pub startup_timeout: Duration,
}

impl FrankaSimOptions {
    /// Defaults: no enforcement, 90 s to start.
    pub fn new(python: PathBuf) -> Self {
        FrankaSimOptions {
            python,
            enforce_motion_limits: false,
            enforce_comm_constraints: false,
            gripper_object_width_m: None,
            startup_timeout: Duration::from_secs(90),
        }
    }
}

/// A running franka-sim, killed when dropped.
#[derive(Debug)]
pub struct FrankaSim {
    child: Option<Child>,
    /// `127.0.0.1:port` of the robot (FCI) server.
    pub robot_address: String,
    /// `127.0.0.1:port` of the gripper server.
    pub gripper_address: String,
    log: PathBuf,
}

fn free_port() -> Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0")
        .map_err(|e| Error::io("binding", "127.0.0.1:0 to find a free port", e))?;
    l.local_addr()
        .map(|a| a.port())
        .map_err(|e| Error::io("reading the address of", "a probe socket", e))
}

impl FrankaSim {
    /// Starts the simulator and waits until it answers a libfranka connect.
    pub fn start(options: &FrankaSimOptions) -> Result<Self> {
        let port = free_port()?;
        let gripper_port = free_port()?;
        let log =
            std::env::temp_dir().join(format!("franka-sim-{}-{port}.log", std::process::id()));
        let log_file = std::fs::File::create(&log).map_err(|e| Error::io("creating", &log, e))?;
        let log_err = log_file
            .try_clone()
            .map_err(|e| Error::io("opening", &log, e))?;
        let mut cmd = Command::new(&options.python);
        cmd.arg(serve_script())
            .arg(port.to_string())
            .arg(gripper_port.to_string());
        if options.enforce_motion_limits {
            cmd.arg("--enforce-motion-limits");
        }
        if options.enforce_comm_constraints {
            cmd.arg("--enforce-comm-constraints");
        }
        if let Some(w) = options.gripper_object_width_m {
            cmd.arg(format!("--gripper-object-width={w}"));
        }
        if std::env::var_os("FR3_MJCF").is_none() {
            cmd.env("FR3_MJCF", fr3_mjcf());
        }
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::from(log_file))
            .stderr(Stdio::from(log_err))
            .spawn()
            .map_err(|e| Error::io("starting", options.python.display().to_string(), e))?;
        let mut sim = FrankaSim {
            child: Some(child),
            robot_address: format!("127.0.0.1:{port}"),
            gripper_address: format!("127.0.0.1:{gripper_port}"),
            log,
        };
        sim.wait_ready(options.startup_timeout)?;
        Ok(sim)
    }

    /// The server's log so far.
    pub fn log(&self) -> String {
        let mut s = String::new();
        if let Ok(mut f) = std::fs::File::open(&self.log) {
            let _ = f.read_to_string(&mut s);
        }
        s
    }

    fn exited(&mut self) -> Option<String> {
        let child = self.child.as_mut()?;
        match child.try_wait() {
            Ok(Some(status)) => Some(format!(
                "franka-sim exited ({status}); log:\n{}",
                self.log()
            )),
            _ => None,
        }
    }

    fn wait_ready(&mut self, timeout: Duration) -> Result<()> {
        let t0 = Instant::now();
        // First the server's own word that physics is up and it accepts clients...
        while !self
            .log()
            .contains("Server ready for new client connection")
        {
            if let Some(why) = self.exited() {
                return Err(Error::config("franka-sim", why));
            }
            if t0.elapsed() > timeout {
                return Err(Error::Timeout {
                    op: format!("franka-sim to start; log:\n{}", self.log()),
                    after: timeout,
                });
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        // ...then a real libfranka connect and state read, on a thread of its own (a
        // connect to a busy server blocks), dropped before anyone else connects.
        let addr = self.robot_address.clone();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let r = franka::Robot::new(&addr, franka::RealtimeConfig::Ignore)
                .and_then(|robot| robot.read_once().map(|_| ()));
            let _ = tx.send(r);
        });
        let left = timeout
            .saturating_sub(t0.elapsed())
            .max(Duration::from_secs(5));
        match rx.recv_timeout(left) {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(Error::Connection {
                device: format!("franka-sim at {}", self.robot_address),
                reason: format!("readiness probe: {e}; log:\n{}", self.log()),
            }),
            Err(_) => Err(Error::Timeout {
                op: format!("franka-sim's first robot state; log:\n{}", self.log()),
                after: left,
            }),
        }
    }

    /// Kills the server at once (SIGKILL), as a crash would.
    pub fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

impl Drop for FrankaSim {
    fn drop(&mut self) {
        self.kill();
        let _ = std::fs::remove_file(&self.log);
    }
}
