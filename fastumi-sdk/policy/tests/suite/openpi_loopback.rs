//! The openpi client against the crate's loopback server: the protocol, its error paths,
//! and the faults a remote policy can cause in the execution loop (each stops the arm).

use std::time::Duration;

use fastumi_policy::msgpack_numpy::{NdArray, map_get};
use fastumi_policy::server::{ServerReply, serve_openpi};
use fastumi_policy::session::{RunBounds, loop_kinematics, tcp_kinematics};
use fastumi_policy::{
    Adapter, ClientOptions, OpenPiClient, OpenPiPolicy, PolicyError, PolicySpec, policy_error_of,
    run_policy,
};
use fastumi_sdk::clock::Timestamp;
use fastumi_sdk::device::{GripperProfile, JointState, Stamped};
use fastumi_sdk::execution::{ExecutionConfig, Observation, Policy, PolicyOutput, Target};
use fastumi_sdk::geometry::{pose_from_xyz_rpy, pose_to_array};
use fastumi_sdk::kinematics::robots;
use fastumi_sdk::sim::{SimArm, SimArmConfig, SimCamera, SimGripper};
use fastumi_sdk::{SimClock, sim_runtime};
use rmpv::Value;

fn spec() -> PolicySpec {
    let mut s = PolicySpec::openpi_default();
    s.image = None;
    s.rate_hz = 10.0;
    s
}

fn observation() -> Observation {
    let t = Timestamp::from_secs_f64(2.0);
    let tcp = pose_from_xyz_rpy([0.45, 0.0, 0.3], [std::f64::consts::PI, 0.0, 0.0]);
    Observation {
        joints: Stamped::new(
            t,
            JointState {
                positions: vec![0.0; 6],
                velocities: None,
            },
        ),
        tcp: Stamped::new(t, tcp),
        gripper_width_m: Some(Stamped::new(t, 0.042)),
        frame: None,
    }
}

/// A chunk the test can predict: `h` rows of the observed state, x moved 1 cm per row.
fn chunk_from_state(obs: &Value, h: usize) -> ServerReply {
    let state = match map_get(obs, "observation/state").map(NdArray::from_value) {
        Some(Ok(Some(a))) => a.to_f64(),
        _ => return ServerReply::Error("Traceback: no observation/state".into()),
    };
    let mut rows = Vec::new();
    for k in 0..h {
        for (c, v) in state.iter().enumerate() {
            rows.push((*v + if c == 0 { 0.01 * k as f64 } else { 0.0 }) as f32);
        }
    }
    ServerReply::Value(Value::Map(vec![(
        Value::from("actions"),
        NdArray::from_f32(vec![h, state.len()], &rows).to_value(),
    )]))
}

#[tokio::test]
async fn metadata_comes_first_observations_go_out_as_numpy_and_actions_come_back_as_a_chunk() {
    let server = serve_openpi(
        Value::Map(vec![(Value::from("policy"), Value::from("test"))]),
        |obs| chunk_from_state(obs, 5),
    )
    .await
    .unwrap();
    let client = OpenPiClient::connect(
        &server.url(),
        ClientOptions {
            api_key: Some("secret".into()),
            ..Default::default()
        },
    )
    .await
    .unwrap();
    assert_eq!(
        map_get(client.metadata(), "policy").and_then(|v| v.as_str()),
        Some("test")
    );
    assert!(
        server
            .last_headers()
            .iter()
            .any(|(k, v)| k == "authorization" && v == "Api-Key secret"),
        "{:?}",
        server.last_headers()
    );
    let adapter = Adapter::new(spec(), 6, 0.085).unwrap();
    let mut policy = OpenPiPolicy::new(client, adapter);
    let obs = observation();
    let PolicyOutput::Chunk(chunk) = policy.infer(&obs).await.unwrap() else {
        panic!("finished")
    };
    assert_eq!(chunk.actions.len(), 5);
    let here = pose_to_array(&obs.tcp.value);
    for (k, a) in chunk.actions.iter().enumerate() {
        assert_eq!(a.at, obs.time() + Duration::from_millis(100 * k as u64));
        let Target::AbsoluteTcp(p) = &a.target else {
            panic!("{a:?}")
        };
        let got = pose_to_array(p);
        assert!((got[0] - here[0] - 0.01 * k as f64).abs() < 1e-6, "{got:?}");
        assert!((got[2] - here[2]).abs() < 1e-6);
        // The gripper column went out normalized and came back in metres.
        assert!((a.gripper_width_m - 0.042).abs() < 1e-6);
    }
    assert_eq!(policy.stats().inferences(), 1);
}

