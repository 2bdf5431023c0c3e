//! The targets: one function that feeds bytes to a decoder, one that returns real samples,
//! and a line in [`TARGETS`]. Decoders added by new backends go here the same way.

use std::path::PathBuf;

use fastumi_sdk::episode::{
    ChannelOrder, Column, Episode, EpisodeReader, ImageStack, WriteOptions, write_episode,
};
use fastumi_sdk::geometry::pose_from_xyz_rpy;

use crate::Target;
use crate::backends::*;

/// Every target.
pub const TARGETS: &[Target] = &[
    Target {
        name: "hdf5_episode",
        run: hdf5_episode,
        seeds: hdf5_seeds,
    },
    Target {
        name: "rig_toml",
        run: rig_toml,
        seeds: rig_seeds,
    },
    Target {
        name: "profile_toml",
        run: profile_toml,
        seeds: profile_seeds,
    },
    Target {
        name: "xarm_frame",
        run: xarm_frame,
        seeds: xarm_frame_seeds,
    },
    Target {
        name: "xarm_report",
        run: xarm_report,
        seeds: xarm_report_seeds,
    },
    Target {
        name: "rtde",
        run: rtde,
        seeds: rtde_seeds,
    },
    Target {
        name: "modbus_rtu",
        run: modbus_rtu,
        seeds: modbus_rtu_seeds,
    },
    Target {
        name: "urcap",
        run: urcap,
        seeds: urcap_seeds,
    },
    Target {
        name: "mini_odom",
        run: mini_odom,
        seeds: mini_odom_seeds,
    },
    Target {
        name: "mini_stream",
        run: mini_stream,
        seeds: mini_stream_seeds,
    },
    Target {
        name: "mini_heartbeat",
        run: mini_heartbeat,
        seeds: mini_heartbeat_seeds,
    },
    Target {
        name: "mini_http",
        run: mini_http,
        seeds: mini_http_seeds,
    },
    Target {
        name: "gopro_http",
        run: gopro_http,
        seeds: gopro_http_seeds,
    },
    Target {
        name: "v4l2_stream",
        run: v4l2_stream,
        seeds: v4l2_stream_seeds,
    },
    Target {
        name: "v4l2_mjpeg",
        run: v4l2_mjpeg,
        seeds: v4l2_mjpeg_seeds,
    },
    Target {
        name: "v4l2_yuyv",
        run: v4l2_yuyv,
        seeds: v4l2_yuyv_seeds,
    },
    Target {
        name: "realsense_pose",
        run: realsense_pose,
        seeds: realsense_pose_seeds,
    },
    Target {
        name: "openpi_reply",
        run: openpi_reply,
        seeds: openpi_reply_seeds,
    },
    Target {
        name: "device_toml",
        run: device_toml,
        seeds: device_seeds,
    },
    Target {
        name: "policy_toml",
        run: policy_toml,
        seeds: policy_seeds,
    },
];

