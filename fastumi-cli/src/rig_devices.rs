//! Opens a rig file's tracker and camera by backend name: the one place where recording
//! commands turn `backend = "..."` into a device.
//!
//! A tracker or camera backend crate adds one arm to [`open_tracker`] or [`open_camera`]
//! (parsing its own settings with `DeviceSection::settings_as`) and its entry to
//! `registry.rs`. Simulated devices come from one [`SimRig`], so a simulated camera and a
//! simulated tracker watch the same scenario; a real device beside a simulated one is
//! allowed (a real tracker with the simulated camera, say) and runs on the same clock.

use fastumi_sdk::config::{DeviceSection, RigConfig};
use fastumi_sdk::sim::{SimCamera, SimRig, SimRigConfig, SimTracker};
use fastumi_sdk::{Camera, Clock, PoseTracker};

/// A tracker chosen at run time.
pub type BoxedTracker = Box<dyn PoseTracker>;
/// A camera chosen at run time.
pub type BoxedCamera = Box<dyn Camera>;

/// The backend name of every simulated device.
pub const SIM: &str = "sim";

/// Whether every recording device of `rig` is simulated (then a simulated clock may run
/// them faster than real time).
pub fn all_simulated(rig: &RigConfig) -> bool {
    rig.tracker.backend == SIM && rig.camera.backend == SIM
}

/// The rig's tracker and camera on `clock`: simulated ones from one [`SimRig`] built from
/// `sim_cfg`, the others by backend name.
pub fn open_recording_devices<K: Clock + Clone + 'static>(
    rig: &RigConfig,
    sim_cfg: &SimRigConfig,
    clock: &K,
) -> Result<(BoxedTracker, BoxedCamera), String> {
    let sim = SimRig::new(sim_cfg, clock.clone()).map_err(|e| e.to_string())?;
    let tracker = open_tracker(&rig.tracker, sim.tracker, clock)?;
    let latency_s = rig.timing.map_or(0.0, |t| t.camera_latency_s);
    let camera = open_camera(&rig.camera, sim.camera, clock, latency_s)?;
    Ok((tracker, camera))
}

/// The rig's camera on `clock`: the simulated rig's (built from `sim_cfg`) or the one its
/// backend names.
pub fn open_rig_camera<K: Clock + Clone + 'static>(
    rig: &RigConfig,
    sim_cfg: &SimRigConfig,
    clock: &K,
) -> Result<BoxedCamera, String> {
    let sim = SimRig::new(sim_cfg, clock.clone()).map_err(|e| e.to_string())?;
    let latency_s = rig.timing.map_or(0.0, |t| t.camera_latency_s);
    open_camera(&rig.camera, sim.camera, clock, latency_s)
}

/// The tracker a section names; `sim` is the simulated rig's.
fn open_tracker<K: Clock + Clone + 'static>(
    section: &DeviceSection,
    sim: SimTracker<K>,
    clock: &K,
) -> Result<BoxedTracker, String> {
    match section.backend.as_str() {
        SIM => Ok(Box::new(sim)),
        "t265" => {
            let cfg: fastumi_realsense::T265Config =
                section.settings_as("tracker").map_err(|e| e.to_string())?;
            let t = fastumi_realsense::T265Tracker::open(cfg, clock.clone())
                .map_err(|e| e.to_string())?;
            Ok(Box::new(t))
        }
        fastumi_baton_mini::BACKEND => {
            let cfg: fastumi_baton_mini::MiniConfig =
                section.settings_as("tracker").map_err(|e| e.to_string())?;
            let mini = fastumi_baton_mini::BatonMini::new(cfg, clock.clone())
                .map_err(|e| e.to_string())?;
            Ok(Box::new(mini))
        }
        other => Err(unknown("tracker", other)),
    }
}

/// The camera a section names; `sim` is the simulated rig's. `latency_s` is the rig's
/// calibrated camera latency (`[timing]`), for backends that stamp `device_s` with it.
fn open_camera<K: Clock + Clone + 'static>(
    section: &DeviceSection,
    sim: SimCamera<K>,
    clock: &K,
    latency_s: f64,
) -> Result<BoxedCamera, String> {
    match section.backend.as_str() {
        SIM => Ok(Box::new(sim)),
        fastumi_v4l2::BACKEND => {
            let cfg: fastumi_v4l2::V4l2Config =
                section.settings_as("camera").map_err(|e| e.to_string())?;
            let cam = fastumi_v4l2::V4l2Camera::open(cfg, latency_s, clock.clone())
                .map_err(|e| e.to_string())?;
            Ok(Box::new(cam))
        }
        other => Err(unknown("camera", other)),
    }
}

fn unknown(family: &str, name: &str) -> String {
    format!("{family} backend {name:?} has no recorder in this build (see `fastumi devices`)")
}
