//! The [`Camera`] suite.

use std::future::Future;

use super::{
    Check, ConformanceOptions, Report, Runner, Step, Subject, Verdict, bounded, fail, fresh, must,
    refused, skip_without_stall, teardown,
};
use crate::device::{Camera, Frame, Stamped};
use crate::error::{ErrorKind, Result};
use crate::testing::Patience;

const NOT_ENABLED: &[ErrorKind] = &[ErrorKind::NotEnabled];
const STALLED: &[ErrorKind] = &[ErrorKind::Timeout, ErrorKind::Connection];

/// Runs the [`Camera`] suite: each check on a fresh device from `make`.
///
/// Frames are read [`ConformanceOptions::samples`] at a time; a camera of large frames may
/// want fewer (`ConformanceOptions::default().with_samples(5)`).
pub async fn camera<C, F, Fut>(mut make: F, options: &ConformanceOptions) -> Report
where
    C: Camera,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<C>>>,
{
    let mut run = Runner::new("Camera");
    let step = describes(&mut make, options, &mut run).await;
    run.record(Check::Describes, step);
    let step = refuses_before_start(&mut make, options).await;
    run.record(Check::RefusesBeforeStart, step);
    let (formed, ordered) = streams(&mut make, options).await;
    run.record(Check::Streams, formed);
    run.record(Check::StampsMonotonic, ordered);
    let step = refuses_after_stop(&mut make, options).await;
    run.record(Check::RefusesAfterStop, step);
    let step = stall_is_an_error(&mut make, options).await;
    run.record(Check::StallIsAnError, step);
    run.report
}

async fn describes<C, F, Fut>(make: &mut F, options: &ConformanceOptions, run: &mut Runner) -> Step
where
    C: Camera,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<C>>>,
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

async fn started<C, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step<Subject<C>>
where
    C: Camera,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<C>>>,
{
    let mut s = fresh(make, options).await?;
    must(options, "start()", s.device.start()).await?;
    Ok(s)
}

async fn refuses_before_start<C, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    C: Camera,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<C>>>,
{
    let mut s = fresh(make, options).await?;
    let out = refused(
        options,
        "next_frame() before start()",
        NOT_ENABLED,
        s.device.next_frame(),
    )
    .await;
    teardown(options, s.device.stop()).await;
    out
}

fn well_formed(k: usize, f: &Stamped<Frame>) -> Step {
    match f.value.validate() {
        Ok(()) => Ok(()),
        Err(e) => fail(format!("frame {k} is malformed: {e}")),
    }
}

fn in_order(k: usize, prev: &Stamped<Frame>, f: &Stamped<Frame>) -> Step {
    if f.host < prev.host {
        return fail(format!(
            "frame {k} is stamped {:?}, before the previous one ({:?})",
            f.host, prev.host
        ));
    }
    if let (Some(a), Some(b)) = (prev.device_s, f.device_s)
        && b < a
    {
        return fail(format!(
            "frame {k} has device time {b} s, before the previous {a} s"
        ));
    }
    if f.value.sequence <= prev.value.sequence {
        return fail(format!(
            "frame {k} has sequence number {}, not above the previous {}",
            f.value.sequence, prev.value.sequence
        ));
    }
    Ok(())
}

/// Reads the frames once and judges them twice: well formed, and stamped in order.
async fn streams<C, F, Fut>(make: &mut F, options: &ConformanceOptions) -> (Step, Step)
where
    C: Camera,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<C>>>,
{
    let mut s = match started(make, options).await {
        Ok(s) => s,
        Err(v) => {
            let again = Verdict::Fail(format!("no device to stream from: {v:?}"));
            return (Err(v), Err(again));
        }
    };
    let mut frames = Vec::new();
    let mut read = Ok(());
    for _ in 0..options.samples {
        match must(options, "next_frame()", s.device.next_frame()).await {
            Ok(f) => frames.push(f),
            Err(v) => {
                read = Err(v);
                break;
            }
        }
    }
    teardown(options, s.device.stop()).await;
    let formed = read.and_then(|()| {
        frames
            .iter()
            .enumerate()
            .try_for_each(|(k, f)| well_formed(k, f))
    });
    let ordered = if frames.len() < options.samples.max(2) {
        fail(format!(
            "only {} of {} frames could be read to compare their stamps",
            frames.len(),
            options.samples
        ))
    } else {
        frames
            .windows(2)
            .enumerate()
            .try_for_each(|(k, w)| in_order(k + 1, &w[0], &w[1]))
    };
    (formed, ordered)
}

async fn refuses_after_stop<C, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    C: Camera,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<C>>>,
{
    let mut s = fresh(make, options).await?;
    let out = async {
        if let Err(e) = bounded(options, "stop() before start()", s.device.stop()).await?
            && e.kind() != ErrorKind::NotEnabled
        {
            return fail(format!(
                "stop() before start() failed with {:?} ({e}); expected Ok or NotEnabled",
                e.kind()
            ));
        }
        must(options, "start()", s.device.start()).await?;
        must(options, "next_frame()", s.device.next_frame()).await?;
        must(options, "stop()", s.device.stop()).await?;
        refused(
            options,
            "next_frame() after stop()",
            NOT_ENABLED,
            s.device.next_frame(),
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
        must(options, "start() after stop()", s.device.start()).await?;
        must(
            options,
            "next_frame() after a restart",
            s.device.next_frame(),
        )
        .await?;
        Ok(())
    }
    .await;
    teardown(options, s.device.stop()).await;
    out
}

async fn stall_is_an_error<C, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    C: Camera,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<C>>>,
{
    let mut s = started(make, options).await?;
    let out = async {
        must(options, "next_frame()", s.device.next_frame()).await?;
        if !s.stall() {
            return Err(skip_without_stall());
        }
        let mut patience = Patience::new("the camera to report its stall", options.fault_bound);
        loop {
            match bounded(options, "next_frame() after a stall", s.device.next_frame()).await? {
                Err(e) if STALLED.contains(&e.kind()) => return Ok(()),
                Err(e) => {
                    return fail(format!(
                        "a stalled camera reported {:?} ({e}); expected Timeout or Connection",
                        e.kind()
                    ));
                }
                Ok(_) => {}
            }
            if patience.tick().await.is_err() {
                return fail(format!(
                    "the camera kept delivering frames for {:?} after it stalled",
                    options.fault_bound
                ));
            }
        }
    }
    .await;
    teardown(options, s.device.stop()).await;
    out
}