/// The target called `name`.
pub fn by_name(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

fn text(data: &[u8]) -> String {
    String::from_utf8_lossy(data).into_owned()
}

// --- HDF5 episode files -------------------------------------------------------------

pub(crate) fn scratch_file() -> PathBuf {
    // One file per thread, in memory where the system has a tmpfs for it.
    let base = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    base.join(format!(
        "fastumi-fuzz-{}-{:?}.hdf5",
        std::process::id(),
        std::thread::current().id()
    ))
}

/// The reader as `fastumi check`, `inspect`, `convert` and `replay` use it.
fn hdf5_episode(data: &[u8]) {
    let path = scratch_file();
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(r) = EpisodeReader::open(&path) {
        let _ = r.layout();
        let _ = r.read_without_images();
        if !r.is_empty() {
            let _ = r.frame(0);
            let _ = r.frame(r.len() - 1);
        }
        let _ = r.read_all();
    }
    let _ = std::fs::remove_file(&path);
}

fn hdf5_seeds() -> Vec<Vec<u8>> {
    let path = scratch_file().with_extension("seed.hdf5");
    let mut out = Vec::new();
    for (n, gripper, extra) in [(3usize, true, true), (1, false, false)] {
        let mut images = ImageStack::new(8, 6, ChannelOrder::Bgr);
        for i in 0..n {
            let frame: Vec<u8> = (0..8 * 6 * 3).map(|k| (k * 7 + i * 31) as u8).collect();
            if images.push(&frame).is_err() {
                return out;
            }
        }
        let poses: Vec<_> = (0..n)
            .map(|i| pose_from_xyz_rpy([0.01 * i as f64, 0.0, 0.2], [0.0, 0.1, 0.0]))
            .collect();
        let mut ep = Episode::from_poses(images, &poses, (0..n).map(|i| i as f64 * 0.05).collect());
        ep.meta.index = Some(n as u64);
        if gripper {
            let _ = ep.set_gripper(vec![0.04; n], vec![3; n]);
        }
        if extra {
            ep.extra.insert(
                "force_n".into(),
                Column::F64 {
                    shape: vec![n, 3],
                    data: vec![0.5; 3 * n],
                },
            );
        }
        let opts = WriteOptions {
            fsync: false,
            ..Default::default()
        };
        if write_episode(&path, &ep, &opts).is_ok()
            && let Ok(bytes) = std::fs::read(&path)
        {
            out.push(bytes);
        }
    }
    let _ = std::fs::remove_file(&path);
    out
}

// --- rig and gripper-profile TOML ---------------------------------------------------

/// A rig file as `fastumi record --rig` reads it, and the simulated devices' settings in it.
fn rig_toml(data: &[u8]) {
    if let Ok(rig) = fastumi_sdk::RigConfig::from_toml_str(&text(data), "fuzz") {
        let _ = fastumi_sdk::sim::SimRigConfig::from_rig(&rig);
        if let Some(arm) = &rig.arm {
            let _ = fastumi_xarm::XArmConfig::from_toml(&toml_of(&arm.settings));
            let _ = fastumi_ur::UrConfig::from_toml_str(&toml_of(&arm.settings), "fuzz");
        }
    }
    let _ = fastumi_xarm::XArmConfig::from_toml(&text(data));
    let _ = fastumi_ur::UrConfig::from_toml_str(&text(data), "fuzz");
}

fn toml_of(t: &impl std::fmt::Display) -> String {
    t.to_string()
}

fn rig_seeds() -> Vec<Vec<u8>> {
    [
        include_str!("../../../examples/rigs/sim.toml"),
        include_str!("../../../examples/rigs/sim-dim-light.toml"),
        include_str!("../../../examples/rigs/ur5e-robotiq.toml"),
        include_str!("../../../examples/rigs/xarm6-xarm-gripper.toml"),
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect()
}

fn profile_toml(data: &[u8]) {
    let _ = fastumi_sdk::device::GripperProfileFile::from_toml_str(&text(data), "fuzz");
}

fn profile_seeds() -> Vec<Vec<u8>> {
    [
        include_str!("../../../grippers/profiles/handheld-parallel.toml"),
        include_str!("../../../grippers/profiles/xarm-gripper.toml"),
        include_str!("../../../grippers/profiles/robotiq-2f85.toml"),
        include_str!("../../../grippers/profiles/robotiq-2f140.toml"),
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect()
}

// --- xArm ---------------------------------------------------------------------------

/// The command socket's framing (Modbus-TCP-like header) as the client reads a stream, and
/// the version reply.
fn xarm_frame(data: &[u8]) {
    use fastumi_xarm::protocol::{parse_version, take_frame};
    let mut buf = data.to_vec();
    for _ in 0..64 {
        match take_frame(&mut buf, "fuzz") {
            Ok(Some(f)) => {
                let _ = parse_version(f.reply_data(), "fuzz");
            }
            _ => break,
        }
    }
    let _ = parse_version(data, "fuzz");
}

fn xarm_frame_seeds() -> Vec<Vec<u8>> {
    use fastumi_xarm::protocol::Frame;
    let mut out = Vec::new();
    for (code, body) in [
        (1u8, b"\x00xArm6 UF-XF6 v2.3.0\x00".to_vec()),
        (13, vec![0u8; 29]),
        (41, vec![0, 1, 2, 3]),
    ] {
        if let Ok(b) = (Frame {
            tid: 7,
            protocol: 2,
            code,
            body,
        })
        .encode()
        {
            out.push(b);
        }
    }
    let two: Vec<u8> = out.iter().take(2).flatten().copied().collect();
    out.push(two);
    out
}

/// The report sockets' packets (real, normal, rich).
fn xarm_report(data: &[u8]) {
    let _ = fastumi_xarm::protocol::Report::decode(data, "fuzz");
}

fn xarm_report_seeds() -> Vec<Vec<u8>> {
    use fastumi_xarm::protocol::{Report, ReportKind};
    let r = Report {
        state: 2,
        mode: 1,
        cmdnum: 3,
        joints_rad: [0.1, -0.2, 0.3, 0.0, 0.5, 0.0, 0.0],
        ..Default::default()
    };
    [ReportKind::Real, ReportKind::Normal, ReportKind::Rich]
        .into_iter()
        .map(|k| r.encode(k))
        .collect()
}

// --- UR RTDE ------------------------------------------------------------------------

fn rtde(data: &[u8]) {
    use fastumi_ur::protocol::{
        RtdeType, SetupReply, TextMessage, decode_data, decode_packet, decode_setup_outputs,
        split_list, split_packet,
    };
    let mut at = 0;
    for _ in 0..64 {
        match split_packet(data.get(at..).unwrap_or_default()) {
            Ok(Some((p, n))) if n > 0 => {
                let _ = TextMessage::decode(&p.payload);
                let _ = SetupReply::decode(&p.payload);
                at += n;
            }
            _ => break,
        }
    }
    let _ = decode_packet(data);
    let _ = decode_setup_outputs(data);
    let _ = split_list(&text(data));
    // The data message against a recipe chosen by the input's first byte.
    let all = [
        RtdeType::Bool,
        RtdeType::Uint8,
        RtdeType::Uint32,
        RtdeType::Uint64,
        RtdeType::Int32,
        RtdeType::Double,
        RtdeType::Vector3d,
        RtdeType::Vector6d,
        RtdeType::Vector6Int32,
        RtdeType::Vector6Uint32,
    ];
    let pick = data.first().copied().unwrap_or(0) as usize;
    let types: Vec<RtdeType> = (0..1 + pick % 5)
        .map(|k| all[(pick + 3 * k) % all.len()])
        .collect();
    let _ = decode_data(data.get(1..).unwrap_or_default(), &types);
}

fn rtde_seeds() -> Vec<Vec<u8>> {
    use fastumi_ur::protocol::{
        Packet, SetupReply, TextMessage, Value, encode_data, encode_setup_outputs, kind,
    };
    let mut out = Vec::new();
    let payloads = [
        (
            kind::TEXT_MESSAGE,
            TextMessage {
                message: "protective stop".into(),
                source: "controller".into(),
                level: 3,
            }
            .encode(),
        ),
        (
            kind::SETUP_OUTPUTS,
            SetupReply {
                recipe_id: 1,
                types: vec!["VECTOR6D".into(), "DOUBLE".into()],
            }
            .encode(),
        ),
        (
            kind::SETUP_OUTPUTS,
            encode_setup_outputs(500.0, &["actual_q", "timestamp"]),
        ),
        (
            b'U',
            encode_data(
                1,
                &[
                    Value::Vector6d([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]),
                    Value::Double(1.5),
                ],
            ),
        ),
    ];
    for (k, payload) in payloads {
        if let Ok(b) = Packet::new(k, payload.clone()).to_bytes() {
            out.push(b);
        }
        // Also the bare payload, with a recipe-choosing first byte, for decode_data.
        let mut p = vec![7u8];
        p.extend_from_slice(&payload);
        out.push(p);
    }
    out
}

// --- Modbus RTU replies (Robotiq over an RTU tunnel, the xArm Gripper's registers) ----

fn modbus_rtu(data: &[u8]) {
    use fastumi_robotiq::registers::{check_reply, registers_of};
    let (slave, function) = (9u8, data.first().copied().unwrap_or(4));
    if let Ok(d) = check_reply(slave, function, data.get(1..).unwrap_or_default()) {
        let _ = registers_of(d);
    }
    let _ = registers_of(data);
    let count = u16::from(data.last().copied().unwrap_or(2) % 8);
    let _ = fastumi_gripper_xarm::registers::parse_read_reply(data, count);
    let _ = fastumi_gripper_xarm::registers::parse_write_reply(data, 0x0700, count);
}

fn modbus_rtu_seeds() -> Vec<Vec<u8>> {
    vec![
        // Robotiq: function 4, read of 3 input registers.
        vec![4, 9, 4, 6, 0xb9, 0x00, 0x00, 0xff, 0x00, 0x00],
        // Robotiq: an exception reply.
        vec![16, 9, 0x90, 0x02],
        // xArm Gripper: function 3, two registers.
        vec![8, 3, 4, 0x00, 0x01, 0x02, 0x03, 2],
        // xArm Gripper: function 16 echo.
        vec![8, 0x10, 0x07, 0x00, 0x00, 0x02, 2],
    ]
}

// --- the Robotiq URCap's ASCII socket ------------------------------------------------

fn urcap(data: &[u8]) {
    use fastumi_robotiq::urcap::{get_reply_end, parse_get_reply};
    for name in ["POS", "STA", "OBJ"] {
        if let Some(end) = get_reply_end(data, name) {
            let reply = text(data.get(..end).unwrap_or_default());
            let _ = parse_get_reply(&reply, name);
        }
    }
    let _ = parse_get_reply(&text(data), "POS");
}

fn urcap_seeds() -> Vec<Vec<u8>> {
    vec![
        b"POS 128\n".to_vec(),
        b"STA 3".to_vec(),
        b"\n\nOBJ -1\n".to_vec(),
        b"ack".to_vec(),
    ]
}
