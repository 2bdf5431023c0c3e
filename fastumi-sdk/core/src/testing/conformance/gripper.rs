//! The [`Gripper`] suite.

use std::future::Future;

use super::{
    Check, ConformanceOptions, Report, Runner, Step, Subject, bounded, fail, fresh, must, refused,
    skip_without_stall, teardown,
};
use crate::device::{Gripper, GripperCommand, GripperProfile};
use crate::error::{ErrorKind, Result};
use crate::testing::Patience;

const NOT_ENABLED: &[ErrorKind] = &[ErrorKind::NotEnabled];
const REFUSED_VALUE: &[ErrorKind] = &[ErrorKind::OutOfLimit, ErrorKind::InvalidData];
const STALLED: &[ErrorKind] = &[ErrorKind::Timeout, ErrorKind::Connection];

/// Runs the [`Gripper`] suite: each check on a fresh device from `make`.
///
/// The gripper must run `connect` -> `activate` on its own and move to widths between 25 %
/// and 75 % of its stroke within [`ConformanceOptions::settle_bound`].
pub async fn gripper<G, F, Fut>(mut make: F, options: &ConformanceOptions) -> Report
where
    G: Gripper,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<G>>>,
{
    let mut run = Runner::new("Gripper");
    let step = describes(&mut make, options, &mut run).await;
    run.record(Check::Describes, step);
    let step = refuses_before_connect(&mut make, options).await;
    run.record(Check::RefusesBeforeConnect, step);
    let step = refuses_before_activate(&mut make, options).await;
    run.record(Check::RefusesBeforeEnable, step);
    let step = refuses_after_disconnect(&mut make, options).await;
    run.record(Check::RefusesAfterDisable, step);
    let step = refuses_out_of_range(&mut make, options).await;
    run.record(Check::RefusesOutOfRange, step);
    let step = follows_in_range(&mut make, options).await;
    run.record(Check::FollowsInRange, step);
    let step = stamps_monotonic(&mut make, options).await;
    run.record(Check::StampsMonotonic, step);
    let step = stall_is_an_error(&mut make, options).await;
    run.record(Check::StallIsAnError, step);
    run.report
}

fn profile_of<G: Gripper>(g: &G) -> Step<GripperProfile> {
    match g.profile() {
        Ok(p) => match p.validate() {
            Ok(()) => Ok(p),
            Err(e) => fail(format!("profile() is not valid: {e}")),
        },
        Err(e) => fail(format!("profile() failed: {e}")),
    }
}

async fn describes<G, F, Fut>(make: &mut F, options: &ConformanceOptions, run: &mut Runner) -> Step
where
    G: Gripper,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<G>>>,
{
    let s = fresh(make, options).await?;
    match s.device.info() {
        Ok(i) => run.report.device = format!("{} {} ({})", i.vendor, i.model, i.backend),
        Err(e) => return fail(format!("info() failed: {e}")),
    }
    profile_of(&s.device).map(|_| ())
}

async fn close<G: Gripper>(s: &mut Subject<G>, options: &ConformanceOptions) {
    teardown(options, s.device.disconnect()).await;
}

async fn activated<G, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step<Subject<G>>
where
    G: Gripper,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<G>>>,
{
    let mut s = fresh(make, options).await?;
    must(options, "connect()", s.device.connect()).await?;
    must(options, "activate() after connect()", s.device.activate()).await?;
    Ok(s)
}

async fn refuses_before_connect<G, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    G: Gripper,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<G>>>,
{
    let mut s = fresh(make, options).await?;
    let out = async {
        let p = profile_of(&s.device)?;
        refused(
            options,
            "command() before connect()",
            NOT_ENABLED,
            s.device.command(GripperCommand::width(0.5 * p.max_width_m)),
        )
        .await?;
        refused(
            options,
            "activate() before connect()",
            NOT_ENABLED,
            s.device.activate(),
        )
        .await
    }
    .await;
    close(&mut s, options).await;
    out
}

async fn refuses_before_activate<G, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    G: Gripper,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<G>>>,
{
    let mut s = fresh(make, options).await?;
    let out = async {
        let p = profile_of(&s.device)?;
        must(options, "connect()", s.device.connect()).await?;
        refused(
            options,
            "command() after connect(), before activate()",
            NOT_ENABLED,
            s.device.command(GripperCommand::width(0.5 * p.max_width_m)),
        )
        .await
    }
    .await;
    close(&mut s, options).await;
    out
}

async fn refuses_after_disconnect<G, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    G: Gripper,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<G>>>,
{
    let mut s = activated(make, options).await?;
    let out = async {
        let p = profile_of(&s.device)?;
        must(options, "disconnect()", s.device.disconnect()).await?;
        refused(
            options,
            "command() after disconnect()",
            NOT_ENABLED,
            s.device.command(GripperCommand::width(0.5 * p.max_width_m)),
        )
        .await
    }
    .await;
    close(&mut s, options).await;
    out
}

