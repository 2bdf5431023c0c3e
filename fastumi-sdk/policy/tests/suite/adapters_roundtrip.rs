//! The adapters against episodes converted by the SDK: a simulated recording is converted
//! with `fastumi_sdk::convert` to every layout; each step's observation, fed through the
//! adapters, gives back the file's own state row, and the file's own action rows, read back
//! as a policy's chunk, give back the episode's own TCP poses, joints and gripper widths at
//! the right times.

use std::time::Duration;

use fastumi_policy::spec::{ActionSpec, StateSpec};
use fastumi_policy::{ActionLayout, Adapter, PolicySpec, StatePart};
use fastumi_sdk::clock::Timestamp;
use fastumi_sdk::convert::{ConvertOptions, ConvertTarget, RelativeMode, convert_episode};
use fastumi_sdk::device::{GripperProfile, JointState, Stamped};
use fastumi_sdk::episode::{
    ChannelOrder, Episode, ImageStack, WriteOptions, read_episode, write_episode,
};
use fastumi_sdk::execution::{ActionChunk, Observation, Target};
use fastumi_sdk::geometry::{Pose, translation_distance};
use fastumi_sdk::kinematics::trajectory::TrajectoryOptions;
use fastumi_sdk::kinematics::{Kinematics, robots};
use fastumi_sdk::sim::{Scenario, ScenarioConfig, sim_rig_frames};

const RATE_HZ: f64 = 20.0;
const STEPS: usize = 30;
const MAX_W: f64 = 0.085;

struct Converted {
    tcp: Episode,
    joint: Episode,
    rel: Episode,
    window: Episode,
    whole: Episode,
    widths_m: Vec<f64>,
    kin: Kinematics,
}

