//! The client against a real openpi peer: a Python server built on PyPI `openpi-client`'s
//! own msgpack-numpy encoding (`peers/openpi_server.py`, its own venv in `.ci/run`,
//! `$FASTUMI_OPENPI_PYTHON`): numpy arrays decoded on the Python side, the predicted chunk
//! back, and openpi's error path (traceback text frame, close 1011).

use std::time::Duration;

use bytes::Bytes;
use fastumi_policy::msgpack_numpy::map_get;
use fastumi_policy::{
    Adapter, ClientOptions, OpenPiClient, OpenPiPolicy, PolicyError, PolicySpec, policy_error_of,
};
use fastumi_sdk::clock::Timestamp;
use fastumi_sdk::device::{Frame, JointState, PixelFormat, Stamped};
use fastumi_sdk::execution::{Observation, Policy, PolicyOutput, Target};
use fastumi_sdk::geometry::{pose_from_xyz_rpy, pose_to_array};

fn observation() -> Observation {
    let t = Timestamp::from_secs_f64(3.0);
    let data: Vec<u8> = (0..640 * 360 * 3).map(|i| (i % 253) as u8).collect();
    Observation {
        joints: Stamped::new(
            t,
            JointState {
                positions: vec![0.1; 6],
                velocities: None,
            },
        ),
        tcp: Stamped::new(
            t,
            pose_from_xyz_rpy([0.5, -0.01, 0.36], [std::f64::consts::PI, -0.2, 0.1]),
        ),
        gripper_width_m: Some(Stamped::new(t, 0.03)),
        frame: Some(Stamped::new(
            t,
            Frame {
                width: 640,
                height: 360,
                format: PixelFormat::Bgr8,
                sequence: 1,
                data: Bytes::from(data),
            },
        )),
    }
}

#[tokio::test]
async fn a_python_openpi_peer_decodes_our_arrays_and_its_chunk_comes_back_as_predicted() {
    let Some(python) = fastumi_policy::interop::python_from(
        "FASTUMI_OPENPI_PYTHON",
        &["openpi_client", "websockets"],
    ) else {
        return;
    };
    let server = fastumi_policy::interop::openpi_server(
        &python,
        &["--mode", "chunk", "--horizon", "6", "--step", "0.01"],
    );
    let url = format!("ws://127.0.0.1:{}", server.port);
    let client = OpenPiClient::connect(&url, ClientOptions::default())
        .await
        .unwrap();
    assert_eq!(
        map_get(client.metadata(), "server").and_then(|v| v.as_str()),
        Some("fastumi-interop")
    );
    let adapter = Adapter::new(PolicySpec::openpi_default(), 6, 0.085).unwrap();
    let mut policy = OpenPiPolicy::new(client, adapter);
    let obs = observation();
    for _ in 0..3 {
        let PolicyOutput::Chunk(chunk) = policy.infer(&obs).await.unwrap() else {
            panic!("finished")
        };
        assert_eq!(chunk.actions.len(), 6);
        let here = pose_to_array(&obs.tcp.value);
        for (k, a) in chunk.actions.iter().enumerate() {
            assert_eq!(a.at, obs.time() + Duration::from_millis(100 * k as u64));
            let Target::AbsoluteTcp(p) = &a.target else {
                panic!("{a:?}")
            };
            let got = pose_to_array(p);
            // float32 on the wire both ways.
            assert!(
                (got[0] - here[0] - 0.01 * k as f64).abs() < 1e-6,
                "{got:?} vs {here:?}"
            );
            assert!((got[1] - here[1]).abs() < 1e-6 && (got[2] - here[2]).abs() < 1e-6);
            assert!(
                got[3..7]
                    .iter()
                    .zip(&here[3..7])
                    .all(|(a, b)| (a - b).abs() < 1e-6 || (a + b).abs() < 1e-6)
            );
            assert!((a.gripper_width_m - 0.03).abs() < 1e-6);
        }
    }
    assert_eq!(policy.stats().inferences(), 3);
}

#[tokio::test]
async fn the_python_peers_traceback_becomes_a_server_error_and_the_link_is_closed() {
    let Some(python) = fastumi_policy::interop::python_from(
        "FASTUMI_OPENPI_PYTHON",
        &["openpi_client", "websockets"],
    ) else {
        return;
    };
    let server = fastumi_policy::interop::openpi_server(&python, &["--mode", "error"]);
    let url = format!("ws://127.0.0.1:{}", server.port);
    let client = OpenPiClient::connect(&url, ClientOptions::default())
        .await
        .unwrap();
    let mut policy = OpenPiPolicy::new(
        client,
        Adapter::new(PolicySpec::openpi_default(), 6, 0.085).unwrap(),
    );
    let e = policy.infer(&observation()).await.unwrap_err();
    match policy_error_of(&e) {
        Some(PolicyError::Server { message, .. }) => {
            assert!(message.contains("Traceback"), "{message}");
            assert!(
                message.contains("ValueError: the test server refuses"),
                "{message}"
            );
        }
        other => panic!("{other:?}: {e}"),
    }
    let again = policy.infer(&observation()).await.unwrap_err();
    assert_eq!(again.kind(), fastumi_sdk::ErrorKind::Connection, "{again}");
}
