//! The [`Arm`] suite.

use std::future::Future;
use std::time::Duration;

use super::{
    Check, ConformanceOptions, Report, Runner, Step, Subject, bounded, fail, fresh, must, refused,
    skip_without_stall, teardown,
};
use crate::device::{Arm, ArmModel};
use crate::error::{ErrorKind, Result};
use crate::testing::Patience;

const NOT_ENABLED: &[ErrorKind] = &[ErrorKind::NotEnabled];
const REFUSED_VALUE: &[ErrorKind] = &[ErrorKind::OutOfLimit, ErrorKind::InvalidData];
/// Before connect or after disconnect there is no arm to stop: saying so is fine too.
const STOP_UNCONNECTED: &[ErrorKind] = &[ErrorKind::NotEnabled];
const STALLED: &[ErrorKind] = &[ErrorKind::Timeout, ErrorKind::Connection];

/// Runs the [`Arm`] suite: each check on a fresh device from `make`.
///
/// The arm must accept the lifecycle `connect` -> `enable` -> `disable` -> `disconnect` on
/// its own (a simulator that needs no operator). Motions are small (a few hundredths of a
/// radian on the last joint, well inside the model's velocity, acceleration and jerk
/// limits, streamed at the arm's control period).
pub async fn arm<A, F, Fut>(mut make: F, options: &ConformanceOptions) -> Report
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut run = Runner::new("Arm");
    let described = describes(&mut make, options, &mut run).await;
    run.record(Check::Describes, described);
    let step = refuses_before_connect(&mut make, options).await;
    run.record(Check::RefusesBeforeConnect, step);
    let step = refuses_before_enable(&mut make, options).await;
    run.record(Check::RefusesBeforeEnable, step);
    let step = refuses_after_disable(&mut make, options).await;
    run.record(Check::RefusesAfterDisable, step);
    let step = stop_from_every_state(&mut make, options).await;
    run.record(Check::StopFromEveryState, step);
    let step = refuses_out_of_range(&mut make, options).await;
    run.record(Check::RefusesOutOfRange, step);
    let step = follows_in_range(&mut make, options).await;
    run.record(Check::FollowsInRange, step);
    let step = rests_after_stop(&mut make, options).await;
    run.record(Check::RestsAfterStop, step);
    let step = stamps_monotonic(&mut make, options).await;
    run.record(Check::StampsMonotonic, step);
    let step = stall_is_an_error(&mut make, options).await;
    run.record(Check::StallIsAnError, step);
    run.report
}

async fn describes<A, F, Fut>(make: &mut F, options: &ConformanceOptions, run: &mut Runner) -> Step
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let s = fresh(make, options).await?;
    let info = match s.device.info() {
        Ok(i) => i,
        Err(e) => return fail(format!("info() failed: {e}")),
    };
    run.report.device = format!("{} {} ({})", info.vendor, info.model, info.backend);
    model_of(&s.device)?;
    let period = match s.device.control_period() {
        Ok(p) => p,
        Err(e) => return fail(format!("control_period() failed: {e}")),
    };
    if period.is_zero() || period > Duration::from_secs(1) {
        return fail(format!("control_period() is {period:?}; expected (0, 1 s]"));
    }
    Ok(())
}

/// The model, checked for what the other checks rely on.
fn model_of<A: Arm>(arm: &A) -> Step<ArmModel> {
    let model = match arm.model() {
        Ok(m) => m,
        Err(e) => return fail(format!("model() failed: {e}")),
    };
    if model.dof() == 0 || model.limits.len() != model.dof() {
        return fail(format!(
            "model {} has {} joints and {} limits",
            model.name,
            model.dof(),
            model.limits.len()
        ));
    }
    for (name, l) in model.joint_names.iter().zip(&model.limits) {
        if let Err(e) = l.validate(name) {
            return fail(format!("model {}: {e}", model.name));
        }
    }
    Ok(model)
}

fn period_of<A: Arm>(arm: &A) -> Step<Duration> {
    match arm.control_period() {
        Ok(p) if !p.is_zero() && p <= Duration::from_secs(1) => Ok(p),
        Ok(p) => fail(format!("control_period() is {p:?}")),
        Err(e) => fail(format!("control_period() failed: {e}")),
    }
}

/// Mid-range positions: a set-point every arm accepts as a position.
fn mid_range(model: &ArmModel) -> Vec<f64> {
    model
        .limits
        .iter()
        .map(|l| 0.5 * (l.position_min + l.position_max))
        .collect()
}

async fn connected<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step<Subject<A>>
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = fresh(make, options).await?;
    must(options, "connect()", s.device.connect()).await?;
    Ok(s)
}

