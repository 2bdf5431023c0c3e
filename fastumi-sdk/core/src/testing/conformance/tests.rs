//! The suites against toy devices: a correct one of each trait passes every check, and each
//! deliberately broken one (one broken behaviour at a time) fails exactly the check that
//! names that behaviour.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use async_trait::async_trait;
use bytes::Bytes;

use super::*;
use crate::clock::Timestamp;
use crate::device::{
    Arm, ArmModel, Camera, CompensationProfile, DeviceInfo, Frame, Gripper, GripperCommand,
    GripperProfile, JointLimits, JointState, PixelFormat, PoseSample, PoseTracker, Stamped,
};
use crate::error::Error;
use crate::geometry::Pose;

/// Short bounds: a broken device's failing waits cost real time.
fn options() -> ConformanceOptions {
    ConformanceOptions::default().with_bounds(
        Duration::from_secs(2),
        Duration::from_millis(300),
        Duration::from_millis(300),
    )
}

fn info(what: &str) -> DeviceInfo {
    DeviceInfo {
        backend: "toy".into(),
        vendor: "test".into(),
        model: what.into(),
        serial: None,
        firmware: None,
    }
}

/// A fake time line: 1 ms per read; when a flaw asks for it, backwards after the tenth read
/// (so only the checks that read long streams see it).
#[derive(Debug, Default)]
struct Stamps {
    n: u64,
    backwards: bool,
}

impl Stamps {
    fn next(&mut self) -> Timestamp {
        self.n += 1;
        let ms = if self.backwards && self.n > 10 {
            1_000_000 - self.n
        } else {
            self.n
        };
        Timestamp::from_nanos(ms * 1_000_000)
    }
}

fn not_enabled(op: &str, needed: &str) -> Error {
    Error::not_enabled("toy", op, needed)
}

fn stalled(op: &str) -> Error {
    Error::Timeout {
        op: op.into(),
        after: Duration::from_millis(10),
    }
}

/// Asserts that the report failed `check` and nothing else.
#[track_caller]
fn fails_only(report: &Report, check: Check) {
    let failed: Vec<Check> = report.failures().iter().map(|(c, _)| *c).collect();
    assert_eq!(failed, vec![check], "{report}");
}

// ---------------------------------------------------------------- arm

#[derive(Debug, Clone, Copy, PartialEq)]
enum ArmFlaw {
    ZeroPeriod,
    ServoBeforeConnect,
    ServoBeforeEnable,
    WrongKindBeforeEnable,
    DisableIgnored,
    StopNeedsLink,
    NoLimitCheck,
    DoesNotMove,
    StopIgnored,
    ClockBackwards,
    StallHangs,
    StallUnnoticed,
}

struct ToyArm {
    flaw: Option<ArmFlaw>,
    model: ArmModel,
    connected: bool,
    enabled: bool,
    ever_enabled: bool,
    q: Vec<f64>,
    stamps: Stamps,
    stall: Arc<AtomicBool>,
}

fn toy_model() -> ArmModel {
    let l = JointLimits {
        position_min: -1.0,
        position_max: 1.0,
        velocity: 2.0,
        acceleration: 20.0,
        jerk: 200.0,
    };
    ArmModel {
        name: "toy2".into(),
        joint_names: vec!["j1".into(), "j2".into()],
        limits: vec![l; 2],
        urdf: String::new(),
        base_link: "base".into(),
        tip_link: "tip".into(),
    }
}

impl ToyArm {
    fn subject(flaw: Option<ArmFlaw>) -> Subject<ToyArm> {
        let stall = Arc::new(AtomicBool::new(false));
        let arm = ToyArm {
            flaw,
            model: toy_model(),
            connected: false,
            enabled: false,
            ever_enabled: false,
            q: vec![0.1, -0.2],
            stamps: Stamps {
                backwards: flaw == Some(ArmFlaw::ClockBackwards),
                ..Default::default()
            },
            stall: stall.clone(),
        };
        Subject::new(arm).with_stall(move || stall.store(true, Ordering::SeqCst))
    }

    fn is(&self, flaw: ArmFlaw) -> bool {
        self.flaw == Some(flaw)
    }

