//! One conformance suite per device trait: the checks every implementation must pass, real
//! or simulated, so a backend author learns what the trait promises from a failing test
//! rather than from a robot.
//!
//! Each suite is an async function that takes a factory of fresh devices and
//! [`ConformanceOptions`], runs its checks one after the other (each on a device of its own)
//! and returns a [`Report`]. A backend's test calls it against its simulator:
//!
//! ```
//! use fastumi_core::Arm;
//! use fastumi_core::testing::conformance::{self, ConformanceOptions, Subject};
//!
//! // In a backend's tests, inside a `#[tokio::test]`: `make_arm` starts a simulator and
//! // returns a client of it (see examples/template-arm).
//! async fn the_arm_conforms<A: Arm>(make_arm: impl Fn() -> A) {
//!     let report = conformance::arm(
//!         || {
//!             let arm = make_arm();
//!             async move { Ok(Subject::new(arm)) }
//!         },
//!         &ConformanceOptions::default(),
//!     )
//!     .await;
//!     report.assert_passed();
//! }
//! ```
//!
//! What every suite checks, in the terms of the traits' "Implementing this trait" sections:
//!
//! - the lifecycle order: a command before `connect`/`enable`/`activate`/`start`, or after
//!   `disable`/`stop`, fails with [`ErrorKind::NotEnabled`] (not a silent no-op, not another
//!   kind);
//! - limits: an out-of-range command fails with [`ErrorKind::OutOfLimit`] (or
//!   [`ErrorKind::InvalidData`] for a malformed one) and is not carried out, while a
//!   command within the limits is;
//! - bounded waits: every call returns within [`ConformanceOptions::call_timeout`], and a
//!   device that stops delivering (made to by the subject's stall injector,
//!   [`Subject::with_stall`]) reports [`ErrorKind::Timeout`] or [`ErrorKind::Connection`]
//!   within [`ConformanceOptions::fault_bound`] instead of hanging;
//! - stamps: host times (and device times, where given) never go backwards;
//! - `stop` (arms) is accepted in every state and brings the arm to rest.
//!
//! A check that needs something the subject does not offer (a stall injector) is reported
//! as skipped, with the reason, never as passed.

mod arm;
mod camera;
mod gripper;
mod tracker;

#[cfg(test)]
mod tests;

use std::any::Any;
use std::fmt;
use std::future::Future;
use std::time::Duration;

use crate::error::{ErrorKind, Result};

pub use arm::arm;
pub use camera::camera;
pub use gripper::gripper;
pub use tracker::tracker;

/// A fresh device for one check, with what must live as long as it (its simulator) and,
/// optionally, a way to make it stop delivering.
pub struct Subject<D> {
    /// The device under test.
    pub device: D,
    stall: Option<Box<dyn FnMut() + Send>>,
    keep: Vec<Box<dyn Any + Send>>,
}

impl<D> Subject<D> {
    /// A device with nothing else attached.
    pub fn new(device: D) -> Self {
        Subject {
            device,
            stall: None,
            keep: Vec::new(),
        }
    }

    /// Keeps `value` (a simulator, a server task's guard) alive as long as the device.
    pub fn keeping(mut self, value: impl Any + Send) -> Self {
        self.keep.push(Box::new(value));
        self
    }

    /// How to make the device stop delivering while its link stays open (a simulator's
    /// stalled stream): the suites call it once the device streams, and expect
    /// [`ErrorKind::Timeout`] or [`ErrorKind::Connection`] soon after. Without it the stall
    /// check is skipped.
    pub fn with_stall(mut self, stall: impl FnMut() + Send + 'static) -> Self {
        self.stall = Some(Box::new(stall));
        self
    }

    fn stall(&mut self) -> bool {
        match &mut self.stall {
            Some(f) => {
                f();
                true
            }
            None => false,
        }
    }

    /// How many values are kept alive with the device.
    pub fn kept(&self) -> usize {
        self.keep.len()
    }
}

/// What the suites need to know about the device and the host.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct ConformanceOptions {
    /// Longest any single call may take before it counts as a hang.
    pub call_timeout: Duration,
    /// How soon after a stall a device must report it.
    pub fault_bound: Duration,
    /// How long a commanded motion may take to arrive (arm within `position_tolerance`,
    /// gripper within `width_tolerance_m`).
    pub settle_bound: Duration,
    /// How many samples, frames or states the stream checks read.
    pub samples: usize,
    /// How close (rad or m) an arm joint must come to its set-point, and how still it must
    /// stay when a set-point was refused.
    pub position_tolerance: f64,
    /// How close a gripper must come to a commanded width (m).
    pub width_tolerance_m: f64,
    /// Duration of the small joint motion the arm suite streams (s).
    pub motion_s: f64,
}

impl Default for ConformanceOptions {
    fn default() -> Self {
        ConformanceOptions {
            call_timeout: super::EVENTUALLY,
            fault_bound: super::EVENTUALLY,
            settle_bound: super::EVENTUALLY,
            samples: 20,
            position_tolerance: 0.005,
            width_tolerance_m: 0.002,
            motion_s: 0.4,
        }
    }
}