async fn enabled<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step<Subject<A>>
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = connected(make, options).await?;
    must(options, "enable() after connect()", s.device.enable()).await?;
    Ok(s)
}

async fn close<A: Arm>(s: &mut Subject<A>, options: &ConformanceOptions) {
    teardown(options, s.device.disable()).await;
    teardown(options, s.device.disconnect()).await;
}

/// The current positions, checked to be finite and of the model's length.
async fn positions<A: Arm>(
    s: &mut Subject<A>,
    model: &ArmModel,
    options: &ConformanceOptions,
    call: &str,
) -> Step<Vec<f64>> {
    let state = must(options, call, s.device.joint_state()).await?;
    let q = state.value.positions;
    if q.len() != model.dof() || q.iter().any(|v| !v.is_finite()) {
        return fail(format!(
            "{call} gave {q:?} for an arm of {} joints",
            model.dof()
        ));
    }
    Ok(q)
}

async fn refuses_before_connect<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = fresh(make, options).await?;
    let model = model_of(&s.device)?;
    let q = mid_range(&model);
    let out = async {
        refused(
            options,
            "servo_joints() before connect()",
            NOT_ENABLED,
            s.device.servo_joints(&q),
        )
        .await?;
        refused(
            options,
            "enable() before connect()",
            NOT_ENABLED,
            s.device.enable(),
        )
        .await?;
        refused(
            options,
            "joint_state() before connect()",
            NOT_ENABLED,
            s.device.joint_state(),
        )
        .await
    }
    .await;
    close(&mut s, options).await;
    out
}

async fn refuses_before_enable<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = connected(make, options).await?;
    let out = async {
        let model = model_of(&s.device)?;
        let q = positions(&mut s, &model, options, "joint_state() after connect()").await?;
        refused(
            options,
            "servo_joints() after connect(), before enable()",
            NOT_ENABLED,
            s.device.servo_joints(&q),
        )
        .await
    }
    .await;
    close(&mut s, options).await;
    out
}

async fn refuses_after_disable<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = enabled(make, options).await?;
    let out = async {
        let model = model_of(&s.device)?;
        let q = positions(&mut s, &model, options, "joint_state() after enable()").await?;
        must(options, "disable()", s.device.disable()).await?;
        refused(
            options,
            "servo_joints() after disable()",
            NOT_ENABLED,
            s.device.servo_joints(&q),
        )
        .await
    }
    .await;
    close(&mut s, options).await;
    out
}

/// `stop` in a state where it may also say there is nothing to stop.
async fn stop_unconnected<A: Arm>(
    s: &mut Subject<A>,
    options: &ConformanceOptions,
    state: &str,
) -> Step {
    let call = format!("stop() {state}");
    match bounded(options, &call, s.device.stop()).await? {
        Ok(()) => Ok(()),
        Err(e) if STOP_UNCONNECTED.contains(&e.kind()) => Ok(()),
        Err(e) => fail(format!(
            "{call} failed with {:?} ({e}); expected Ok or NotEnabled",
            e.kind()
        )),
    }
}

async fn stop_from_every_state<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = fresh(make, options).await?;
    let out = async {
        stop_unconnected(&mut s, options, "before connect()").await?;
        must(options, "connect() after stop()", s.device.connect()).await?;
        must(options, "stop() when connected", s.device.stop()).await?;
        must(options, "enable() after stop()", s.device.enable()).await?;
        must(options, "stop() when enabled", s.device.stop()).await?;
        // The arm must take enable again after a stop: a stop is not a fault.
        must(
            options,
            "enable() after stop() when enabled",
            s.device.enable(),
        )
        .await?;
        must(options, "disable()", s.device.disable()).await?;
        must(options, "stop() when disabled", s.device.stop()).await?;
        must(options, "disconnect()", s.device.disconnect()).await?;
        stop_unconnected(&mut s, options, "after disconnect()").await
    }
    .await;
    close(&mut s, options).await;
    out
}

/// Streams `q` for `cycles` control periods.
async fn hold<A: Arm>(
    s: &mut Subject<A>,
    q: &[f64],
    cycles: usize,
    period: Duration,
    options: &ConformanceOptions,
) -> Step {
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    for _ in 0..cycles {
        tick.tick().await;
        must(
            options,
            "servo_joints() holding the current position",
            s.device.servo_joints(q),
        )
        .await?;
    }
    Ok(())
}