    async fn stall_check(&self, op: &str) -> Result<()> {
        if self.stall.load(Ordering::SeqCst) {
            if self.is(ArmFlaw::StallHangs) {
                std::future::pending::<()>().await;
            }
            if !self.is(ArmFlaw::StallUnnoticed) {
                return Err(stalled(op));
            }
        }
        Ok(())
    }
}

#[async_trait]
impl Arm for ToyArm {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(info("arm"))
    }
    fn model(&self) -> Result<ArmModel> {
        Ok(self.model.clone())
    }
    fn control_period(&self) -> Result<Duration> {
        Ok(if self.is(ArmFlaw::ZeroPeriod) {
            Duration::ZERO
        } else {
            Duration::from_millis(10)
        })
    }
    async fn connect(&mut self) -> Result<()> {
        self.connected = true;
        Ok(())
    }
    async fn enable(&mut self) -> Result<()> {
        if !self.connected {
            return Err(not_enabled("enable", "connect()"));
        }
        self.enabled = true;
        self.ever_enabled = true;
        Ok(())
    }
    async fn disable(&mut self) -> Result<()> {
        if !self.is(ArmFlaw::DisableIgnored) {
            self.enabled = false;
        }
        Ok(())
    }
    async fn disconnect(&mut self) -> Result<()> {
        self.connected = false;
        self.enabled = false;
        Ok(())
    }
    async fn joint_state(&mut self) -> Result<Stamped<JointState>> {
        if !self.connected {
            return Err(not_enabled("joint_state", "connect()"));
        }
        self.stall_check("joint_state").await?;
        Ok(Stamped::new(
            self.stamps.next(),
            JointState {
                positions: self.q.clone(),
                velocities: None,
            },
        ))
    }
    async fn servo_joints(&mut self, positions: &[f64]) -> Result<()> {
        let may = self.enabled
            || (self.is(ArmFlaw::ServoBeforeConnect) && !self.connected)
            || (self.is(ArmFlaw::ServoBeforeEnable) && self.connected && !self.ever_enabled);
        if !may {
            if self.is(ArmFlaw::WrongKindBeforeEnable) && self.connected && !self.ever_enabled {
                return Err(Error::Connection {
                    device: "toy".into(),
                    reason: "not enabled".into(),
                });
            }
            return Err(not_enabled("servo_joints", "enable()"));
        }
        self.stall_check("servo_joints").await?;
        let q = if self.is(ArmFlaw::NoLimitCheck) {
            positions
                .iter()
                .zip(&self.model.limits)
                .map(|(v, l)| v.clamp(l.position_min, l.position_max))
                .collect()
        } else {
            self.model.check_positions(positions)?;
            positions.to_vec()
        };
        if !self.is(ArmFlaw::DoesNotMove) {
            self.q = q;
        }
        Ok(())
    }
    async fn stop(&mut self) -> Result<()> {
        if self.is(ArmFlaw::StopNeedsLink) && !self.connected {
            return Err(Error::Connection {
                device: "toy".into(),
                reason: "no link".into(),
            });
        }
        if !self.is(ArmFlaw::StopIgnored) {
            self.enabled = false;
        }
        Ok(())
    }
}

async fn arm_report(flaw: Option<ArmFlaw>) -> Report {
    arm(|| async move { Ok(ToyArm::subject(flaw)) }, &options()).await
}

#[tokio::test(start_paused = true)]
async fn a_correct_arm_passes_every_check() {
    let report = arm_report(None).await;
    assert_eq!(report.outcomes.len(), 10, "{report}");
    assert!(
        report.outcomes.iter().all(|(_, o)| *o == Outcome::Passed),
        "{report}"
    );
    assert_eq!(report.device, "test arm (toy)");
}

