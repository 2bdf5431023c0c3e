//! JSON Schemas of the messages in the MCAP export. The `foxglove.*` ones follow Foxglove's
//! well-known schemas (field names and types as Foxglove documents them, so its panels
//! recognise the topics); the `fastumi.*` ones are this project's, for data Foxglove has no
//! schema for. All messages are JSON (`message_encoding = "json"`), bytes as base64.

use serde_json::{Value, json};

fn time() -> Value {
    json!({
        "type": "object",
        "title": "time",
        "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}
    })
}

fn vector3() -> Value {
    json!({"type": "object", "title": "foxglove.Vector3", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}})
}

fn quaternion() -> Value {
    json!({"type": "object", "title": "foxglove.Quaternion", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}})
}

/// `foxglove.CompressedImage`.
pub fn compressed_image() -> Value {
    json!({
        "title": "foxglove.CompressedImage",
        "description": "A compressed image",
        "type": "object",
        "properties": {
            "timestamp": time(),
            "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
            "format": {"type": "string"}
        }
    })
}

/// `foxglove.FrameTransform`.
pub fn frame_transform() -> Value {
    json!({
        "title": "foxglove.FrameTransform",
        "description": "A transform between two reference frames in 3D space",
        "type": "object",
        "properties": {
            "timestamp": time(),
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": vector3(),
            "rotation": quaternion()
        }
    })
}

/// `foxglove.PoseInFrame`.
pub fn pose_in_frame() -> Value {
    json!({
        "title": "foxglove.PoseInFrame",
        "description": "A timestamped pose for an object or reference frame in 3D space",
        "type": "object",
        "properties": {
            "timestamp": time(),
            "frame_id": {"type": "string"},
            "pose": {"type": "object", "title": "foxglove.Pose", "properties": {
                "position": vector3(), "orientation": quaternion()}}
        }
    })
}

/// `foxglove.Log`.
pub fn log() -> Value {
    json!({
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": time(),
            "level": {"type": "integer", "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal", "minimum": 0, "maximum": 5},
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0}
        }
    })
}

/// `fastumi.JointState`: joint positions of a converted joint episode (rad).
pub fn joint_state() -> Value {
    json!({
        "title": "fastumi.JointState",
        "description": "Joint positions (rad) and the normalized gripper opening",
        "type": "object",
        "properties": {
            "timestamp": time(),
            "name": {"type": "array", "items": {"type": "string"}},
            "position": {"type": "array", "items": {"type": "number"}},
            "gripper_opening": {"type": "number", "description": "0 closed .. 1 fully open"}
        }
    })
}

/// `fastumi.GripperWidth`: the measured gripper opening.
pub fn gripper_width() -> Value {
    json!({
        "title": "fastumi.GripperWidth",
        "description": "Gripper opening measured from the fingertip markers",
        "type": "object",
        "properties": {
            "timestamp": time(),
            "width_m": {"type": "number"},
            "left_marker_seen": {"type": "boolean"},
            "right_marker_seen": {"type": "boolean"}
        }
    })
}