/// Watches the arm for `cycles` periods and fails if any joint leaves `q` by more than the
/// tolerance. (A window of observation, not a wait for an event: nothing should happen.)
async fn stays_at<A: Arm>(
    s: &mut Subject<A>,
    model: &ArmModel,
    q: &[f64],
    cycles: usize,
    period: Duration,
    options: &ConformanceOptions,
    after: &str,
) -> Step {
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    for _ in 0..cycles {
        tick.tick().await;
        let now = positions(s, model, options, "joint_state()").await?;
        if let Some((i, (a, b))) = now
            .iter()
            .zip(q)
            .enumerate()
            .find(|(_, (a, b))| (*a - *b).abs() > options.position_tolerance)
        {
            return fail(format!(
                "after {after}, joint {} ({}) moved from {b:.5} to {a:.5} rad",
                i + 1,
                model.joint_names.get(i).map_or("?", |n| n.as_str())
            ));
        }
    }
    Ok(())
}

async fn refuses_out_of_range<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = enabled(make, options).await?;
    let out = async {
        let model = model_of(&s.device)?;
        let period = period_of(&s.device)?;
        let q0 = positions(&mut s, &model, options, "joint_state() after enable()").await?;
        let last = model.dof() - 1;
        let mut over = q0.clone();
        over[last] = model.limits[last].position_max + 0.1;
        refused(
            options,
            "servo_joints() with the last joint above its position_max",
            &[ErrorKind::OutOfLimit],
            s.device.servo_joints(&over),
        )
        .await?;
        let mut under = q0.clone();
        under[0] = model.limits[0].position_min - 0.1;
        refused(
            options,
            "servo_joints() with the first joint below its position_min",
            &[ErrorKind::OutOfLimit],
            s.device.servo_joints(&under),
        )
        .await?;
        let mut long = q0.clone();
        long.push(0.0);
        refused(
            options,
            "servo_joints() with one value too many",
            REFUSED_VALUE,
            s.device.servo_joints(&long),
        )
        .await?;
        let mut nan = q0.clone();
        nan[last] = f64::NAN;
        refused(
            options,
            "servo_joints() with a NaN",
            REFUSED_VALUE,
            s.device.servo_joints(&nan),
        )
        .await?;
        stays_at(
            &mut s,
            &model,
            &q0,
            25,
            period,
            options,
            "refused set-points",
        )
        .await
    }
    .await;
    close(&mut s, options).await;
    out
}

/// A small motion of the last joint: the 7th-order smooth step (zero velocity,
/// acceleration and jerk at both ends), scaled so that its discrete velocity, acceleration
/// and jerk at `period` stay under half the joint's limits.
pub(super) fn small_motion(
    model: &ArmModel,
    q0: &[f64],
    period: Duration,
    duration_s: f64,
) -> Vec<Vec<f64>> {
    let j = model.dof() - 1;
    let l = model.limits[j];
    let dt = period.as_secs_f64();
    let n = ((duration_s / dt).ceil() as usize).max(8);
    let smooth = |t: f64| {
        let t = t.clamp(0.0, 1.0);
        t.powi(4) * (35.0 - 84.0 * t + 70.0 * t * t - 20.0 * t.powi(3))
    };
    // Unit-amplitude profile with held ends, so the differences include the start and stop.
    let unit: Vec<f64> = (0..n + 8)
        .map(|k| smooth((k as f64 - 4.0) / n as f64))
        .collect();
    let mut peak = [0.0f64; 3];
    for w in unit.windows(4) {
        peak[0] = peak[0].max(((w[1] - w[0]) / dt).abs());
        peak[1] = peak[1].max(((w[2] - 2.0 * w[1] + w[0]) / (dt * dt)).abs());
        peak[2] = peak[2].max(((w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]) / dt.powi(3)).abs());
    }
    let room = (l.position_max - q0[j]).max(q0[j] - l.position_min);
    let toward = if l.position_max - q0[j] >= q0[j] - l.position_min {
        1.0
    } else {
        -1.0
    };
    let amplitude = [
        0.05,
        0.25 * room,
        0.5 * l.velocity / peak[0].max(1e-12),
        0.5 * l.acceleration / peak[1].max(1e-12),
        0.5 * l.jerk / peak[2].max(1e-12),
    ]
    .into_iter()
    .fold(f64::INFINITY, f64::min);
    unit.iter()
        .map(|u| {
            let mut q = q0.to_vec();
            q[j] += toward * amplitude * u;
            q
        })
        .collect()
}