#[tokio::test(start_paused = true)]
async fn each_broken_arm_fails_its_own_check() {
    let cases = [
        (ArmFlaw::ZeroPeriod, Check::Describes),
        (ArmFlaw::ServoBeforeConnect, Check::RefusesBeforeConnect),
        (ArmFlaw::ServoBeforeEnable, Check::RefusesBeforeEnable),
        (ArmFlaw::WrongKindBeforeEnable, Check::RefusesBeforeEnable),
        (ArmFlaw::DisableIgnored, Check::RefusesAfterDisable),
        (ArmFlaw::StopNeedsLink, Check::StopFromEveryState),
        (ArmFlaw::NoLimitCheck, Check::RefusesOutOfRange),
        (ArmFlaw::DoesNotMove, Check::FollowsInRange),
        (ArmFlaw::StopIgnored, Check::RestsAfterStop),
        (ArmFlaw::ClockBackwards, Check::StampsMonotonic),
        (ArmFlaw::StallHangs, Check::StallIsAnError),
        (ArmFlaw::StallUnnoticed, Check::StallIsAnError),
    ];
    for (flaw, check) in cases {
        let report = arm_report(Some(flaw)).await;
        if flaw == ArmFlaw::ZeroPeriod {
            // Every check that streams needs the period, so they fail too; Describes is the
            // one that names it.
            assert!(report.failed(Check::Describes), "{report}");
            continue;
        }
        fails_only(&report, check);
    }
}

#[tokio::test(start_paused = true)]
async fn a_hang_is_reported_as_a_hang_and_a_missing_injector_as_a_skip() {
    let report = arm_report(Some(ArmFlaw::StallHangs)).await;
    let Some(Outcome::Failed(why)) = report.outcome(Check::StallIsAnError) else {
        panic!("{report}");
    };
    assert!(why.contains("did not return within"), "{why}");

    let report = arm(
        || async {
            let s = ToyArm::subject(None);
            Ok(Subject::new(s.device))
        },
        &options(),
    )
    .await;
    assert!(
        matches!(
            report.outcome(Check::StallIsAnError),
            Some(Outcome::Skipped(_))
        ),
        "{report}"
    );
    report.assert_passed();
    report.assert_passed_skipping(&[Check::StallIsAnError]);
}

#[tokio::test(start_paused = true)]
#[should_panic(expected = "FAIL  RefusesAfterDisable")]
async fn assert_passed_panics_with_the_failure() {
    arm_report(Some(ArmFlaw::DisableIgnored))
        .await
        .assert_passed();
}

#[tokio::test(start_paused = true)]
async fn a_factory_that_fails_fails_every_check_naming_why() {
    let report = arm::<ToyArm, _, _>(
        || async {
            Err(Error::Connection {
                device: "sim".into(),
                reason: "port in use".into(),
            })
        },
        &options(),
    )
    .await;
    assert_eq!(report.failures().len(), report.outcomes.len(), "{report}");
    assert!(report.failures()[0].1.contains("port in use"), "{report}");
}

#[test]
fn a_small_motion_stays_under_half_of_every_limit() {
    let model = toy_model();
    let dt = 0.004;
    let path = arm::small_motion(&model, &[0.0, 0.0], Duration::from_secs_f64(dt), 0.4);
    let l = model.limits[1];
    let x: Vec<f64> = path.iter().map(|q| q[1]).collect();
    let peak = |order: usize| {
        x.windows(order + 1)
            .map(|w| match order {
                1 => (w[1] - w[0]) / dt,
                2 => (w[2] - 2.0 * w[1] + w[0]) / (dt * dt),
                _ => (w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]) / dt.powi(3),
            })
            .fold(0.0f64, |m, v| m.max(v.abs()))
    };
    assert!(peak(1) <= 0.5 * l.velocity + 1e-9);
    assert!(peak(2) <= 0.5 * l.acceleration + 1e-9);
    assert!(peak(3) <= 0.5 * l.jerk + 1e-9);
    let moved = (x[x.len() - 1] - x[0]).abs();
    assert!(moved > 0.001 && moved <= 0.05 + 1e-12, "moved {moved}");
    assert!(
        path.iter().all(|q| q[0] == 0.0),
        "only the last joint moves"
    );
}

// ---------------------------------------------------------------- gripper

#[derive(Debug, Clone, Copy, PartialEq)]
enum GripperFlaw {
    BadProfile,
    CommandBeforeConnect,
    CommandBeforeActivate,
    DisconnectIgnored,
    Clamps,
    Stuck,
    ClockBackwards,
    StallUnnoticed,
}

struct ToyGripper {
    flaw: Option<GripperFlaw>,
    connected: bool,
    ever_connected: bool,
    active: bool,
    width_m: f64,
    stamps: Stamps,
    stall: Arc<AtomicBool>,
}