fn converted() -> Converted {
    let dir = std::env::temp_dir().join(format!("fastumi-policy-roundtrip-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // A raw recording as the recorder writes it: the simulated scenario's tracker poses and
    // gripper widths.
    let s = Scenario::new(ScenarioConfig::default());
    let t: Vec<f64> = (0..STEPS).map(|k| 1.0 + k as f64 / RATE_HZ).collect();
    let poses: Vec<Pose> = t.iter().map(|&t| s.pose_at(t)).collect();
    let widths_m: Vec<f64> = t
        .iter()
        .map(|&t| s.gripper_width_at(t).min(MAX_W))
        .collect();
    let mut images = ImageStack::new(4, 2, ChannelOrder::Bgr);
    for _ in 0..STEPS {
        images.push(&[0u8; 24]).unwrap();
    }
    let mut ep = Episode::from_poses(images, &poses, t.iter().map(|x| x - 1.0).collect());
    ep.set_gripper(widths_m.clone(), vec![3; STEPS]).unwrap();
    let raw = dir.join("episode_0.hdf5");
    let write = WriteOptions {
        fsync: false,
        ..WriteOptions::default()
    };
    write_episode(&raw, &ep, &write).unwrap();
    let profile = GripperProfile::by_name("xarm-gripper").unwrap();
    let kin = fastumi_policy::session::tcp_kinematics(&robots::xarm6(), &profile).unwrap();
    let convert = |target, relative, sub: &str| {
        let opts = ConvertOptions {
            target,
            frames: sim_rig_frames(),
            kinematics: kin.clone(),
            gripper_max_width_m: MAX_W,
            trajectory: TrajectoryOptions::default(),
            write: write.clone(),
            relative,
            copy_images: true,
        };
        let r = convert_episode(&raw, &dir.join(sub), &opts).unwrap();
        read_episode(&r.output).unwrap()
    };
    let c = Converted {
        tcp: convert(ConvertTarget::Tcp, RelativeMode::Consecutive, "tcp"),
        joint: convert(ConvertTarget::Joint, RelativeMode::Consecutive, "joint"),
        rel: convert(ConvertTarget::RelTcp, RelativeMode::Consecutive, "rel"),
        window: convert(ConvertTarget::RelTcp, RelativeMode::Window(5), "window"),
        whole: convert(ConvertTarget::RelTcp, RelativeMode::Window(STEPS), "whole"),
        widths_m,
        kin,
    };
    let _ = std::fs::remove_dir_all(&dir);
    c
}

fn spec(layout: ActionLayout, parts: Vec<StatePart>) -> PolicySpec {
    PolicySpec {
        rate_hz: RATE_HZ,
        state: Some(StateSpec {
            key: "state".into(),
            parts,
        }),
        image: None,
        action: ActionSpec {
            key: "actions".into(),
            layout,
            max_steps: None,
        },
        prompt: None,
        gripper_max_width_m: None,
    }
}

/// The observation the rig would have made at step `i` of the episode.
fn observation(c: &Converted, i: usize) -> Observation {
    let at = Timestamp::from_secs_f64(10.0 + i as f64 / RATE_HZ);
    let q = c.joint.qpos.row(i).unwrap()[..6].to_vec();
    Observation {
        joints: Stamped::new(
            at,
            JointState {
                positions: q,
                velocities: None,
            },
        ),
        tcp: Stamped::new(at, c.tcp.qpos.poses().unwrap()[i]),
        gripper_width_m: Some(Stamped::new(at, c.widths_m[i])),
        frame: None,
    }
}

/// `rows` of the file's action table from `i` on, flattened, and their shape.
fn action_rows(ep: &Episode, i: usize, n: usize) -> (Vec<f64>, Vec<usize>) {
    let cols = ep.action.columns;
    let v: Vec<f64> = (i..i + n)
        .flat_map(|r| ep.action.row(r).unwrap().to_vec())
        .collect();
    (v, vec![n, cols])
}

fn close(a: &Pose, b: &Pose, tol: f64) -> bool {
    translation_distance(a, b) < tol && a.rotation.angle_to(&b.rotation) < tol
}

/// The absolute TCP each action asks for (relative ones composed on the reference).
fn absolute(chunk: &ActionChunk, k: usize) -> Pose {
    match &chunk.actions[k].target {
        Target::AbsoluteTcp(p) => *p,
        Target::RelativeTcp(r) => chunk.reference.expect("reference") * r,
        Target::Joints(_) => panic!("joints"),
    }
}

#[test]
fn a_converted_episode_fed_back_through_the_adapters_reproduces_its_own_states_and_actions() {
    let c = converted();
    let tcp = c.tcp.qpos.poses().unwrap();
    let h = 8;
    for i in [0usize, 7, 15] {
        let obs = observation(&c, i);
        let due = |k: usize| obs.time() + Duration::from_secs_f64(k as f64 / RATE_HZ);

        // tcp: state = the qpos row, actions = the poses and widths of the next steps.
        let mut a = Adapter::new(
            spec(ActionLayout::Tcp, vec![StatePart::Tcp, StatePart::Gripper]),
            6,
            MAX_W,
        )
        .unwrap();
        let state = a.inputs(&obs).unwrap().state.unwrap().1.to_f64();
        for (got, want) in state.iter().zip(c.tcp.qpos.row(i).unwrap()) {
            assert!(
                (got - want).abs() < 1e-6,
                "tcp state row {i}: {got} vs {want}"
            );
        }
        let (v, shape) = action_rows(&c.tcp, i, h);
        let chunk = a.chunk(&obs, &v, &shape).unwrap();
        for k in 0..h {
            assert_eq!(chunk.actions[k].at, due(k));
            assert!(
                close(&absolute(&chunk, k), &tcp[i + k], 1e-9),
                "tcp row {}",
                i + k
            );
            assert!((chunk.actions[k].gripper_width_m - c.widths_m[i + k]).abs() < 1e-9);
        }

        // joint: state = the qpos row, actions = the joints (whose FK is the TCP pose).
        let mut a = Adapter::new(
            spec(
                ActionLayout::Joint,
                vec![StatePart::Joints, StatePart::Gripper],
            ),
            6,
            MAX_W,
        )
        .unwrap();
        let state = a.inputs(&obs).unwrap().state.unwrap().1.to_f64();
        for (got, want) in state.iter().zip(c.joint.qpos.row(i).unwrap()) {
            assert!((got - want).abs() < 1e-6, "joint state row {i}");
        }
        let (v, shape) = action_rows(&c.joint, i, h);
        let chunk = a.chunk(&obs, &v, &shape).unwrap();
        for k in 0..h {
            let Target::Joints(q) = &chunk.actions[k].target else {
                panic!("not joints")
            };
            assert_eq!(q.as_slice(), &c.joint.action.row(i + k).unwrap()[..6]);
            assert!(
                close(&c.kin.fk(q).unwrap(), &tcp[i + k], 1e-4),
                "joint row {}",
                i + k
            );
        }

        // rel-tcp (consecutive steps): from the observed TCP, the steps lead to the next poses.
        let a = Adapter::new(spec(ActionLayout::RelTcp, vec![StatePart::Tcp]), 6, MAX_W).unwrap();
        let (v, shape) = action_rows(&c.rel, i, h);
        let chunk = a.chunk(&obs, &v, &shape).unwrap();
        for k in 0..h {
            assert_eq!(chunk.actions[k].at, due(k + 1));
            assert!(
                close(&absolute(&chunk, k), &tcp[i + k + 1], 1e-9),
                "rel row {}",
                i + k
            );
            // The last pose has no row of its own in the chunk: it keeps the last width.
            let w = c.widths_m[(i + k + 1).min(i + h - 1)];
            assert!((chunk.actions[k].gripper_width_m - w).abs() < 1e-9);
        }
    }

    // rel-tcp window: a chunk starting at a window's first row, relative to the observed TCP.
    for i in [0usize, 5, 20] {
        let obs = observation(&c, i);
        let a = Adapter::new(
            spec(ActionLayout::RelTcpWindow, vec![StatePart::Tcp]),
            6,
            MAX_W,
        )
        .unwrap();
        let (v, shape) = action_rows(&c.window, i, 5);
        let chunk = a.chunk(&obs, &v, &shape).unwrap();
        for k in 0..5 {
            assert!(
                close(&absolute(&chunk, k), &tcp[i + k], 1e-9),
                "window row {}",
                i + k
            );
        }
    }

    // The relative state: the TCP relative to the run's first observation is the
    // one-window file's row.
    let mut a = Adapter::new(
        spec(
            ActionLayout::Tcp,
            vec![StatePart::RelTcp, StatePart::Gripper],
        ),
        6,
        MAX_W,
    )
    .unwrap();
    for i in 0..STEPS {
        let state = a
            .inputs(&observation(&c, i))
            .unwrap()
            .state
            .unwrap()
            .1
            .to_f64();
        let want = c.whole.qpos.row(i).unwrap();
        for (j, (got, w)) in state.iter().zip(want).enumerate() {
            // The quaternion may come back with the other sign (the same rotation).
            let ok = (got - w).abs() < 1e-6 || ((3..7).contains(&j) && (got + w).abs() < 1e-6);
            assert!(ok, "rel-tcp state row {i} column {j}: {got} vs {w}");
        }
    }
}