async fn follows_in_range<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = enabled(make, options).await?;
    let out = async {
        let model = model_of(&s.device)?;
        let period = period_of(&s.device)?;
        let q0 = positions(&mut s, &model, options, "joint_state() after enable()").await?;
        let path = small_motion(&model, &q0, period, options.motion_s);
        let mut tick = tokio::time::interval(period);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        for (k, q) in path.iter().enumerate() {
            tick.tick().await;
            if let Err(e) = bounded(options, "servo_joints()", s.device.servo_joints(q)).await? {
                return fail(format!(
                    "set-point {k} of a motion within every limit was refused ({:?}): {e}",
                    e.kind()
                ));
            }
        }
        let Some(target) = path.last() else {
            return fail("the motion is empty");
        };
        let j = model.dof() - 1;
        let mut patience = Patience::new("the arm to reach its set-point", options.settle_bound);
        loop {
            let q = positions(&mut s, &model, options, "joint_state()").await?;
            let off = q
                .iter()
                .zip(target)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if off <= options.position_tolerance {
                return Ok(());
            }
            if patience.tick().await.is_err() {
                return fail(format!(
                    "joint {} was sent from {:.5} to {:.5} rad but the arm is at {:.5} \
                     after {:?} (largest error {off:.5} rad)",
                    j + 1,
                    q0[j],
                    target[j],
                    q[j],
                    options.settle_bound
                ));
            }
            // Keep the stream alive while waiting, as a control loop would.
            must(
                options,
                "servo_joints() holding the set-point",
                s.device.servo_joints(target),
            )
            .await?;
        }
    }
    .await;
    close(&mut s, options).await;
    out
}

async fn rests_after_stop<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = enabled(make, options).await?;
    let out = async {
        let model = model_of(&s.device)?;
        let period = period_of(&s.device)?;
        let q0 = positions(&mut s, &model, options, "joint_state() after enable()").await?;
        hold(&mut s, &q0, 5, period, options).await?;
        must(options, "stop() while streaming", s.device.stop()).await?;
        stays_at(&mut s, &model, &q0, 25, period, options, "stop()").await?;
        // After a stop a set-point far from where the arm rests must not move it there:
        // it is refused (not enabled, or a jump beyond the rate limits).
        let mut far = q0.clone();
        let j = model.dof() - 1;
        let l = model.limits[j];
        far[j] = if l.position_max - q0[j] > q0[j] - l.position_min {
            q0[j] + 0.5 * (l.position_max - q0[j])
        } else {
            q0[j] - 0.5 * (q0[j] - l.position_min)
        };
        let _ = bounded(
            options,
            "servo_joints() after stop()",
            s.device.servo_joints(&far),
        )
        .await?;
        stays_at(
            &mut s,
            &model,
            &q0,
            25,
            period,
            options,
            "stop() and a far set-point",
        )
        .await
    }
    .await;
    close(&mut s, options).await;
    out
}

async fn stamps_monotonic<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = connected(make, options).await?;
    let out = async {
        let period = period_of(&s.device)?;
        let mut tick = tokio::time::interval(period);
        let mut last: Option<(crate::clock::Timestamp, Option<f64>)> = None;
        for k in 0..options.samples {
            tick.tick().await;
            let state = must(options, "joint_state()", s.device.joint_state()).await?;
            if let Some((host, device_s)) = last {
                if state.host < host {
                    return fail(format!(
                        "joint state {k} is stamped {:?}, before the previous one ({host:?})",
                        state.host
                    ));
                }
                if let (Some(a), Some(b)) = (device_s, state.device_s)
                    && b < a
                {
                    return fail(format!(
                        "joint state {k} has device time {b} s, before the previous {a} s"
                    ));
                }
            }
            last = Some((state.host, state.device_s));
        }
        Ok(())
    }
    .await;
    close(&mut s, options).await;
    out
}

async fn stall_is_an_error<A, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    A: Arm,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<A>>>,
{
    let mut s = enabled(make, options).await?;
    let out = async {
        let model = model_of(&s.device)?;
        let period = period_of(&s.device)?;
        let q0 = positions(&mut s, &model, options, "joint_state() after enable()").await?;
        if !s.stall() {
            return Err(skip_without_stall());
        }
        let mut patience = Patience::new("the arm to report its stall", options.fault_bound);
        loop {
            let state = bounded(
                options,
                "joint_state() after a stall",
                s.device.joint_state(),
            )
            .await?;
            let servo = bounded(
                options,
                "servo_joints() after a stall",
                s.device.servo_joints(&q0),
            )
            .await?;
            for r in [state.err(), servo.err()].into_iter().flatten() {
                if STALLED.contains(&r.kind()) {
                    return Ok(());
                }
                // A stop the backend sent on noticing the stall leaves it not enabled;
                // whatever else it says must name the stall.
                if r.kind() != ErrorKind::NotEnabled {
                    return fail(format!(
                        "a stalled arm reported {:?} ({r}); expected Timeout or Connection",
                        r.kind()
                    ));
                }
            }
            if patience.tick().await.is_err() {
                return fail(format!(
                    "the arm kept answering Ok for {:?} after its stream stalled",
                    options.fault_bound
                ));
            }
            tokio::time::sleep(period).await;
        }
    }
    .await;
    close(&mut s, options).await;
    out
}
