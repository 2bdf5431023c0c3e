//! Targets for the decoders of outside bytes that the later backends added: the Baton Mini's
//! sockets, the GoPro's HTTP API, V4L2 recordings and frames, the RealSense pose bytes and
//! the openpi server's msgpack replies. Seeds come from each crate's own encoders.

use std::time::Duration;

// --- Baton Mini -----------------------------------------------------------------------

fn odom_sample(k: f32) -> fastumi_baton_mini::protocol::odom::FastOdom {
    fastumi_baton_mini::protocol::odom::FastOdom {
        position: [0.1 * k, -0.2, 0.3],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        linear_velocity: [0.01, 0.0, -0.01],
        angular_velocity: [0.0, 0.2 * k, 0.0],
        t_s: 12.5 + f64::from(k),
    }
}

/// Feeds `data` in two pieces (split where its first byte says), so a frame cut across
/// reads is exercised as the socket delivers it.
fn split(data: &[u8]) -> (&[u8], &[u8]) {
    let at = usize::from(data.first().copied().unwrap_or(0)) % (data.len() + 1);
    data.split_at(at)
}

/// The fast-odometry stream (65-byte frames, resynchronising on garbage) and one frame.
pub fn mini_odom(data: &[u8]) {
    use fastumi_baton_mini::protocol::odom::{FastOdom, OdomDecoder};
    let mut d = OdomDecoder::new();
    let (a, b) = split(data);
    d.push(a);
    while d.next_frame().is_some() {}
    d.push(b);
    while d.next_frame().is_some() {}
    let _ = (d.stats(), d.pending());
    let _ = FastOdom::decode(data);
    let _ = FastOdom::decode(data.get(..65).unwrap_or(data));
}

/// Real frames: one, two back to back, one behind line noise, one cut short.
pub fn mini_odom_seeds() -> Vec<Vec<u8>> {
    let one = odom_sample(1.0).encode().to_vec();
    let two: Vec<u8> = one
        .iter()
        .chain(&odom_sample(2.0).encode())
        .copied()
        .collect();
    let mut noisy = vec![0x66, 0x10, 0x00, 0x55];
    noisy.extend_from_slice(&one);
    vec![one.clone(), two, noisy, one[..40].to_vec()]
}

/// The stream channel's frames (32-byte header, payload by length) and their payloads.
pub fn mini_stream(data: &[u8]) {
    use fastumi_baton_mini::protocol::stream::{PoseTwist, StreamDecoder, status_byte};
    let mut d = StreamDecoder::new();
    let (a, b) = split(data);
    for part in [a, b] {
        d.push(part);
        while let Some(f) = d.next_frame() {
            let _ = PoseTwist::decode_all(&f.payload);
            let _ = status_byte(&f.payload);
        }
    }
    let _ = d.stats();
    let _ = PoseTwist::decode_all(data);
}

/// A pose+twist frame (type 26), a system-state frame (type 8), both together.
pub fn mini_stream_seeds() -> Vec<Vec<u8>> {
    use fastumi_baton_mini::protocol::stream::{PoseTwist, encode_frame};
    let rec = |k: f32| {
        PoseTwist {
            position: [k, 0.5, -0.25],
            orientation_xyzw: [0.0, 0.0, 0.6, 0.8],
            linear_velocity: [0.0, 0.1, 0.0],
            angular_velocity: [0.0, 0.0, 0.3],
        }
        .encode()
    };
    let mut payload = rec(0.1).to_vec();
    payload.extend_from_slice(&rec(0.2));
    let pose = encode_frame(26, 100.25, 7, &payload);
    let state = encode_frame(8, 100.5, 8, &[2]);
    let both: Vec<u8> = pose.iter().chain(&state).copied().collect();
    vec![pose, state, both]
}

/// The heartbeat socket's ZCKJ framing, and the JSON bodies as the client reads them.
pub fn mini_heartbeat(data: &[u8]) {
    use fastumi_baton_mini::protocol::heartbeat::{HeartbeatDecoder, is_heartbeat};
    let mut d = HeartbeatDecoder::new();
    let (a, b) = split(data);
    for part in [a, b] {
        d.push(part);
        while let Some(body) = d.next_body() {
            let _ = is_heartbeat(&body);
            if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&body) {
                let _ = fastumi_baton_mini::MiniVersion::from_json(&v);
            }
        }
    }
}

