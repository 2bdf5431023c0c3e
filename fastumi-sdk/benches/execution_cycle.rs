//! Per-cycle compute of the execution loop: compensation + IK + trajectory generation, for
//! a 6-axis (xArm 6) and a 7-axis (Franka FR3) model, on a streamed TCP path. Prints p50 and
//! p99 over every cycle of the path (target: p99 <= 100 us). A plain benchmark binary
//! (`cargo bench -p fastumi-sdk --bench execution_cycle`), like `record`: no criterion in
//! the tree yet. The generator step alone is timed as the baseline of the same run.
//!
//! Cases: `set target` (a target at rest, cycles back to back), `moving target` (what the
//! loop does: the IK seeded from the previous solution, the target moving with the path's
//! velocity and the 50 ms look-ahead as its minimum duration), and that same cycle paced at
//! 4 ms as the loop is, once sleeping between cycles and once busy-waiting
//! (`ExecutionConfig::spin_wait_s`). The paced cases run `FASTUMI_BENCH_PACED_CYCLES`
//! cycles (default 1000, 4 s each, after 100 left out).
#![allow(missing_docs, clippy::unwrap_used)]

use std::time::{Duration, Instant};

use fastumi_sdk::device::{ArmModel, GripperProfile};
use fastumi_sdk::execution::{JointSmoother, LoopKinematics, TcpKinematics, compensate};
use fastumi_sdk::geometry::Pose;
use fastumi_sdk::kinematics::{Kinematics, robots};
use nalgebra::{Translation3, Vector3};

struct Rig {
    kin: LoopKinematics,
    smoother: JointSmoother,
    start: Pose,
    profile: GripperProfile,
    last: Option<Vec<f64>>,
}

#[derive(Clone, Copy, PartialEq)]
enum Case {
    SetTarget,
    Moving,
    /// Moving, one cycle every 4 ms; true: busy-wait between cycles, false: sleep.
    Paced(bool),
}

fn rig(model: ArmModel) -> Rig {
    let profile = GripperProfile::by_name("xarm-gripper").unwrap();
    let flange_to_tcp = Pose::from_parts(
        Translation3::new(0.0, 0.0, profile.flange_to_tcp_m),
        nalgebra::UnitQuaternion::identity(),
    );
    let kin = LoopKinematics::new(Kinematics::new(&model, flange_to_tcp).unwrap());
    let q0: Vec<f64> = model
        .limits
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let mid = 0.5 * (l.position_min + l.position_max);
            // Bend away from the straight, singular configuration.
            (mid + if i % 2 == 1 { 0.6 } else { 0.3 })
                .clamp(l.position_min + 0.05, l.position_max - 0.05)
        })
        .collect();
    let start = kin.fk(&q0).unwrap();
    let smoother = JointSmoother::new(&model.limits, 0.004, &q0, 0.01, 1.0).unwrap();
    Rig {
        kin,
        smoother,
        start,
        profile,
        last: None,
    }
}

/// One cycle: the TCP target on a small circle at step k, compensated, IK, generator step.
fn cycle(r: &mut Rig, k: usize, moving: bool) -> bool {
    let a = k as f64 * 0.004;
    let offset = Vector3::new(
        0.03 * a.sin(),
        0.03 * (1.0 - a.cos()),
        0.01 * (2.0 * a).sin(),
    );
    let mut target = r.start;
    target.translation.vector += offset;
    let width = 0.0425 * (1.0 + a.cos());
    let c = compensate(&target, width, &r.profile.compensation);
    let seed = match (&r.last, moving) {
        (Some(q), true) => q.clone(),
        _ => r.smoother.position().to_vec(),
    };
    let solved = match r.kin.ik(&c, &seed) {
        Ok(q) if moving => {
            let qd: Vec<f64> = match &r.last {
                Some(p) => q.iter().zip(p).map(|(a, b)| (a - b) / 0.004).collect(),
                None => vec![0.0; q.len()],
            };
            let ok = r.smoother.set_moving_target(&q, &qd, Some(0.05)).is_ok();
            r.last = Some(q);
            ok
        }
        Ok(q) => r.smoother.set_target(&q).is_ok(),
        Err(_) => false,
    };
    let _ = r.smoother.step();
    solved
}

fn percentiles(name: &str, model: ArmModel, case: Case) {
    const PERIOD: Duration = Duration::from_millis(4);
    let mut r = rig(model);
    let n = match case {
        Case::Paced(_) => {
            std::env::var("FASTUMI_BENCH_PACED_CYCLES")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(1000)
                + 100
        }
        _ => 5000,
    };
    let mut us = Vec::with_capacity(n);
    let mut solved = 0;
    let start = Instant::now();
    for k in 0..n {
        if let Case::Paced(spin) = case {
            let deadline = start + PERIOD * k as u32;
            if spin {
                while Instant::now() < deadline {
                    std::hint::spin_loop();
                }
            } else if let Some(d) = deadline.checked_duration_since(Instant::now()) {
                std::thread::sleep(d);
            }
        }
        let t = Instant::now();
        let ok = cycle(&mut r, k, case != Case::SetTarget);
        let elapsed = t.elapsed();
        // The paced cases leave their first 100 cycles out (both alike): the switch from
        // the previous case, not the pacing.
        if !matches!(case, Case::Paced(_)) || k >= 100 {
            solved += ok as usize;
            us.push(elapsed.as_secs_f64() * 1e6);
        }
    }
    let n = us.len();
    us.sort_by(f64::total_cmp);
    let name = match case {
        Case::SetTarget => format!("{name}, set target"),
        Case::Moving => format!("{name}, moving target"),
        Case::Paced(false) => format!("{name}, moving target, 4 ms paced, sleeping"),
        Case::Paced(true) => format!("{name}, moving target, 4 ms paced, spinning"),
    };
    println!(
        "{name}: {solved}/{n} IK solved; per-cycle compute: p50 {:.1} us, p99 {:.1} us, max {:.1} us",
        us[us.len() / 2],
        us[us.len() * 99 / 100],
        us[us.len() - 1]
    );
}

fn main() {
    for _ in 0..2 {
        for case in [Case::SetTarget, Case::Moving] {
            percentiles("xarm6 (6-axis)", robots::xarm6(), case);
            percentiles("franka_fr3 (7-axis)", robots::franka_fr3(), case);
        }
    }
    for spin in [false, true] {
        percentiles("xarm6 (6-axis)", robots::xarm6(), Case::Paced(spin));
    }
    // Baseline: the generator step alone, same machine, same run.
    let mut r = rig(robots::xarm6());
    let mut us = Vec::with_capacity(5000);
    for _ in 0..5000 {
        let t = Instant::now();
        let _ = r.smoother.step();
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    us.sort_by(f64::total_cmp);
    println!(
        "baseline, generator step alone (6-axis, settled): p50 {:.2} us",
        us[us.len() / 2]
    );
}
