//! The [`PoseTracker`] suite.

use std::future::Future;

use super::{
    Check, ConformanceOptions, Report, Runner, Step, Subject, bounded, fail, fresh, must, refused,
    skip_without_stall, teardown,
};
use crate::device::{PoseSample, PoseTracker, Stamped};
use crate::error::{ErrorKind, Result};
use crate::testing::Patience;

const NOT_ENABLED: &[ErrorKind] = &[ErrorKind::NotEnabled];
const STALLED: &[ErrorKind] = &[ErrorKind::Timeout, ErrorKind::Connection];

/// Runs the [`PoseTracker`] suite: each check on a fresh device from `make`.
pub async fn tracker<P, F, Fut>(mut make: F, options: &ConformanceOptions) -> Report
where
    P: PoseTracker,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<P>>>,
{
    let mut run = Runner::new("PoseTracker");
    let step = describes(&mut make, options, &mut run).await;
    run.record(Check::Describes, step);
    let step = refuses_before_start(&mut make, options).await;
    run.record(Check::RefusesBeforeStart, step);
    let (formed, ordered) = streams(&mut make, options).await;
    run.record(Check::Streams, formed);
    run.record(Check::StampsMonotonic, ordered);
    let step = resets(&mut make, options).await;
    run.record(Check::Resets, step);
    let step = refuses_after_stop(&mut make, options).await;
    run.record(Check::RefusesAfterStop, step);
    let step = stall_is_an_error(&mut make, options).await;
    run.record(Check::StallIsAnError, step);
    run.report
}

async fn describes<P, F, Fut>(make: &mut F, options: &ConformanceOptions, run: &mut Runner) -> Step
where
    P: PoseTracker,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<P>>>,
{
    let s = fresh(make, options).await?;
    match s.device.info() {
        Ok(i) => run.report.device = format!("{} {} ({})", i.vendor, i.model, i.backend),
        Err(e) => return fail(format!("info() failed: {e}")),
    }
    match s.device.nominal_rate_hz() {
        Ok(r) if r.is_finite() && r > 0.0 => Ok(()),
        Ok(r) => fail(format!("nominal_rate_hz() is {r}; expected finite and > 0")),
        Err(e) => fail(format!("nominal_rate_hz() failed: {e}")),
    }
}

async fn started<P, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step<Subject<P>>
where
    P: PoseTracker,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<P>>>,
{
    let mut s = fresh(make, options).await?;
    must(options, "start()", s.device.start()).await?;
    Ok(s)
}

async fn refuses_before_start<P, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    P: PoseTracker,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<P>>>,
{
    let mut s = fresh(make, options).await?;
    let out = refused(
        options,
        "next_sample() before start()",
        NOT_ENABLED,
        s.device.next_sample(),
    )
    .await;
    teardown(options, s.device.stop()).await;
    out
}

/// What a sample must be, whatever the device: a finite pose with a unit quaternion,
/// finite velocities and snake_case extras with finite values.
fn well_formed(k: usize, s: &Stamped<PoseSample>) -> Step {
    let v = &s.value;
    let t = v.pose.translation.vector;
    let q = v.pose.rotation.quaternion();
    if !t.iter().all(|x| x.is_finite()) || !q.coords.iter().all(|x| x.is_finite()) {
        return fail(format!("sample {k} has a non-finite pose: {:?}", v.pose));
    }
    if (q.norm() - 1.0).abs() > 1e-6 {
        return fail(format!(
            "sample {k}'s rotation is not a unit quaternion (norm {})",
            q.norm()
        ));
    }
    for (name, vel) in [
        ("linear_velocity", v.linear_velocity),
        ("angular_velocity", v.angular_velocity),
    ] {
        if let Some(vel) = vel
            && !vel.iter().all(|x| x.is_finite())
        {
            return fail(format!("sample {k}'s {name} is not finite: {vel:?}"));
        }
    }
    for (name, value) in &v.extra {
        let snake = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
        if !snake || !value.is_finite() {
            return fail(format!(
                "sample {k}'s extra ({name:?}, {value}) must have a snake_case name and a \
                 finite value"
            ));
        }
    }
    Ok(())
}

/// Host and device times in order.
fn in_order(k: usize, prev: &Stamped<PoseSample>, s: &Stamped<PoseSample>) -> Step {
    if s.host < prev.host {
        return fail(format!(
            "sample {k} is stamped {:?}, before the previous one ({:?})",
            s.host, prev.host
        ));
    }
    if let (Some(a), Some(b)) = (prev.device_s, s.device_s)
        && b < a
    {
        return fail(format!(
            "sample {k} has device time {b} s, before the previous {a} s"
        ));
    }
    Ok(())
}