/// Reads the width, checked to be finite and within the stroke (with the tolerance).
async fn width_now<G: Gripper>(
    s: &mut Subject<G>,
    p: &GripperProfile,
    options: &ConformanceOptions,
) -> Step<f64> {
    let w = must(options, "width()", s.device.width()).await?.value;
    let tol = options.width_tolerance_m;
    if !w.is_finite() || w < -tol || w > p.max_width_m + tol {
        return fail(format!(
            "width() is {w} m, outside [0, {}] m",
            p.max_width_m
        ));
    }
    Ok(w)
}

/// Waits until the width is within the tolerance of `target`.
async fn reaches<G: Gripper>(
    s: &mut Subject<G>,
    p: &GripperProfile,
    target: f64,
    options: &ConformanceOptions,
    after: &str,
) -> Step {
    let mut patience = Patience::new("the gripper to reach its width", options.settle_bound);
    loop {
        let w = width_now(s, p, options).await?;
        if (w - target).abs() <= options.width_tolerance_m {
            return Ok(());
        }
        if patience.tick().await.is_err() {
            return fail(format!(
                "after {after} the gripper is at {w:.4} m, not {target:.4} m, after {:?}",
                options.settle_bound
            ));
        }
    }
}

async fn refuses_out_of_range<G, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    G: Gripper,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<G>>>,
{
    let mut s = activated(make, options).await?;
    let out = async {
        let p = profile_of(&s.device)?;
        let start = 0.5 * p.max_width_m;
        must(
            options,
            "command() to half the stroke",
            s.device.command(GripperCommand::width(start)),
        )
        .await?;
        reaches(&mut s, &p, start, options, "a command to half the stroke").await?;
        refused(
            options,
            "command() to a negative width",
            &[ErrorKind::OutOfLimit],
            s.device.command(GripperCommand::width(-0.01)),
        )
        .await?;
        refused(
            options,
            "command() beyond max_width_m",
            &[ErrorKind::OutOfLimit],
            s.device
                .command(GripperCommand::width(p.max_width_m + 0.01)),
        )
        .await?;
        refused(
            options,
            "command() to a NaN width",
            REFUSED_VALUE,
            s.device.command(GripperCommand::width(f64::NAN)),
        )
        .await?;
        // Refused commands must not have been carried out: it stays where it was. The
        // gripper is given the settle bound's worth of polls to show any motion.
        let mut polls = 0;
        let mut patience = Patience::new("a refused command to show", options.settle_bound / 10);
        while patience.tick().await.is_ok() {
            polls += 1;
            let w = width_now(&mut s, &p, options).await?;
            if (w - start).abs() > options.width_tolerance_m {
                return fail(format!(
                    "after refused commands the gripper moved from {start:.4} m to {w:.4} m \
                     (poll {polls})"
                ));
            }
        }
        Ok(())
    }
    .await;
    close(&mut s, options).await;
    out
}

async fn follows_in_range<G, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    G: Gripper,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<G>>>,
{
    let mut s = activated(make, options).await?;
    let out = async {
        let p = profile_of(&s.device)?;
        for fraction in [0.25, 0.75] {
            let target = fraction * p.max_width_m;
            must(
                options,
                "command() within the stroke",
                s.device.command(GripperCommand::width(target)),
            )
            .await?;
            reaches(
                &mut s,
                &p,
                target,
                options,
                &format!("a command to {target:.4} m"),
            )
            .await?;
        }
        Ok(())
    }
    .await;
    close(&mut s, options).await;
    out
}

async fn stamps_monotonic<G, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    G: Gripper,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<G>>>,
{
    let mut s = activated(make, options).await?;
    let out = async {
        let mut last = None;
        let mut patience = Patience::new("gripper width samples", options.settle_bound);
        for k in 0..options.samples {
            let w = must(options, "width()", s.device.width()).await?;
            if let Some(host) = last
                && w.host < host
            {
                return fail(format!(
                    "width {k} is stamped {:?}, before the previous one ({host:?})",
                    w.host
                ));
            }
            last = Some(w.host);
            // Gives the device's clock a chance to move between reads.
            let _ = patience.tick().await;
        }
        Ok(())
    }
    .await;
    close(&mut s, options).await;
    out
}

async fn stall_is_an_error<G, F, Fut>(make: &mut F, options: &ConformanceOptions) -> Step
where
    G: Gripper,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Subject<G>>>,
{
    let mut s = activated(make, options).await?;
    let out = async {
        let p = profile_of(&s.device)?;
        if !s.stall() {
            return Err(skip_without_stall());
        }
        let mut patience = Patience::new("the gripper to report its stall", options.fault_bound);
        loop {
            let width = bounded(options, "width() after a stall", s.device.width()).await?;
            let command = bounded(
                options,
                "command() after a stall",
                s.device.command(GripperCommand::width(0.5 * p.max_width_m)),
            )
            .await?;
            if let Some(e) = width.err().or(command.err()) {
                if STALLED.contains(&e.kind()) {
                    return Ok(());
                }
                return fail(format!(
                    "a stalled gripper reported {:?} ({e}); expected Timeout or Connection",
                    e.kind()
                ));
            }
            if patience.tick().await.is_err() {
                return fail(format!(
                    "the gripper kept answering Ok for {:?} after it stalled",
                    options.fault_bound
                ));
            }
        }
    }
    .await;
    close(&mut s, options).await;
    out
}