impl ToyGripper {
    fn subject(flaw: Option<GripperFlaw>) -> Subject<ToyGripper> {
        let stall = Arc::new(AtomicBool::new(false));
        let g = ToyGripper {
            flaw,
            connected: false,
            ever_connected: false,
            active: false,
            width_m: 0.08,
            stamps: Stamps {
                backwards: flaw == Some(GripperFlaw::ClockBackwards),
                ..Default::default()
            },
            stall: stall.clone(),
        };
        Subject::new(g).with_stall(move || stall.store(true, Ordering::SeqCst))
    }
    fn is(&self, flaw: GripperFlaw) -> bool {
        self.flaw == Some(flaw)
    }
    fn stalled(&self) -> bool {
        self.stall.load(Ordering::SeqCst) && !self.is(GripperFlaw::StallUnnoticed)
    }
}

#[async_trait]
impl Gripper for ToyGripper {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(info("gripper"))
    }
    fn profile(&self) -> Result<GripperProfile> {
        Ok(GripperProfile {
            name: "toy".into(),
            max_width_m: if self.is(GripperFlaw::BadProfile) {
                0.0
            } else {
                0.085
            },
            flange_to_tcp_m: 0.17,
            compensation: CompensationProfile::none(0.085),
            max_speed_mps: 0.1,
            max_command_rate_hz: 50.0,
        })
    }
    async fn connect(&mut self) -> Result<()> {
        self.connected = true;
        self.ever_connected = true;
        Ok(())
    }
    async fn activate(&mut self) -> Result<()> {
        if !self.connected {
            return Err(not_enabled("activate", "connect()"));
        }
        self.active = true;
        Ok(())
    }
    async fn disconnect(&mut self) -> Result<()> {
        if !self.is(GripperFlaw::DisconnectIgnored) {
            self.connected = false;
            self.active = false;
        }
        Ok(())
    }
    async fn width(&mut self) -> Result<Stamped<f64>> {
        if !self.connected {
            return Err(not_enabled("width", "connect()"));
        }
        if self.stalled() {
            return Err(stalled("width"));
        }
        Ok(Stamped::new(self.stamps.next(), self.width_m))
    }
    async fn command(&mut self, command: GripperCommand) -> Result<()> {
        let may = self.active
            || (self.is(GripperFlaw::CommandBeforeConnect) && !self.ever_connected)
            || (self.is(GripperFlaw::CommandBeforeActivate) && self.connected);
        if !may {
            return Err(not_enabled("command", "activate()"));
        }
        if self.stalled() {
            return Err(stalled("command"));
        }
        let w = command.width_m;
        let max = 0.085;
        let w = if self.is(GripperFlaw::Clamps) {
            if w.is_finite() {
                w.clamp(0.0, max)
            } else {
                0.0
            }
        } else if !w.is_finite() {
            return Err(Error::invalid_data("toy gripper command", "width is NaN"));
        } else if !(0.0..=max).contains(&w) {
            return Err(Error::out_of_limit(
                "toy gripper width (m)",
                w,
                "[0, 0.085]",
            ));
        } else {
            w
        };
        if !self.is(GripperFlaw::Stuck) {
            self.width_m = w;
        }
        Ok(())
    }
}

#[tokio::test(start_paused = true)]
async fn a_correct_gripper_passes_and_each_broken_one_fails_its_own_check() {
    let report = gripper(|| async { Ok(ToyGripper::subject(None)) }, &options()).await;
    assert_eq!(report.outcomes.len(), 8, "{report}");
    assert!(
        report.outcomes.iter().all(|(_, o)| *o == Outcome::Passed),
        "{report}"
    );
    let cases = [
        (GripperFlaw::BadProfile, Check::Describes),
        (
            GripperFlaw::CommandBeforeConnect,
            Check::RefusesBeforeConnect,
        ),
        (
            GripperFlaw::CommandBeforeActivate,
            Check::RefusesBeforeEnable,
        ),
        (GripperFlaw::DisconnectIgnored, Check::RefusesAfterDisable),
        (GripperFlaw::Clamps, Check::RefusesOutOfRange),
        (GripperFlaw::Stuck, Check::FollowsInRange),
        (GripperFlaw::ClockBackwards, Check::StampsMonotonic),
        (GripperFlaw::StallUnnoticed, Check::StallIsAnError),
    ];
    for (flaw, check) in cases {
        let report = gripper(
            move || async move { Ok(ToyGripper::subject(Some(flaw))) },
            &options(),
        )
        .await;
        if flaw == GripperFlaw::BadProfile || flaw == GripperFlaw::Stuck {
            // Every check that commands a width needs a valid profile (or a gripper that
            // moves); the one named for the flaw must be among the failures.
            assert!(report.failed(check), "{flaw:?}: {report}");
            continue;
        }
        fails_only(&report, check);
    }
}