impl ConformanceOptions {
    /// The defaults with another number of samples.
    pub fn with_samples(mut self, samples: usize) -> Self {
        self.samples = samples.max(2);
        self
    }

    /// The defaults with other bounds on calls, stall reports and motions.
    pub fn with_bounds(mut self, call: Duration, fault: Duration, settle: Duration) -> Self {
        self.call_timeout = call;
        self.fault_bound = fault;
        self.settle_bound = settle;
        self
    }

    /// The defaults with other tolerances on arm positions (rad) and gripper widths (m).
    pub fn with_tolerances(mut self, position: f64, width_m: f64) -> Self {
        self.position_tolerance = position;
        self.width_tolerance_m = width_m;
        self
    }
}

/// One promise of a trait that a suite checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[non_exhaustive]
pub enum Check {
    /// `info` and the static description (model, profile, rate, period) are sane.
    Describes,
    /// Commands before `connect` fail with `NotEnabled`.
    RefusesBeforeConnect,
    /// Commands after `connect` but before `enable`/`activate` fail with `NotEnabled`.
    RefusesBeforeEnable,
    /// Commands after `disable` (arm) or `disconnect` (gripper) fail with `NotEnabled`.
    RefusesAfterDisable,
    /// Reads before `start` fail with `NotEnabled`.
    RefusesBeforeStart,
    /// Reads after `stop` fail with `NotEnabled`; `stop` twice and `stop` before `start`
    /// are harmless.
    RefusesAfterStop,
    /// `stop` is accepted before connect, connected, enabled, disabled and after
    /// disconnect, and the lifecycle goes on after it.
    StopFromEveryState,
    /// After `stop`, the arm stays where it stopped.
    RestsAfterStop,
    /// Out-of-range or malformed commands fail with `OutOfLimit` / `InvalidData` and are
    /// not carried out.
    RefusesOutOfRange,
    /// A command within the limits is accepted and carried out.
    FollowsInRange,
    /// A stream delivers well-formed values (finite poses, valid frames, unit quaternions).
    Streams,
    /// `reset` is accepted while streaming, and the stream goes on.
    Resets,
    /// Host times (and device times where given) never go backwards; frame sequence
    /// numbers increase.
    StampsMonotonic,
    /// A device that stops delivering reports `Timeout` or `Connection` in time.
    StallIsAnError,
}

impl Check {
    /// A short description of the promise, for reports.
    pub fn promise(self) -> &'static str {
        match self {
            Check::Describes => "describes itself sanely",
            Check::RefusesBeforeConnect => "refuses commands before connect with NotEnabled",
            Check::RefusesBeforeEnable => "refuses commands before enable/activate with NotEnabled",
            Check::RefusesAfterDisable => "refuses commands after disable with NotEnabled",
            Check::RefusesBeforeStart => "refuses reads before start with NotEnabled",
            Check::RefusesAfterStop => "refuses reads after stop with NotEnabled",
            Check::StopFromEveryState => "accepts stop in every state",
            Check::RestsAfterStop => "stays at rest after stop",
            Check::RefusesOutOfRange => "refuses out-of-range commands and does not act on them",
            Check::FollowsInRange => "carries out commands within its limits",
            Check::Streams => "streams well-formed values",
            Check::Resets => "accepts reset while streaming",
            Check::StampsMonotonic => "stamps times that never go backwards",
            Check::StallIsAnError => "reports a stall as Timeout or Connection",
        }
    }
}

/// How one check went.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// The device kept the promise.
    Passed,
    /// The device broke it; the text says how.
    Failed(String),
    /// The check could not run (the subject lacks what it needs); the text says why.
    Skipped(String),
}

/// What a suite found: one [`Outcome`] per [`Check`], in the order they ran.
#[derive(Debug, Clone)]
pub struct Report {
    /// Which suite (`Arm`, `Gripper`, `PoseTracker`, `Camera`).
    pub suite: &'static str,
    /// The device, from its `info()` where it gave one.
    pub device: String,
    /// Every check that ran, with its outcome.
    pub outcomes: Vec<(Check, Outcome)>,
}

impl Report {
    /// The outcome of `check`, if the suite has it.
    pub fn outcome(&self, check: Check) -> Option<&Outcome> {
        self.outcomes
            .iter()
            .find(|(c, _)| *c == check)
            .map(|(_, o)| o)
    }

    /// The checks that failed, with what went wrong.
    pub fn failures(&self) -> Vec<(Check, &str)> {
        self.outcomes
            .iter()
            .filter_map(|(c, o)| match o {
                Outcome::Failed(why) => Some((*c, why.as_str())),
                _ => None,
            })
            .collect()
    }

    /// Whether `check` failed.
    pub fn failed(&self, check: Check) -> bool {
        matches!(self.outcome(check), Some(Outcome::Failed(_)))
    }