#[tokio::test]
async fn the_servers_traceback_and_a_dropped_link_are_errors_that_say_so() {
    let server = serve_openpi(Value::Map(vec![]), |_| {
        ServerReply::Error("Traceback (most recent call last):\n  ValueError: bad image".into())
    })
    .await
    .unwrap();
    let client = OpenPiClient::connect(&server.url(), ClientOptions::default())
        .await
        .unwrap();
    let mut policy = OpenPiPolicy::new(client, Adapter::new(spec(), 6, 0.085).unwrap());
    let e = policy.infer(&observation()).await.unwrap_err();
    assert!(
        matches!(policy_error_of(&e), Some(PolicyError::Server { message, .. }) if message.contains("ValueError: bad image")),
        "{e}"
    );
    // No silent reconnect: the next call says the link is gone.
    let e = policy.infer(&observation()).await.unwrap_err();
    assert!(e.to_string().contains("not connected"), "{e}");
    // Until the user asks.
    policy.client_mut().reconnect().await.unwrap();
    assert!(policy.client_mut().is_connected());

    let dropping = serve_openpi(Value::Map(vec![]), |_| ServerReply::Drop)
        .await
        .unwrap();
    let client = OpenPiClient::connect(&dropping.url(), ClientOptions::default())
        .await
        .unwrap();
    let mut policy = OpenPiPolicy::new(client, Adapter::new(spec(), 6, 0.085).unwrap());
    let e = policy.infer(&observation()).await.unwrap_err();
    assert_eq!(e.kind(), fastumi_sdk::ErrorKind::Connection, "{e}");
    assert!(
        e.to_string().contains("dropped") || e.to_string().contains("closed"),
        "{e}"
    );

    let e = OpenPiClient::connect("ws://127.0.0.1:1", ClientOptions::default())
        .await
        .unwrap_err();
    assert_eq!(e.kind(), fastumi_sdk::ErrorKind::Connection, "{e}");
}

/// Runs a server-backed policy on the simulated xArm 6 (simulated clock) until the loop
/// stops; the report and every command the arm received.
fn run_against(
    handler: impl FnMut(&Value) -> ServerReply + Send + 'static,
) -> (fastumi_policy::RunReport, Vec<(Timestamp, Vec<f64>)>, usize) {
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let server = serve_openpi(Value::Map(vec![]), handler).await.unwrap();
        let clock = SimClock::auto();
        let model = robots::xarm6();
        let profile = GripperProfile::by_name("xarm-gripper").unwrap();
        let q0 = fastumi_policy::session::default_start_joints(&model, &profile).unwrap();
        let mut arm = SimArm::new(
            model.clone(),
            SimArmConfig {
                initial_joints: Some(q0),
                control_period_s: robots::control_period_s("xarm6"),
                ..Default::default()
            },
            clock.clone(),
        )
        .unwrap();
        let probe = arm.probe();
        let mut gripper = SimGripper::new(profile.clone(), clock.clone()).unwrap();
        let client = OpenPiClient::connect(&server.url(), ClientOptions::default())
            .await
            .unwrap();
        let policy = OpenPiPolicy::new(client, Adapter::new(spec(), 6, 0.085).unwrap());
        let stats = policy.stats();
        let kin = loop_kinematics(tcp_kinematics(&model, &profile).unwrap());
        let (report, _) = run_policy(
            &mut arm,
            &mut gripper,
            None::<SimCamera<SimClock>>,
            policy,
            &stats,
            "loopback",
            &clock,
            kin,
            ExecutionConfig::default(),
            RunBounds::for_duration(Duration::from_secs(20)),
        )
        .await
        .unwrap();
        (report, probe.commands(), probe.stops())
    })
}

#[test]
fn a_server_that_stalls_past_the_chunks_end_leaves_the_arm_holding_then_stops_it_by_name() {
    let mut n = 0;
    let (report, commands, stops) = run_against(move |obs| {
        n += 1;
        if n == 1 {
            chunk_from_state(obs, 5)
        } else {
            ServerReply::Stall
        }
    });
    let fault = report.execution.fault.clone().unwrap_or_default();
    assert!(fault.contains("policy stalled"), "{fault}");
    assert_eq!(report.inferences, 1);
    assert!(stops >= 1, "the arm was stopped");
    // The chunk spans 0.4 s; the stall timeout is 2 s. Over the last second before the
    // fault the arm held still: every command equal to the one before it.
    let (t_end, _) = commands.last().cloned().unwrap();
    let held: Vec<&Vec<f64>> = commands
        .iter()
        .filter(|(t, _)| t.secs_since(t_end) > -1.0)
        .map(|(_, q)| q)
        .collect();
    assert!(held.len() > 100, "{} commands", held.len());
    for w in held.windows(2) {
        for (a, b) in w[0].iter().zip(w[1]) {
            assert!((a - b).abs() < 1e-9, "moving while stalled: {a} vs {b}");
        }
    }
}

#[test]
fn nan_or_wrong_shaped_actions_are_refused_and_the_arm_stopped() {
    for bad in ["nan", "shape"] {
        let (report, commands, stops) = run_against(move |_| {
            let (shape, values) = match bad {
                "nan" => (vec![3, 8], {
                    let mut v = vec![0.0f32; 24];
                    v[6] = 1.0;
                    v[9] = f32::NAN;
                    v
                }),
                _ => (vec![3, 7], vec![0.0f32; 21]),
            };
            ServerReply::Value(Value::Map(vec![(
                Value::from("actions"),
                NdArray::from_f32(shape, &values).to_value(),
            )]))
        });
        let fault = report.execution.fault.clone().unwrap_or_default();
        assert!(fault.contains("policy failed"), "{bad}: {fault}");
        let want = if bad == "nan" {
            "column 1 is NaN"
        } else {
            "shape [3, 7]"
        };
        assert!(fault.contains(want), "{bad}: {fault}");
        assert!(stops >= 1, "{bad}: the arm was stopped");
        // Nothing was executed: no chunk came through, the arm never left its start.
        assert_eq!(report.inferences, 0, "{bad}");
        let first = &commands[0].1;
        assert!(
            commands
                .iter()
                .all(|(_, q)| q.iter().zip(first).all(|(a, b)| (a - b).abs() < 1e-9)),
            "{bad}: the arm moved"
        );
    }
}