// ---------------------------------------------------------------- tracker

#[derive(Debug, Clone, Copy, PartialEq)]
enum TrackerFlaw {
    NanRate,
    SamplesBeforeStart,
    NanPose,
    ClockBackwards,
    ResetFails,
    StopIgnored,
    StallHangs,
}

struct ToyTracker {
    ever_started: bool,
    flaw: Option<TrackerFlaw>,
    started: bool,
    stamps: Stamps,
    stall: Arc<AtomicBool>,
}

impl ToyTracker {
    fn subject(flaw: Option<TrackerFlaw>) -> Subject<ToyTracker> {
        let stall = Arc::new(AtomicBool::new(false));
        let t = ToyTracker {
            ever_started: false,
            flaw,
            started: false,
            stamps: Stamps {
                backwards: flaw == Some(TrackerFlaw::ClockBackwards),
                ..Default::default()
            },
            stall: stall.clone(),
        };
        Subject::new(t).with_stall(move || stall.store(true, Ordering::SeqCst))
    }
    fn is(&self, flaw: TrackerFlaw) -> bool {
        self.flaw == Some(flaw)
    }
}

#[async_trait]
impl PoseTracker for ToyTracker {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(info("tracker"))
    }
    fn nominal_rate_hz(&self) -> Result<f64> {
        Ok(if self.is(TrackerFlaw::NanRate) {
            f64::NAN
        } else {
            200.0
        })
    }
    async fn start(&mut self) -> Result<()> {
        self.started = true;
        self.ever_started = true;
        Ok(())
    }
    async fn stop(&mut self) -> Result<()> {
        if !self.is(TrackerFlaw::StopIgnored) {
            self.started = false;
        }
        Ok(())
    }
    async fn next_sample(&mut self) -> Result<Stamped<PoseSample>> {
        if !self.started && (self.ever_started || !self.is(TrackerFlaw::SamplesBeforeStart)) {
            return Err(not_enabled("next_sample", "start()"));
        }
        if self.stall.load(Ordering::SeqCst) {
            if self.is(TrackerFlaw::StallHangs) {
                std::future::pending::<()>().await;
            }
            return Err(stalled("next_sample"));
        }
        let host = self.stamps.next();
        // Late in a stream, so only the check that reads a long stream sees it.
        let x = if self.is(TrackerFlaw::NanPose) && self.stamps.n > 10 {
            f64::NAN
        } else {
            0.1
        };
        Ok(Stamped::new(
            host,
            PoseSample {
                pose: Pose::translation(x, 0.0, 0.0),
                linear_velocity: None,
                angular_velocity: None,
                confidence: crate::device::Confidence::High,
                extra: vec![("accel_x_mps2", 0.0)],
            },
        ))
    }
    async fn reset(&mut self) -> Result<()> {
        if self.is(TrackerFlaw::ResetFails) {
            return Err(Error::Unsupported {
                what: "reset".into(),
                by: "toy".into(),
            });
        }
        Ok(())
    }
}

#[tokio::test(start_paused = true)]
async fn a_correct_tracker_passes_and_each_broken_one_fails_its_own_check() {
    let report = tracker(|| async { Ok(ToyTracker::subject(None)) }, &options()).await;
    assert_eq!(report.outcomes.len(), 7, "{report}");
    assert!(
        report.outcomes.iter().all(|(_, o)| *o == Outcome::Passed),
        "{report}"
    );
    let cases = [
        (TrackerFlaw::NanRate, Check::Describes),
        (TrackerFlaw::SamplesBeforeStart, Check::RefusesBeforeStart),
        (TrackerFlaw::NanPose, Check::Streams),
        (TrackerFlaw::ClockBackwards, Check::StampsMonotonic),
        (TrackerFlaw::ResetFails, Check::Resets),
        (TrackerFlaw::StopIgnored, Check::RefusesAfterStop),
        (TrackerFlaw::StallHangs, Check::StallIsAnError),
    ];
    for (flaw, check) in cases {
        let report = tracker(
            move || async move { Ok(ToyTracker::subject(Some(flaw))) },
            &options(),
        )
        .await;
        fails_only(&report, check);
    }
}