    /// Panics with the whole report unless every check passed or was skipped.
    #[track_caller]
    pub fn assert_passed(&self) {
        if !self.failures().is_empty() {
            panic!("{self}");
        }
    }

    /// Panics unless every check passed, except those in `may_skip`, which may be skipped
    /// (never failed).
    #[track_caller]
    pub fn assert_passed_skipping(&self, may_skip: &[Check]) {
        let unexpected: Vec<_> = self
            .outcomes
            .iter()
            .filter(|(c, o)| match o {
                Outcome::Passed => false,
                Outcome::Skipped(_) => !may_skip.contains(c),
                Outcome::Failed(_) => true,
            })
            .collect();
        if !unexpected.is_empty() {
            panic!("{self}");
        }
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} conformance of {}:", self.suite, self.device)?;
        for (check, outcome) in &self.outcomes {
            match outcome {
                Outcome::Passed => writeln!(f, "  pass  {check:?}: {}", check.promise())?,
                Outcome::Failed(why) => {
                    writeln!(f, "  FAIL  {check:?}: {}: {why}", check.promise())?
                }
                Outcome::Skipped(why) => writeln!(f, "  skip  {check:?}: {why}")?,
            }
        }
        Ok(())
    }
}

/// Why a check did not pass; `?` on it ends the check.
#[derive(Debug)]
enum Verdict {
    Fail(String),
    Skip(String),
}

type Step<T = ()> = std::result::Result<T, Verdict>;

fn fail<T>(why: impl Into<String>) -> Step<T> {
    Err(Verdict::Fail(why.into()))
}

/// Runs the checks in order and collects their outcomes into a report.
struct Runner {
    report: Report,
}

impl Runner {
    fn new(suite: &'static str) -> Self {
        Runner {
            report: Report {
                suite,
                device: "(device gave no info)".into(),
                outcomes: Vec::new(),
            },
        }
    }

    fn record(&mut self, check: Check, step: Step) {
        let outcome = match step {
            Ok(()) => Outcome::Passed,
            Err(Verdict::Fail(why)) => Outcome::Failed(why),
            Err(Verdict::Skip(why)) => Outcome::Skipped(why),
        };
        self.report.outcomes.push((check, outcome));
    }
}

/// A fresh subject from the factory, or a failed check naming why there is none.
async fn fresh<D, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step<Subject<D>>
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<D>>>,
{
    match tokio::time::timeout(options.call_timeout, make()).await {
        Ok(Ok(s)) => Ok(s),
        Ok(Err(e)) => fail(format!("the factory could not make a device: {e}")),
        Err(_) => fail(format!(
            "the factory did not make a device within {:?}",
            options.call_timeout
        )),
    }
}

/// Awaits one device call, turning a hang into a failure that names the call.
async fn bounded<T>(
    options: &ConformanceOptions,
    call: &str,
    fut: impl Future<Output = Result<T>>,
) -> Step<Result<T>> {
    match tokio::time::timeout(options.call_timeout, fut).await {
        Ok(r) => Ok(r),
        Err(_) => fail(format!(
            "{call} did not return within {:?}: a device that cannot answer must say so with \
             an error (Timeout, Connection), not hang",
            options.call_timeout
        )),
    }
}

/// Awaits a call that must succeed.
async fn must<T>(
    options: &ConformanceOptions,
    call: &str,
    fut: impl Future<Output = Result<T>>,
) -> Step<T> {
    match bounded(options, call, fut).await? {
        Ok(v) => Ok(v),
        Err(e) => fail(format!("{call} failed ({:?}): {e}", e.kind())),
    }
}

/// Awaits a call that must fail with one of `kinds`.
async fn refused<T: fmt::Debug>(
    options: &ConformanceOptions,
    call: &str,
    kinds: &[ErrorKind],
    fut: impl Future<Output = Result<T>>,
) -> Step {
    match bounded(options, call, fut).await? {
        Ok(v) => fail(format!(
            "{call} succeeded ({v:?}) but must fail with {}",
            kinds_text(kinds)
        )),
        Err(e) if kinds.contains(&e.kind()) => Ok(()),
        Err(e) => fail(format!(
            "{call} failed with {:?} ({e}) but must fail with {}",
            e.kind(),
            kinds_text(kinds)
        )),
    }
}

fn kinds_text(kinds: &[ErrorKind]) -> String {
    kinds
        .iter()
        .map(|k| format!("{k:?}"))
        .collect::<Vec<_>>()
        .join(" or ")
}

/// Best-effort teardown: the check's verdict is already decided.
async fn teardown(options: &ConformanceOptions, fut: impl Future<Output = Result<()>>) {
    let _ = tokio::time::timeout(options.call_timeout, fut).await;
}

fn skip_without_stall() -> Verdict {
    Verdict::Skip(
        "the subject has no stall injector (Subject::with_stall); give one where the \
         simulator can stall its stream"
            .into(),
    )
}