/// Reads the samples once and judges them twice: well formed, and stamped in order.
async fn streams<P, F, Fut>(make: &mut F, options: &ConformanceOptions) -> (Step, Step)
where
    P: PoseTracker,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<P>>>,
{
    let mut s = match started(make, options).await {
        Ok(s) => s,
        Err(v) => {
            let again = super::Verdict::Fail(format!("no device to stream from: {v:?}"));
            return (Err(v), Err(again));
        }
    };
    let mut samples = Vec::new();
    let mut read = Ok(());
    for _ in 0..options.samples {
        match must(options, "next_sample()", s.device.next_sample()).await {
            Ok(sample) => samples.push(sample),
            Err(v) => {
                read = Err(v);
                break;
            }
        }
    }
    teardown(options, s.device.stop()).await;
    let formed = read.and_then(|()| {
        samples
            .iter()
            .enumerate()
            .try_for_each(|(k, x)| well_formed(k, x))
    });
    let ordered = if samples.len() < options.samples.max(2) {
        fail(format!(
            "only {} of {} samples could be read to compare their stamps",
            samples.len(),
            options.samples
        ))
    } else {
        samples
            .windows(2)
            .enumerate()
            .try_for_each(|(k, w)| in_order(k + 1, &w[0], &w[1]))
    };
    (formed, ordered)
}

async fn resets<P, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    P: PoseTracker,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<P>>>,
{
    let mut s = started(make, options).await?;
    let out = async {
        let before = must(options, "next_sample()", s.device.next_sample()).await?;
        must(options, "reset() while streaming", s.device.reset()).await?;
        for k in 0..3 {
            let after = must(
                options,
                "next_sample() after reset()",
                s.device.next_sample(),
            )
            .await?;
            well_formed(k, &after)?;
            in_order(k, &before, &after)?;
        }
        Ok(())
    }
    .await;
    teardown(options, s.device.stop()).await;
    out
}

async fn refuses_after_stop<P, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    P: PoseTracker,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<P>>>,
{
    let mut s = fresh(make, options).await?;
    let out = async {
        // Stopping what never started is harmless: Ok, or NotEnabled saying so.
        if let Err(e) = bounded(options, "stop() before start()", s.device.stop()).await?
            && e.kind() != ErrorKind::NotEnabled
        {
            return fail(format!(
                "stop() before start() failed with {:?} ({e}); expected Ok or NotEnabled",
                e.kind()
            ));
        }
        must(options, "start()", s.device.start()).await?;
        must(options, "next_sample()", s.device.next_sample()).await?;
        must(options, "stop()", s.device.stop()).await?;
        refused(
            options,
            "next_sample() after stop()",
            NOT_ENABLED,
            s.device.next_sample(),
        )
        .await?;
        if let Err(e) = bounded(options, "stop() twice", s.device.stop()).await?
            && e.kind() != ErrorKind::NotEnabled
        {
            return fail(format!(
                "a second stop() failed with {:?} ({e}); expected Ok or NotEnabled",
                e.kind()
            ));
        }
        // And the stream can start again.
        must(options, "start() after stop()", s.device.start()).await?;
        must(
            options,
            "next_sample() after a restart",
            s.device.next_sample(),
        )
        .await?;
        Ok(())
    }
    .await;
    teardown(options, s.device.stop()).await;
    out
}

async fn stall_is_an_error<P, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    P: PoseTracker,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<P>>>,
{
    let mut s = started(make, options).await?;
    let out = async {
        must(options, "next_sample()", s.device.next_sample()).await?;
        if !s.stall() {
            return Err(skip_without_stall());
        }
        let mut patience = Patience::new("the tracker to report its stall", options.fault_bound);
        loop {
            match bounded(
                options,
                "next_sample() after a stall",
                s.device.next_sample(),
            )
            .await?
            {
                Err(e) if STALLED.contains(&e.kind()) => return Ok(()),
                Err(e) => {
                    return fail(format!(
                        "a stalled tracker reported {:?} ({e}); expected Timeout or Connection",
                        e.kind()
                    ));
                }
                // Samples already on their way may still arrive.
                Ok(_) => {}
            }
            if patience.tick().await.is_err() {
                return fail(format!(
                    "the tracker kept delivering samples for {:?} after it stalled",
                    options.fault_bound
                ));
            }
        }
    }
    .await;
    teardown(options, s.device.stop()).await;
    out
}
