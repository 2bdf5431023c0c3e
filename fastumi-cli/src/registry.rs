//! The device backends this build knows, by family. A backend crate adds its entry here
//! (see docs/adding-a-backend.md).

use serde::Serialize;

/// One backend.
#[derive(Debug, Clone, Serialize)]
pub struct Backend {
    /// Device family: tracker, camera, arm or gripper.
    pub family: &'static str,
    /// The name a rig file uses (`backend = "..."`).
    pub name: &'static str,
    /// The crate that implements it.
    pub crate_name: &'static str,
    /// What it drives.
    pub description: &'static str,
}

/// Every backend compiled in.
pub fn backends() -> Vec<Backend> {
    vec![
        Backend {
            family: "tracker",
            name: "sim",
            crate_name: "fastumi-sdk",
            description: "simulated T265-like tracker, 200 Hz, noise, drift, confidence drops",
        },
        Backend {
            family: "tracker",
            name: "t265",
            crate_name: "fastumi-realsense",
            description: "Intel RealSense T265 through librealsense 2.53.1 (loaded at run time), live or from a .bag (settings.bag)",
        },
        Backend {
            family: "tracker",
            name: "baton-mini",
            crate_name: "fastumi-baton-mini",
            description: "RoboBaton MINI: 200 Hz fast odometry (TCP 9994) or stream channel 1, HTTP/1.0 control; simulator: fastumi sim mini",
        },
        Backend {
            family: "camera",
            name: "sim",
            crate_name: "fastumi-sdk",
            description: "simulated GoPro fisheye view with ArUco DICT_4X4_50 fingertip markers",
        },
        Backend {
            family: "camera",
            name: "v4l2",
            crate_name: "fastumi-v4l2",
            description: "UVC capture card (GoPro HDMI) over V4L2: mmap, kernel timestamps, YUYV/MJPEG to BGR; `replay` plays a recorded stream",
        },
        Backend {
            family: "arm",
            name: "sim",
            crate_name: "fastumi-sdk",
            description: "simulated 6-DoF position-controlled arm that enforces its limits",
        },
        Backend {
            family: "arm",
            name: "xarm",
            crate_name: "fastumi-xarm",
            description: "UFactory xArm 5/6/7, Lite 6 over the controller's TCP protocol (502 + report 30003); simulator: fastumi sim xarm",
        },
        Backend {
            family: "arm",
            name: "ur",
            crate_name: "fastumi-ur",
            description: "Universal Robots e-Series/CB3 over RTDE, servoj through a URScript program; simulator: fastumi sim ur",
        },
        Backend {
            family: "arm",
            name: "franka",
            crate_name: "fastumi-franka",
            description: "Franka Research 3 over FCI (franka-rs), 1 kHz joint-position streaming on the robot's clock; simulator: franka-sim (PyPI)",
        },
        Backend {
            family: "gripper",
            name: "sim",
            crate_name: "fastumi-sdk",
            description: "simulated gripper with any profile, bounded speed",
        },
        Backend {
            family: "gripper",
            name: "robotiq",
            crate_name: "fastumi-robotiq",
            description: "Robotiq 2F-85/2F-140: Modbus RTU (serial or UR tool forwarder) or URCap socket",
        },
        Backend {
            family: "gripper",
            name: "xarm-gripper",
            crate_name: "fastumi-gripper-xarm",
            description: "UFactory xArm Gripper via the xArm controller's tool RS-485 (code 124), on the arm's connection",
        },
        Backend {
            family: "gripper",
            name: "franka-hand",
            crate_name: "fastumi-franka-hand",
            description: "Franka Hand over its FCI gripper port (franka-rs): homing, move, grasp with force",
        },
    ]
}