/// Heartbeats and a version body, framed by the crate's encoder.
pub fn mini_heartbeat_seeds() -> Vec<Vec<u8>> {
    use fastumi_baton_mini::protocol::heartbeat::encode;
    let mut out = Vec::new();
    for json in [
        r#"{"heartbeat":1}"#,
        r#"{"viobot_version":"1.4.2","SN_code":20231107,"ros_version":null}"#,
    ] {
        if let Ok(b) = encode(json) {
            out.push(b);
        }
    }
    let two: Vec<u8> = out.iter().flatten().copied().collect();
    out.push(two);
    out
}

/// The control port's HTTP/1.0 replies (and the simulator's request parser).
pub fn mini_http(data: &[u8]) {
    use fastumi_baton_mini::protocol::http::{parse_request, parse_response};
    if let Ok(r) = parse_response(data)
        && let Ok(v) = serde_json::from_slice::<serde_json::Value>(&r.body)
    {
        let _ = fastumi_baton_mini::MiniVersion::from_json(&v);
    }
    let _ = parse_request(data);
}

/// Replies built by the crate's own reply writer, and requests by its request writer.
pub fn mini_http_seeds() -> Vec<Vec<u8>> {
    use fastumi_baton_mini::protocol::http::{Method, json_response, request};
    vec![
        json_response(200, r#"{"viobot_version":"1.4.2","hardware_version":"B2"}"#),
        json_response(404, r#"{"error":"no such path"}"#),
        b"HTTP/1.0 200 OK\r\n\r\n{\"ok\":true}".to_vec(),
        request(Method::Put, "/Algorithm/reset/4", Some("{}")),
    ]
}

// --- GoPro ----------------------------------------------------------------------------

/// The HTTP reply parser, then the body as `/gopro/camera/state`, a 403 to a setting
/// change, and a webcam request line (the simulator's side).
pub fn gopro_http(data: &[u8]) {
    use fastumi_gopro::http::{parse_get, parse_response, split_query};
    if let Ok(r) = parse_response(data) {
        gopro_json(&r.body);
    }
    gopro_json(data);
    if let Ok(Some(uri)) = parse_get(data) {
        let _ = split_query(&uri);
    }
}

fn gopro_json(body: &[u8]) {
    if let Ok(v) = serde_json::from_slice::<serde_json::Value>(body) {
        let _ = fastumi_gopro::CameraState::from_json(&v);
    }
    let setting = u32::from(body.last().copied().unwrap_or(2));
    let _ = fastumi_gopro::supported_options(setting, body);
}

/// State and 403 replies as the camera sends them (shapes from the Open GoPro spec), made
/// by the crate's reply writer, and a request from its request writer.
pub fn gopro_http_seeds() -> Vec<Vec<u8>> {
    use fastumi_gopro::http::{get_request, json_reply};
    vec![
        json_reply(
            200,
            r#"{"status":{"8":0,"10":0,"116":1},"settings":{"2":1,"3":5,"121":4,"135":0}}"#,
        ),
        json_reply(
            403,
            r#"{"error":3,"option_id":9,"setting_id":2,"supported_options":[{"display_name":"1080","id":9},{"display_name":"4K","id":1}]}"#,
        ),
        json_reply(200, r#"{"status":0,"error":0}"#),
        get_request(
            "172.2.3.51:8080",
            "/gopro/camera/setting?setting=2&option=9",
        ),
    ]
}

// --- V4L2 -----------------------------------------------------------------------------

fn scratch(ext: &str) -> std::path::PathBuf {
    crate::targets::scratch_file().with_extension(ext)
}

/// A recorded stream as `ReplaySource` reads it: header, then every record, then again
/// after a rewind; each frame through the converter its header names.
pub fn v4l2_stream(data: &[u8]) {
    use fastumi_v4l2::StreamReader;
    use fastumi_v4l2::convert::Converter;
    let path = scratch("v4l2");
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(mut r) = StreamReader::open(&path) {
        let h = r.header();
        // Only sizes the converter would be given by a real file of this length.
        let small = u64::from(h.width) * u64::from(h.height) <= 1 << 16;
        let conv = small.then(|| Converter::new(h.format, h.width, h.height, h.yuv));
        for _ in 0..2 {
            for _ in 0..64 {
                match r.next_record() {
                    Ok(Some(fastumi_v4l2::Record::Frame(f))) => {
                        if let Some(c) = &conv {
                            let _ = c.to_bgr(&f.data);
                        }
                    }
                    Ok(Some(_)) => {}
                    _ => break,
                }
            }
            if r.rewind().is_err() {
                break;
            }
        }
    }
    let _ = std::fs::remove_file(&path);
}

/// Streams written by the crate's own writer: YUYV with a stall and a disconnect, and
/// MJPEG without Huffman tables as UVC cards send it.
pub fn v4l2_stream_seeds() -> Vec<Vec<u8>> {
    use fastumi_v4l2::convert::{bgr_to_mjpeg, bgr_to_yuyv};
    use fastumi_v4l2::{CaptureFormat, Dequeued, Record, StreamHeader, StreamWriter, YuvMatrix};
    let (w, h) = (8u32, 4u32);
    let bgr: Vec<u8> = (0..w * h * 3).map(|k| (k * 13) as u8).collect();
    let mut out = Vec::new();
    let frames = [
        (CaptureFormat::Yuyv, bgr_to_yuyv(&bgr, YuvMatrix::Bt601)),
        (
            CaptureFormat::Mjpeg,
            bgr_to_mjpeg(&bgr, w, h, 80, true).unwrap_or_default(),
        ),
    ];
    let path = scratch("seed.v4l2");
    for (format, frame) in frames {
        let header = StreamHeader {
            format,
            width: w,
            height: h,
            fps: 30.0,
            yuv: YuvMatrix::Bt601,
        };
        let Ok(mut wr) = StreamWriter::create(&path, header) else {
            continue;
        };
        let rec = |i: u32| {
            Record::Frame(Dequeued {
                data: frame.clone(),
                flags: 0,
                sequence: i,
                timestamp: Duration::from_millis(33 * u64::from(i)),
                dequeued_at: Duration::from_millis(33 * u64::from(i) + 2),
            })
        };
        let ok = [rec(0), Record::Stall, rec(1), Record::Disconnect]
            .iter()
            .all(|r| wr.push(r).is_ok());
        if ok
            && wr.finish().is_ok()
            && let Ok(b) = std::fs::read(&path)
        {
            out.push(b);
        }
    }
    let _ = std::fs::remove_file(&path);
    out
}

/// One MJPEG frame from a card: the Huffman-table check and insertion, then the decode,
/// at a size the input's first two bytes choose (mostly wrong for the JPEG).
pub fn v4l2_mjpeg(data: &[u8]) {
    use fastumi_v4l2::huffman::{layout, strip_huffman_tables, with_huffman_tables};
    let (w, h) = size_of(data);
    let _ = layout(data);
    if let Ok(full) = with_huffman_tables(data) {
        let _ = layout(&full);
    }
    let _ = strip_huffman_tables(data);
    let _ = fastumi_v4l2::convert::decode_mjpeg(data, w, h);
    let _ = fastumi_v4l2::convert::decode_mjpeg(data, 8, 4);
}

fn size_of(data: &[u8]) -> (u32, u32) {
    let b = |i: usize| u32::from(data.get(i).copied().unwrap_or(0));
    (b(0) % 33, b(1) % 17)
}

/// JPEGs from the crate's encoder, with and without Huffman tables, at two sizes.
pub fn v4l2_mjpeg_seeds() -> Vec<Vec<u8>> {
    use fastumi_v4l2::convert::bgr_to_mjpeg;
    let mut out = Vec::new();
    for (w, h, strip) in [(8u32, 4u32, true), (8, 4, false), (16, 8, true)] {
        let bgr: Vec<u8> = (0..w * h * 3).map(|k| (k * 7 + w) as u8).collect();
        if let Ok(j) = bgr_to_mjpeg(&bgr, w, h, 75, strip) {
            out.push(j);
        }
    }
    out
}

/// A YUYV frame of any length against a converter of a size the input chooses.
pub fn v4l2_yuyv(data: &[u8]) {
    use fastumi_v4l2::convert::{Converter, yuyv_to_bgr_into};
    use fastumi_v4l2::{CaptureFormat, YuvMatrix};
    let (w, h) = size_of(data);
    let matrix = [
        YuvMatrix::Bt601,
        YuvMatrix::Bt601Full,
        YuvMatrix::Bt709,
        YuvMatrix::Auto,
    ][usize::from(data.get(2).copied().unwrap_or(0)) % 4];
    let c = Converter::new(CaptureFormat::Yuyv, w, h, matrix);
    let _ = c.to_bgr(data);
    // The raw converter with an output of the size it implies, and one byte short.
    let mut out = vec![0u8; data.len() / 2 * 3];
    yuyv_to_bgr_into(data, &mut out, matrix);
}

/// Frames from the crate's BGR -> YUYV encoder.
pub fn v4l2_yuyv_seeds() -> Vec<Vec<u8>> {
    use fastumi_v4l2::YuvMatrix;
    use fastumi_v4l2::convert::bgr_to_yuyv;
    [(8u32, 4u32), (4, 2), (16, 1)]
        .iter()
        .map(|&(w, h)| {
            let bgr: Vec<u8> = (0..w * h * 3).map(|k| (k * 29) as u8).collect();
            let mut f = bgr_to_yuyv(&bgr, YuvMatrix::Bt709);
            // Lead with the size bytes `v4l2_yuyv` reads, so the seed is a well-sized frame.
            f[0] = w as u8;
            f[1] = h as u8;
            f
        })
        .collect()
}

// --- RealSense T265 ---------------------------------------------------------------------

/// An `rs2_pose` (84 bytes as librealsense hands it over) to a sample: non-finite values,
/// non-rotations and bad confidences must be errors.
pub fn realsense_pose(data: &[u8]) {
    use fastumi_realsense::decode::{decode, raw_pose_from_bytes};
    use fastumi_realsense::ffi::PoseFrame;
    let mut b = [0u8; 84];
    let n = data.len().min(84);
    b[..n].copy_from_slice(&data[..n]);
    let tail = |i: usize| data.get(84 + i).copied().unwrap_or(0);
    let frame = PoseFrame {
        number: u64::from(tail(0)) << 56 | u64::from(tail(1)),
        timestamp_ms: f64::from(tail(2)) * 1.5,
        domain: i32::from(tail(3)) - 1,
        pose: raw_pose_from_bytes(&b),
    };
    let _ = decode(&frame);
}

/// Poses as the device reports them: at rest, moving and rotated, and lost tracking.
pub fn realsense_pose_seeds() -> Vec<Vec<u8>> {
    let pose = |t: [f32; 3], q: [f32; 4], conf: [u32; 2]| {
        let mut b = Vec::with_capacity(84);
        let f = |b: &mut Vec<u8>, v: &[f32]| v.iter().for_each(|x| b.extend(x.to_le_bytes()));
        f(&mut b, &t); // translation
        f(&mut b, &[0.1, 0.0, -0.05]); // velocity
        f(&mut b, &[0.0; 3]); // acceleration
        f(&mut b, &q); // rotation x, y, z, w
        f(&mut b, &[0.0, 0.3, 0.0]); // angular velocity
        f(&mut b, &[0.0; 3]); // angular acceleration
        b.extend(conf[0].to_le_bytes());
        b.extend(conf[1].to_le_bytes());
        b
    };
    vec![
        pose([0.0; 3], [0.0, 0.0, 0.0, 1.0], [3, 3]),
        pose([0.12, 1.05, -0.4], [0.0, 0.3827, 0.0, 0.9239], [2, 1]),
        pose([0.0; 3], [0.0; 4], [0, 0]),
    ]
}

// --- openpi (msgpack-numpy over a websocket) ------------------------------------------

/// A server's binary frame as the client reads it: the metadata map, or a reply whose
/// `actions` must be a numpy array of a known dtype and a shape that fits its bytes.
pub fn openpi_reply(data: &[u8]) {
    use fastumi_policy::msgpack_numpy::{NdArray, map_get, unpack};
    let Ok(v) = unpack(data) else {
        return;
    };
    for key in ["actions", "action", "policy_server_info"] {
        if let Some(a) = map_get(&v, key)
            && let Ok(Some(arr)) = NdArray::from_value(a)
        {
            let _ = (arr.len(), arr.to_f64(), arr.to_value());
        }
    }
}

/// Metadata and action replies packed by the crate's own encoder (as the openpi server
/// sends them: msgpack maps, arrays as `__ndarray__` maps).
pub fn openpi_reply_seeds() -> Vec<Vec<u8>> {
    use fastumi_policy::msgpack_numpy::{NdArray, pack};
    use rmpv::Value;
    let actions: Vec<f32> = (0..10 * 7).map(|k| k as f32 * 0.01).collect();
    let reply = Value::Map(vec![
        (
            "actions".into(),
            NdArray::from_f32(vec![10, 7], &actions).to_value(),
        ),
        (
            "policy_timing".into(),
            Value::Map(vec![("infer_ms".into(), Value::F64(12.5))]),
        ),
    ]);
    let metadata = Value::Map(vec![
        ("action_horizon".into(), Value::from(10)),
        ("model".into(), "pi0_fast_umi".into()),
        (
            "image".into(),
            NdArray::from_u8(vec![2, 2, 3], (0..12).collect()).to_value(),
        ),
    ]);
    vec![pack(&reply), pack(&metadata)]
}

// --- device sections and policy descriptions (TOML from the user) ----------------------

/// Every later backend's settings table, parsed and validated as its rig section would be:
/// the whole text, and each `[tracker]`/`[camera]`/`[arm]`/`[gripper]` table's `settings`.
pub fn device_toml(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let mut tables = vec![text.to_string()];
    if let Ok(doc) = text.parse::<toml::Table>() {
        for key in ["tracker", "camera", "arm", "gripper"] {
            if let Some(s) = doc.get(key).and_then(|t| t.get("settings")) {
                tables.push(s.to_string());
            }
        }
    }
    for t in &tables {
        if let Ok(c) = toml::from_str::<fastumi_v4l2::V4l2Config>(t) {
            let _ = c.validate();
        }
        if let Ok(c) = toml::from_str::<fastumi_gopro::GoProControlConfig>(t) {
            let _ = (c.validate(), c.addr(), c.wanted());
        }
        if let Ok(c) = toml::from_str::<fastumi_realsense::T265Config>(t) {
            let _ = c.validate();
        }
        if let Ok(c) = fastumi_baton_mini::config::MiniConfig::from_toml(t) {
            let _ = (c.http_addr(), c.odom_addr(), c.rate_hz());
        }
        let _ = fastumi_franka::FrankaConfig::from_toml_str(t, "fuzz");
        let _ = fastumi_franka_hand::FrankaHandConfig::from_toml_str(t, "fuzz");
    }
}

/// The example rigs that name these backends.
pub fn device_seeds() -> Vec<Vec<u8>> {
    [
        include_str!("../../../examples/rigs/t265-gopro.toml"),
        include_str!("../../../examples/rigs/mini-gopro.toml"),
        include_str!("../../../examples/rigs/gopro-v4l2-camera.toml"),
        include_str!("../../../examples/rigs/fr3-franka-hand.toml"),
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect()
}

/// A policy description (`fastumi run --policy-config`), parsed and validated.
pub fn policy_toml(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    if let Ok(spec) = fastumi_policy::spec::PolicySpec::from_toml_str(&text, "fuzz") {
        for dof in [0, 6, 7] {
            let _ = (spec.state_columns(dof), spec.action_columns(dof));
        }
    }
}

/// The shipped policy descriptions.
pub fn policy_seeds() -> Vec<Vec<u8>> {
    [
        include_str!("../../../fastumi-sdk/policy/configs/act-joint-onnx.toml"),
        include_str!("../../../fastumi-sdk/policy/configs/openpi-libero-style.toml"),
        include_str!("../../../fastumi-sdk/policy/configs/umi-relative.toml"),
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect()
}