// ---------------------------------------------------------------- camera

#[derive(Debug, Clone, Copy, PartialEq)]
enum CameraFlaw {
    ZeroRate,
    FramesBeforeStart,
    ShortFrame,
    SequenceRepeats,
    StopIgnored,
    StallWrongKind,
}

struct ToyCamera {
    ever_started: bool,
    flaw: Option<CameraFlaw>,
    started: bool,
    sequence: u64,
    stamps: Stamps,
    stall: Arc<AtomicBool>,
}

impl ToyCamera {
    fn subject(flaw: Option<CameraFlaw>) -> Subject<ToyCamera> {
        let stall = Arc::new(AtomicBool::new(false));
        let c = ToyCamera {
            ever_started: false,
            flaw,
            started: false,
            sequence: 0,
            stamps: Stamps::default(),
            stall: stall.clone(),
        };
        Subject::new(c).with_stall(move || stall.store(true, Ordering::SeqCst))
    }
    fn is(&self, flaw: CameraFlaw) -> bool {
        self.flaw == Some(flaw)
    }
}

#[async_trait]
impl Camera for ToyCamera {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(info("camera"))
    }
    fn nominal_rate_hz(&self) -> Result<f64> {
        Ok(if self.is(CameraFlaw::ZeroRate) {
            0.0
        } else {
            30.0
        })
    }
    async fn start(&mut self) -> Result<()> {
        self.started = true;
        self.ever_started = true;
        Ok(())
    }
    async fn stop(&mut self) -> Result<()> {
        if !self.is(CameraFlaw::StopIgnored) {
            self.started = false;
        }
        Ok(())
    }
    async fn next_frame(&mut self) -> Result<Stamped<Frame>> {
        if !self.started && (self.ever_started || !self.is(CameraFlaw::FramesBeforeStart)) {
            return Err(not_enabled("next_frame", "start()"));
        }
        if self.stall.load(Ordering::SeqCst) {
            if self.is(CameraFlaw::StallWrongKind) {
                return Err(Error::protocol("toy camera", "garbage after stall"));
            }
            return Err(stalled("next_frame"));
        }
        if !self.is(CameraFlaw::SequenceRepeats) {
            self.sequence += 1;
        }
        let len = if self.is(CameraFlaw::ShortFrame) {
            7
        } else {
            4 * 2
        };
        Ok(Stamped::new(
            self.stamps.next(),
            Frame {
                width: 4,
                height: 2,
                format: PixelFormat::Gray8,
                sequence: self.sequence,
                data: Bytes::from(vec![0u8; len]),
            },
        ))
    }
}

#[tokio::test(start_paused = true)]
async fn a_correct_camera_passes_and_each_broken_one_fails_its_own_check() {
    let report = camera(|| async { Ok(ToyCamera::subject(None)) }, &options()).await;
    assert_eq!(report.outcomes.len(), 6, "{report}");
    assert!(
        report.outcomes.iter().all(|(_, o)| *o == Outcome::Passed),
        "{report}"
    );
    let cases = [
        (CameraFlaw::ZeroRate, Check::Describes),
        (CameraFlaw::FramesBeforeStart, Check::RefusesBeforeStart),
        (CameraFlaw::ShortFrame, Check::Streams),
        (CameraFlaw::SequenceRepeats, Check::StampsMonotonic),
        (CameraFlaw::StopIgnored, Check::RefusesAfterStop),
        (CameraFlaw::StallWrongKind, Check::StallIsAnError),
    ];
    for (flaw, check) in cases {
        let report = camera(
            move || async move { Ok(ToyCamera::subject(Some(flaw))) },
            &options(),
        )
        .await;
        fails_only(&report, check);
    }
}
