//! The one border with librealsense: the C API of librealsense 2.53.1, loaded at run time.
//!
//! Everything `unsafe` in this crate is here: the hand-declared signatures of the ~60
//! functions used (from the v2.53.1 headers `rs.h`, `rs_pipeline.h`, `rs_config.h`,
//! `rs_frame.h`, `rs_sensor.h`, `rs_device.h`, `rs_record_playback.h`, `rs_internal.h`), the
//! `#[repr(C)]` structs with their sizes checked at compile time, the callbacks librealsense
//! calls on its own threads, and RAII owners of every librealsense object. Every call passes
//! an `rs2_error**`; a set error becomes a [`RealsenseError::Call`] with the library's
//! message, the function that failed and its arguments, and is freed. The rest of the crate
//! sees [`Library`], [`Session`], [`Streaming`], [`BagWriter`] and plain data
//! ([`RawPose`], [`PoseFrame`], [`Notification`]).
//!
//! Why one `unsafe` block holds is said at the block; the invariants they share:
//! - A function pointer is only called while the [`libloading::Library`] it came from is
//!   loaded: every owner of a librealsense object holds an `Arc<Api>`, which holds it.
//! - A handle is non-null (checked right after creation, see [`Api::check`]) and deleted
//!   exactly once, by its owner's `Drop`, after everything created from it.

#![allow(unsafe_code)]

use std::ffi::{CStr, CString, c_char, c_int, c_uint, c_ulonglong, c_void};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::RealsenseError;

/// The API version this crate was written against: 2.53.1, the last release that drives a
/// T265. librealsense accepts it from any 2.x runtime whose minor version is at least 53.
pub const API_VERSION: i32 = 25301;

/// Whether a runtime reporting `version` accepts [`API_VERSION`]: `rs2_create_context` refuses
/// a different major version or an application minor newer than the runtime's (the patch is
/// ignored), so 2.53.x and any later 2.x serve this crate.
pub fn accepts_api_version(version: i32) -> bool {
    version / 10000 == API_VERSION / 10000 && version / 100 >= API_VERSION / 100
}

/// An opaque librealsense object; only pointers to it exist.
#[repr(C)]
struct Opaque {
    _private: [u8; 0],
}
type Handle = *mut Opaque;
type ErrorOut = *mut *mut Opaque;

/// `rs2_vector`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RawVector {
    /// x.
    pub x: f32,
    /// y.
    pub y: f32,
    /// z.
    pub z: f32,
}

/// `rs2_quaternion`: `(x, y, z)` the vector part, `w` the scalar part.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RawQuaternion {
    /// Qi.
    pub x: f32,
    /// Qj.
    pub y: f32,
    /// Qk.
    pub z: f32,
    /// Qr.
    pub w: f32,
}

/// `rs2_pose` (`rs_types.h`): one T265 pose in the device's axes and units.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RawPose {
    /// Position from the start of tracking (m).
    pub translation: RawVector,
    /// m/s.
    pub velocity: RawVector,
    /// m/s².
    pub acceleration: RawVector,
    /// Orientation.
    pub rotation: RawQuaternion,
    /// rad/s.
    pub angular_velocity: RawVector,
    /// rad/s².
    pub angular_acceleration: RawVector,
    /// 0 Failed, 1 Low, 2 Medium, 3 High.
    pub tracker_confidence: c_uint,
    /// Same levels, for the map.
    pub mapper_confidence: c_uint,
}

/// `rs2_pose_stream` (`rs_internal.h`).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
struct PoseStreamDesc {
    stream: c_int,
    index: c_int,
    uid: c_int,
    fps: c_int,
    format: c_int,
}

/// `rs2_software_pose_frame` (`rs_internal.h`), passed by value.
#[repr(C)]
struct SoftwarePoseFrame {
    data: *mut c_void,
    deleter: unsafe extern "C" fn(*mut c_void),
    timestamp_ms: f64,
    domain: c_int,
    frame_number: c_int,
    profile: *const Opaque,
}

/// `rs2_software_notification` (`rs_internal.h`), passed by value.
#[repr(C)]
struct SoftwareNotification {
    category: c_int,
    kind: c_int,
    severity: c_int,
    description: *const c_char,
    serialized_data: *const c_char,
}

// The layouts of the v2.53.1 headers on x86_64 (unchanged up to 2.59).
const _: () = {
    use std::mem::{align_of, offset_of, size_of};
    assert!(size_of::<RawVector>() == 12);
    assert!(size_of::<RawQuaternion>() == 16);
    assert!(size_of::<RawPose>() == 84);
    assert!(align_of::<RawPose>() == 4);
    assert!(offset_of!(RawPose, velocity) == 12);
    assert!(offset_of!(RawPose, acceleration) == 24);
    assert!(offset_of!(RawPose, rotation) == 36);
    assert!(offset_of!(RawPose, angular_velocity) == 52);
    assert!(offset_of!(RawPose, angular_acceleration) == 64);
    assert!(offset_of!(RawPose, tracker_confidence) == 76);
    assert!(offset_of!(RawPose, mapper_confidence) == 80);
    assert!(size_of::<PoseStreamDesc>() == 20);
    assert!(size_of::<SoftwarePoseFrame>() == 40);
    assert!(offset_of!(SoftwarePoseFrame, timestamp_ms) == 16);
    assert!(offset_of!(SoftwarePoseFrame, domain) == 24);
    assert!(offset_of!(SoftwarePoseFrame, frame_number) == 28);
    assert!(offset_of!(SoftwarePoseFrame, profile) == 32);
    assert!(size_of::<SoftwareNotification>() == 32);
};

// Enum values (`rs_types.h`, `rs_frame.h`, `rs_option.h`, ...; identical in 2.53.1..2.59.1).
const STREAM_POSE: c_int = 8;
const FORMAT_6DOF: c_int = 18;
const EXTENSION_COMPOSITE_FRAME: c_int = 10;
const EXTENSION_PLAYBACK: c_int = 16;
const EXTENSION_POSE_FRAME: c_int = 20;
const EXTENSION_POSE_SENSOR: c_int = 34;
const PLAYBACK_STATUS_STOPPED: c_int = 3;
const CAMERA_INFO_NAME: c_int = 0;
const CAMERA_INFO_SERIAL_NUMBER: c_int = 1;
const CAMERA_INFO_FIRMWARE_VERSION: c_int = 2;
const CAMERA_INFO_PRODUCT_LINE: c_int = 10;
/// `RS2_NOTIFICATION_CATEGORY_POSE_RELOCALIZATION`.
pub const NOTIFICATION_RELOCALIZATION: i32 = 6;
const LOG_SEVERITY_INFO: c_int = 1;
/// `RS2_TIMESTAMP_DOMAIN_GLOBAL_TIME`: what a live T265 stamps.
pub const DOMAIN_GLOBAL_TIME: i32 = 2;

/// The T265 options this crate sets (`rs2_option`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackingOption {
    /// `RS2_OPTION_ENABLE_MAPPING` (55).
    Mapping = 55,
    /// `RS2_OPTION_ENABLE_RELOCALIZATION` (56).
    Relocalization = 56,
    /// `RS2_OPTION_ENABLE_POSE_JUMPING` (57).
    PoseJumping = 57,
    /// `RS2_OPTION_ENABLE_DYNAMIC_CALIBRATION` (58).
    DynamicCalibration = 58,
    /// `RS2_OPTION_ENABLE_MAP_PRESERVATION` (62).
    MapPreservation = 62,
}

impl TrackingOption {
    /// The rig-file key of the option.
    pub fn name(self) -> &'static str {
        match self {
            TrackingOption::Mapping => "mapping",
            TrackingOption::Relocalization => "relocalization",
            TrackingOption::PoseJumping => "pose_jumping",
            TrackingOption::DynamicCalibration => "dynamic_calibration",
            TrackingOption::MapPreservation => "map_preservation",
        }
    }
}

type FrameCallback = unsafe extern "C" fn(Handle, *mut c_void);
type NotificationCallback = unsafe extern "C" fn(Handle, *mut c_void);

/// Declares the function table: each entry is `rs2_<name>` with its C signature, all taking
/// the `rs2_error**` last where the header has one.
macro_rules! api {
    ($($name:ident : fn($($arg:ty),*) $(-> $ret:ty)?;)*) => {
        /// The loaded functions, and the library that keeps them valid.
        struct Api {
            $($name: unsafe extern "C" fn($($arg),*) $(-> $ret)?,)*
            _lib: libloading::Library,
        }

        impl Api {
            fn load(lib: libloading::Library, path: &Path) -> Result<Api, RealsenseError> {
                $(
                    // SAFETY: the symbol is declared with the signature of the v2.53.1
                    // header; the pointer is copied out and only used while `_lib` (moved
                    // into the same struct) stays loaded.
                    let $name = unsafe {
                        *lib.get::<unsafe extern "C" fn($($arg),*) $(-> $ret)?>(
                            concat!("rs2_", stringify!($name), "\0").as_bytes(),
                        )
                        .map_err(|e| RealsenseError::MissingSymbol {
                            library: path.display().to_string(),
                            symbol: concat!("rs2_", stringify!($name)),
                            detail: e.to_string(),
                        })?
                    };
                )*
                Ok(Api { $($name,)* _lib: lib })
            }
        }
    };
}

api! {
    get_api_version: fn(ErrorOut) -> c_int;
    create_context: fn(c_int, ErrorOut) -> Handle;
    delete_context: fn(Handle);
    query_devices: fn(Handle, ErrorOut) -> Handle;
    get_device_count: fn(Handle, ErrorOut) -> c_int;
    delete_device_list: fn(Handle);
    create_pipeline: fn(Handle, ErrorOut) -> Handle;
    delete_pipeline: fn(Handle);
    create_config: fn(ErrorOut) -> Handle;
    delete_config: fn(Handle);
    config_enable_device: fn(Handle, *const c_char, ErrorOut);
    config_enable_device_from_file_repeat_option: fn(Handle, *const c_char, c_int, ErrorOut);
    config_enable_stream: fn(Handle, c_int, c_int, c_int, c_int, c_int, c_int, ErrorOut);
    config_resolve: fn(Handle, Handle, ErrorOut) -> Handle;
    pipeline_profile_get_device: fn(Handle, ErrorOut) -> Handle;
    delete_pipeline_profile: fn(Handle);
    pipeline_start_with_config: fn(Handle, Handle, ErrorOut) -> Handle;
    pipeline_try_wait_for_frames: fn(Handle, *mut Handle, c_uint, ErrorOut) -> c_int;
    pipeline_stop: fn(Handle, ErrorOut);
    delete_device: fn(Handle);
    is_device_extendable_to: fn(Handle, c_int, ErrorOut) -> c_int;
    supports_device_info: fn(Handle, c_int, ErrorOut) -> c_int;
    get_device_info: fn(Handle, c_int, ErrorOut) -> *const c_char;
    playback_device_set_real_time: fn(Handle, c_int, ErrorOut);
    playback_device_get_current_status: fn(Handle, ErrorOut) -> c_int;
    query_sensors: fn(Handle, ErrorOut) -> Handle;
    get_sensors_count: fn(Handle, ErrorOut) -> c_int;
    create_sensor: fn(Handle, c_int, ErrorOut) -> Handle;
    delete_sensor_list: fn(Handle);
    delete_sensor: fn(Handle);
    get_stream_profiles: fn(Handle, ErrorOut) -> Handle;
    get_stream_profiles_count: fn(Handle, ErrorOut) -> c_int;
    get_stream_profile: fn(Handle, c_int, ErrorOut) -> Handle;
    get_stream_profile_data: fn(Handle, *mut c_int, *mut c_int, *mut c_int, *mut c_int, *mut c_int, ErrorOut);
    delete_stream_profiles_list: fn(Handle);
    is_sensor_extendable_to: fn(Handle, c_int, ErrorOut) -> c_int;
    supports_option: fn(Handle, c_int, ErrorOut) -> c_int;
    set_option: fn(Handle, c_int, f32, ErrorOut);
    get_option: fn(Handle, c_int, ErrorOut) -> f32;
    set_notifications_callback: fn(Handle, NotificationCallback, *mut c_void, ErrorOut);
    get_notification_category: fn(Handle, ErrorOut) -> c_int;
    get_notification_description: fn(Handle, ErrorOut) -> *const c_char;
    get_notification_timestamp: fn(Handle, ErrorOut) -> f64;
    is_frame_extendable_to: fn(Handle, c_int, ErrorOut) -> c_int;
    embedded_frames_count: fn(Handle, ErrorOut) -> c_int;
    extract_frame: fn(Handle, c_int, ErrorOut) -> Handle;
    pose_frame_get_pose_data: fn(Handle, *mut RawPose, ErrorOut);
    get_frame_number: fn(Handle, ErrorOut) -> c_ulonglong;
    get_frame_timestamp: fn(Handle, ErrorOut) -> f64;
    get_frame_timestamp_domain: fn(Handle, ErrorOut) -> c_int;
    release_frame: fn(Handle);
    get_error_message: fn(Handle) -> *const c_char;
    get_failed_function: fn(Handle) -> *const c_char;
    get_failed_args: fn(Handle) -> *const c_char;
    get_librealsense_exception_type: fn(Handle) -> c_int;
    exception_type_to_string: fn(c_int) -> *const c_char;
    free_error: fn(Handle);
    create_software_device: fn(ErrorOut) -> Handle;
    software_device_add_sensor: fn(Handle, *const c_char, ErrorOut) -> Handle;
    software_device_update_info: fn(Handle, c_int, *const c_char, ErrorOut);
    software_sensor_add_pose_stream_ex: fn(Handle, PoseStreamDesc, c_int, ErrorOut) -> Handle;
    software_sensor_on_pose_frame: fn(Handle, SoftwarePoseFrame, ErrorOut);
    software_sensor_on_notification: fn(Handle, SoftwareNotification, ErrorOut);
    create_record_device_ex: fn(Handle, *const c_char, c_int, ErrorOut) -> Handle;
    open: fn(Handle, Handle, ErrorOut);
    start: fn(Handle, FrameCallback, *mut c_void, ErrorOut);
    stop: fn(Handle, ErrorOut);
    close: fn(Handle, ErrorOut);
}

/// Text from a C string the library owns, or "" for null.
///
/// # Safety
/// `p` is null or points to a NUL-terminated string that stays valid during the call.
unsafe fn text(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: non-null, NUL-terminated and alive by the caller's contract.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

impl Api {
    /// Runs one librealsense call with a fresh `rs2_error*` and turns a set error into
    /// [`RealsenseError::Call`] (freeing it).
    fn call<T>(
        &self,
        during: &'static str,
        f: impl FnOnce(ErrorOut) -> T,
    ) -> Result<T, RealsenseError> {
        let mut err: Handle = std::ptr::null_mut();
        let out = f(&mut err);
        if err.is_null() {
            return Ok(out);
        }
        // SAFETY: `err` was set by the library to a valid `rs2_error*`; the accessors return
        // strings owned by it, copied before `free_error`, which is called exactly once.
        let e = unsafe {
            let kind = (self.get_librealsense_exception_type)(err);
            let e = RealsenseError::Call {
                during,
                function: text((self.get_failed_function)(err)),
                args: text((self.get_failed_args)(err)),
                message: text((self.get_error_message)(err)),
                exception: text((self.exception_type_to_string)(kind)),
                exception_code: kind,
            };
            (self.free_error)(err);
            e
        };
        Err(e)
    }

    /// A call that returns a new object: also refuses a null handle.
    fn check(
        &self,
        during: &'static str,
        f: impl FnOnce(ErrorOut) -> Handle,
    ) -> Result<Handle, RealsenseError> {
        let h = self.call(during, f)?;
        if h.is_null() {
            return Err(RealsenseError::Call {
                during,
                function: String::new(),
                args: String::new(),
                message: "librealsense returned no object and no error".into(),
                exception: "UNKNOWN".into(),
                exception_code: 0,
            });
        }
        Ok(h)
    }
}

/// A loaded librealsense whose API version was checked.
#[derive(Clone)]
pub struct Library {
    api: Arc<Api>,
    path: PathBuf,
    version: i32,
}

impl std::fmt::Debug for Library {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Library")
            .field("path", &self.path)
            .field("version", &self.version)
            .finish()
    }
}

impl Library {
    /// Loads the library at `path` (a file path, or a soname the dynamic loader searches
    /// for), resolves every function and checks that it accepts [`API_VERSION`].
    pub fn open(path: &Path) -> Result<Library, RealsenseError> {
        // SAFETY: loading runs the library's initializers. librealsense's (and the
        // pyrealsense2 module's, whose Python imports are weak and never called from the
        // C API) only set up static state.
        let lib = unsafe { libloading::Library::new(path) }.map_err(|e| RealsenseError::Load {
            library: path.display().to_string(),
            detail: e.to_string(),
        })?;
        let api = Api::load(lib, path)?;
        // SAFETY: a function of the loaded library, with its header signature.
        let version = api.call("reading the API version", |e| unsafe {
            (api.get_api_version)(e)
        })?;
        if !accepts_api_version(version) {
            return Err(RealsenseError::ApiVersion {
                library: path.display().to_string(),
                found: version,
                needed: API_VERSION,
            });
        }
        Ok(Library {
            api: Arc::new(api),
            path: path.to_path_buf(),
            version,
        })
    }

    /// Where it was loaded from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `rs2_get_api_version`: 25301 for 2.53.1.
    pub fn version(&self) -> i32 {
        self.version
    }

    /// The version as `major.minor.patch`.
    pub fn version_text(&self) -> String {
        format!(
            "{}.{}.{}",
            self.version / 10000,
            self.version / 100 % 100,
            self.version % 100
        )
    }

    fn context(&self) -> Result<Context, RealsenseError> {
        let api = &self.api;
        // SAFETY: header signature; the result is checked for null and owned by `Context`.
        let ptr = api.check("creating a context", |e| unsafe {
            (api.create_context)(API_VERSION, e)
        })?;
        Ok(Context {
            api: self.api.clone(),
            ptr,
        })
    }

    /// The number of RealSense devices connected now.
    pub fn device_count(&self) -> Result<usize, RealsenseError> {
        let ctx = self.context()?;
        let api = &self.api;
        // SAFETY: `ctx.ptr` is a live context; the list is deleted right after counting.
        unsafe {
            let list = api.check("listing devices", |e| (api.query_devices)(ctx.ptr, e))?;
            let n = api.call("counting devices", |e| (api.get_device_count)(list, e));
            (api.delete_device_list)(list);
            Ok(n?.max(0) as usize)
        }
    }
}

macro_rules! owner {
    ($name:ident, $delete:ident, $what:literal) => {
        #[doc = concat!("Owns one `", $what, "`.")]
        struct $name {
            api: Arc<Api>,
            ptr: Handle,
        }
        impl Drop for $name {
            fn drop(&mut self) {
                // SAFETY: `ptr` is non-null, owned here alone and deleted once, with the
                // library still loaded (`api`).
                unsafe { (self.api.$delete)(self.ptr) }
            }
        }
    };
}

owner!(Context, delete_context, "rs2_context");
owner!(Pipeline, delete_pipeline, "rs2_pipeline");
owner!(Config, delete_config, "rs2_config");
owner!(Profile, delete_pipeline_profile, "rs2_pipeline_profile");
owner!(Device, delete_device, "rs2_device");
owner!(Sensor, delete_sensor, "rs2_sensor");

/// Where poses come from.
#[derive(Debug, Clone)]
pub enum Source {
    /// A connected device, optionally the one with this serial number.
    Live {
        /// Serial number to pin, if any.
        serial: Option<String>,
    },
    /// A `.bag` recording, played once, not in real time.
    Bag {
        /// The file.
        path: PathBuf,
    },
}

/// What the device says about itself (`rs2_get_device_info`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DeviceText {
    /// `RS2_CAMERA_INFO_NAME`.
    pub name: Option<String>,
    /// `RS2_CAMERA_INFO_SERIAL_NUMBER`.
    pub serial: Option<String>,
    /// `RS2_CAMERA_INFO_FIRMWARE_VERSION`.
    pub firmware: Option<String>,
    /// `RS2_CAMERA_INFO_PRODUCT_LINE`.
    pub product_line: Option<String>,
}

/// One pose frame as librealsense delivered it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseFrame {
    /// `rs2_get_frame_number`.
    pub number: u64,
    /// `rs2_get_frame_timestamp` (ms).
    pub timestamp_ms: f64,
    /// `rs2_get_frame_timestamp_domain`.
    pub domain: i32,
    /// `rs2_pose_frame_get_pose_data`.
    pub pose: RawPose,
}

/// What the frame callback hands over.
#[derive(Debug)]
pub enum StreamEvent {
    /// A pose.
    Pose(PoseFrame),
    /// Reading a delivered frame failed.
    Error(RealsenseError),
}

/// A notification from the pose sensor (`rs2_notification`).
#[derive(Debug, Clone, PartialEq)]
pub struct Notification {
    /// `rs2_notification_category` (6: relocalization).
    pub category: i32,
    /// Its text.
    pub description: String,
    /// Its timestamp (ms; GLOBAL_TIME on a T265).
    pub timestamp_ms: f64,
}

type FrameSink = Box<dyn Fn(StreamEvent) + Send + Sync>;
type NotificationSink = Box<dyn Fn(Notification) + Send + Sync>;

struct FrameState {
    api: Arc<Api>,
    sink: FrameSink,
}

struct NotificationState {
    api: Arc<Api>,
    sink: NotificationSink,
}

/// A resolved pipeline, not streaming yet: the moment to set options.
///
/// The pipeline picks the device (or opens the file) and checks that it has a pose
/// stream; streaming then runs on the sensor that has it (`rs2_open`, `rs2_start` with a
/// callback), not through the pipeline: in callback mode the pipeline still pushes every
/// frame into its one-frame output queue as well, which a non-real-time playback waits on
/// forever (it stalls after two frames), and which a live device overwrites.
pub struct Session {
    // Field order is drop order: the profile list before its sensor, the sensor and device
    // before the pipeline profile, that before the pipeline, the pipeline before its context.
    pose_profile: Handle,
    _profiles: ProfileList,
    sensor: Sensor,
    is_pose_sensor: bool,
    device: Device,
    _profile: Profile,
    config: Config,
    pipeline: Pipeline,
    _context: Context,
    api: Arc<Api>,
    playback: bool,
}

// SAFETY: librealsense objects may be used from any thread (the library locks internally);
// a `Session` is used by one thread at a time (`&mut` or by value) and only moved between
// threads.
unsafe impl Send for Session {}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("playback", &self.playback)
            .finish()
    }
}

impl Session {
    /// `rs2_create_pipeline`, a config with the pose stream (and the file or serial),
    /// `rs2_config_resolve`, the device and, when it has one, its pose sensor.
    pub fn resolve(lib: &Library, source: &Source) -> Result<Session, RealsenseError> {
        let api = &lib.api;
        let context = lib.context()?;
        // SAFETY (this block): every handle passed is live (created just above and owned by
        // the locals below); every string is a `CString` that outlives its call; results are
        // checked and immediately owned.
        unsafe {
            let pipeline = Pipeline {
                api: api.clone(),
                ptr: api.check("creating a pipeline", |e| {
                    (api.create_pipeline)(context.ptr, e)
                })?,
            };
            let config = Config {
                api: api.clone(),
                ptr: api.check("creating a pipeline config", |e| (api.create_config)(e))?,
            };
            match source {
                Source::Bag { path } => {
                    let c = c_path(path)?;
                    api.call("opening the recording", |e| {
                        (api.config_enable_device_from_file_repeat_option)(
                            config.ptr,
                            c.as_ptr(),
                            0,
                            e,
                        )
                    })?;
                }
                Source::Live { serial: Some(s) } => {
                    let c = CString::new(s.as_str()).map_err(|_| RealsenseError::Config {
                        key: "serial",
                        detail: format!("{s:?} contains a NUL byte"),
                    })?;
                    api.call("selecting the device by serial", |e| {
                        (api.config_enable_device)(config.ptr, c.as_ptr(), e)
                    })?;
                }
                Source::Live { serial: None } => {}
            }
            // fps 0: any rate (the T265 and the fixtures' bags are 200 Hz).
            api.call("enabling the pose stream", |e| {
                (api.config_enable_stream)(config.ptr, STREAM_POSE, 0, 0, 0, FORMAT_6DOF, 0, e)
            })?;
            let profile = Profile {
                api: api.clone(),
                ptr: api.check("resolving the pipeline", |e| {
                    (api.config_resolve)(config.ptr, pipeline.ptr, e)
                })?,
            };
            let device = Device {
                api: api.clone(),
                ptr: api.check("getting the device", |e| {
                    (api.pipeline_profile_get_device)(profile.ptr, e)
                })?,
            };
            let playback = api.call("asking whether the device is a recording", |e| {
                (api.is_device_extendable_to)(device.ptr, EXTENSION_PLAYBACK, e)
            })? != 0;
            let found = find_pose_stream(api, device.ptr)?;
            Ok(Session {
                pose_profile: found.profile,
                _profiles: found.profiles,
                sensor: found.sensor,
                is_pose_sensor: found.is_pose_sensor,
                device,
                _profile: profile,
                config,
                pipeline,
                _context: context,
                api: api.clone(),
                playback,
            })
        }
    }

    /// True for a `.bag` recording.
    pub fn is_playback(&self) -> bool {
        self.playback
    }

    /// True when the device has a pose sensor that takes options and notifications (a live
    /// T265; a synthetic bag's sensor is not one).
    pub fn has_pose_sensor(&self) -> bool {
        self.is_pose_sensor
    }

    /// Name, serial, firmware and product line, where the device reports them.
    pub fn device_text(&self) -> DeviceText {
        let get = |info: c_int| -> Option<String> {
            let api = &self.api;
            // SAFETY: live device handle; the returned string belongs to the device and is
            // copied at once.
            let supported = api
                .call("reading device info", |e| unsafe {
                    (api.supports_device_info)(self.device.ptr, info, e)
                })
                .ok()?;
            if supported == 0 {
                return None;
            }
            api.call("reading device info", |e| unsafe {
                text((api.get_device_info)(self.device.ptr, info, e))
            })
            .ok()
            .filter(|s| !s.is_empty())
        };
        DeviceText {
            name: get(CAMERA_INFO_NAME),
            serial: get(CAMERA_INFO_SERIAL_NUMBER),
            firmware: get(CAMERA_INFO_FIRMWARE_VERSION),
            product_line: get(CAMERA_INFO_PRODUCT_LINE),
        }
    }

    /// Playback in real time (`true`, drops frames when the reader is slow) or as fast as
    /// the reader takes them (`false`, never drops). Only for recordings.
    pub fn set_real_time(&self, real_time: bool) -> Result<(), RealsenseError> {
        let api = &self.api;
        // SAFETY: live device handle, which is a playback device (checked by the caller via
        // `is_playback`; the library refuses otherwise with an error).
        api.call("setting the playback speed", |e| unsafe {
            (api.playback_device_set_real_time)(self.device.ptr, c_int::from(real_time), e)
        })
    }

    /// Sets a T265 option on the pose sensor (only while not streaming). `Ok(false)` when
    /// the sensor does not have it.
    pub fn set_option(&self, option: TrackingOption, on: bool) -> Result<bool, RealsenseError> {
        let Some(s) = self.is_pose_sensor.then_some(&self.sensor) else {
            return Ok(false);
        };
        let api = &self.api;
        let id = option as c_int;
        // SAFETY: live sensor handle; an `rs2_sensor*` is accepted as `rs2_options*`.
        unsafe {
            if api.call("asking for an option", |e| {
                (api.supports_option)(s.ptr, id, e)
            })? == 0
            {
                return Ok(false);
            }
            api.call("setting an option", |e| {
                (api.set_option)(s.ptr, id, if on { 1.0 } else { 0.0 }, e)
            })?;
        }
        Ok(true)
    }

    /// Reads a T265 option back (`None` when the sensor does not have it).
    pub fn option(&self, option: TrackingOption) -> Result<Option<f32>, RealsenseError> {
        let Some(s) = self.is_pose_sensor.then_some(&self.sensor) else {
            return Ok(None);
        };
        let api = &self.api;
        let id = option as c_int;
        // SAFETY: as in `set_option`.
        unsafe {
            if api.call("asking for an option", |e| {
                (api.supports_option)(s.ptr, id, e)
            })? == 0
            {
                return Ok(None);
            }
            Ok(Some(api.call("reading an option", |e| {
                (api.get_option)(s.ptr, id, e)
            })?))
        }
    }

    /// Starts streaming: `on_frame` gets every pose (and every error reading one) on
    /// librealsense's thread, in order; `on_notification` the sensor's notifications (a live
    /// T265's, or those a recording stored). A playback does not drop frames while
    /// `on_frame` blocks: it waits.
    pub fn start(
        self,
        on_frame: FrameSink,
        on_notification: Option<NotificationSink>,
    ) -> Result<Streaming, RealsenseError> {
        let api = self.api.clone();
        let frames = Box::new(FrameState {
            api: api.clone(),
            sink: on_frame,
        });
        let notifications = match on_notification {
            Some(sink) => {
                let state = Box::new(NotificationState {
                    api: api.clone(),
                    sink,
                });
                // SAFETY: live sensor; `state` is boxed (stable address) and kept by the
                // `Streaming` until after the sensor and device are deleted.
                api.call("registering for notifications", |e| unsafe {
                    (api.set_notifications_callback)(
                        self.sensor.ptr,
                        on_notification_trampoline,
                        &*state as *const NotificationState as *mut c_void,
                        e,
                    )
                })?;
                Some(state)
            }
            None => None,
        };
        // SAFETY: live sensor and its own pose profile (alive with `_profiles`); `frames` is
        // boxed (stable address) and outlives streaming: `Streaming` stops and closes the
        // sensor (after which no callback runs) before the box is dropped.
        let started = unsafe {
            api.call("opening the pose stream", |e| {
                (api.open)(self.sensor.ptr, self.pose_profile, e)
            })
            .and_then(|()| {
                api.call("starting the pose stream", |e| {
                    (api.start)(
                        self.sensor.ptr,
                        on_frame_trampoline,
                        &*frames as *const FrameState as *mut c_void,
                        e,
                    )
                })
                .inspect_err(|_| {
                    let _ = api.call("closing the pose stream", |e| {
                        (api.close)(self.sensor.ptr, e)
                    });
                })
            })
        };
        if let Err(e) = started {
            // The sensor may outlive this session inside librealsense with the
            // notification callback still registered: its state must never be freed.
            if let Some(n) = notifications {
                Box::leak(n);
            }
            return Err(e);
        }
        Ok(Streaming {
            session: Some(self),
            _frames: frames,
            _notifications: notifications,
            stopped: false,
            began: false,
        })
    }
}

/// The sensor of a device that streams pose, with its pose profile.
struct PoseStream {
    profile: Handle,
    profiles: ProfileList,
    sensor: Sensor,
    is_pose_sensor: bool,
}

/// The first sensor of `device` with a pose profile (a live T265's "Tracking Module", which
/// is a pose sensor, or a recording's, which is not).
///
/// # Safety
/// `device` is a live device handle of `api`'s library.
unsafe fn find_pose_stream(api: &Arc<Api>, device: Handle) -> Result<PoseStream, RealsenseError> {
    // SAFETY: live device; lists and sensors not kept are deleted by their owners' drops;
    // the profile pointer kept belongs to the list kept with it.
    unsafe {
        let list = SensorList {
            api: api.clone(),
            ptr: api.check("listing sensors", |e| (api.query_sensors)(device, e))?,
        };
        let n = api.call("counting sensors", |e| (api.get_sensors_count)(list.ptr, e))?;
        for i in 0..n {
            let sensor = Sensor {
                api: api.clone(),
                ptr: api.check("opening a sensor", |e| (api.create_sensor)(list.ptr, i, e))?,
            };
            let profiles = ProfileList {
                api: api.clone(),
                ptr: api.check("listing stream profiles", |e| {
                    (api.get_stream_profiles)(sensor.ptr, e)
                })?,
            };
            let count = api.call("counting stream profiles", |e| {
                (api.get_stream_profiles_count)(profiles.ptr, e)
            })?;
            for j in 0..count {
                let p = api.check("reading a stream profile", |e| {
                    (api.get_stream_profile)(profiles.ptr, j, e)
                })?;
                let (mut stream, mut format, mut index, mut uid, mut fps) = (0, 0, 0, 0, 0);
                api.call("reading a stream profile", |e| {
                    (api.get_stream_profile_data)(
                        p,
                        &mut stream,
                        &mut format,
                        &mut index,
                        &mut uid,
                        &mut fps,
                        e,
                    )
                })?;
                if stream == STREAM_POSE && format == FORMAT_6DOF {
                    let is_pose_sensor = api.call("asking for a pose sensor", |e| {
                        (api.is_sensor_extendable_to)(sensor.ptr, EXTENSION_POSE_SENSOR, e)
                    })? != 0;
                    return Ok(PoseStream {
                        profile: p,
                        profiles,
                        sensor,
                        is_pose_sensor,
                    });
                }
            }
        }
        Err(RealsenseError::Call {
            during: "looking for the pose stream",
            function: "rs2_get_stream_profiles".into(),
            args: String::new(),
            message: "no sensor of the device streams 6DOF pose".into(),
            exception: "UNKNOWN".into(),
            exception_code: 0,
        })
    }
}

owner!(SensorList, delete_sensor_list, "rs2_sensor_list");
owner!(
    ProfileList,
    delete_stream_profiles_list,
    "rs2_stream_profile_list"
);

/// A streaming pipeline. Dropping it stops the stream.
pub struct Streaming {
    session: Option<Session>,
    _frames: Box<FrameState>,
    _notifications: Option<Box<NotificationState>>,
    stopped: bool,
    began: bool,
}

// SAFETY: as for `Session`; the callback states are only read by librealsense's threads
// through shared references to `Sync` sinks.
unsafe impl Send for Streaming {}

impl std::fmt::Debug for Streaming {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Streaming")
            .field("session", &self.session)
            .finish()
    }
}

impl Streaming {
    /// For a recording: `Some(true)` once it played to the end (every frame was handed to
    /// the callback before the status changes), `Some(false)` while it plays, `None` before
    /// it began (a fresh playback reports "stopped" until its reader runs) and for a device.
    pub fn playback_finished(&mut self) -> Result<Option<bool>, RealsenseError> {
        let Some(s) = self.session.as_ref().filter(|s| s.playback) else {
            return Ok(None);
        };
        let api = &s.api;
        // SAFETY: live playback device handle.
        let status = api.call("reading the playback status", |e| unsafe {
            (api.playback_device_get_current_status)(s.device.ptr, e)
        })?;
        if status != PLAYBACK_STATUS_STOPPED {
            self.began = true;
            return Ok(Some(false));
        }
        Ok(self.began.then_some(true))
    }

    /// Stops the stream (no callback runs after this returns).
    pub fn stop(mut self) -> Result<(), RealsenseError> {
        self.stop_sensor()
    }

    fn stop_sensor(&mut self) -> Result<(), RealsenseError> {
        if self.stopped {
            return Ok(());
        }
        self.stopped = true;
        let Some(s) = self.session.as_ref() else {
            return Ok(());
        };
        let api = &s.api;
        // SAFETY: live sensor, opened and started by `Session::start`; stopped and closed
        // once.
        unsafe {
            let stopped = api.call("stopping the pose stream", |e| (api.stop)(s.sensor.ptr, e));
            let closed = api.call("closing the pose stream", |e| (api.close)(s.sensor.ptr, e));
            stopped.and(closed)
        }
    }
}

impl Drop for Streaming {
    fn drop(&mut self) {
        if let Err(e) = self.stop_sensor() {
            tracing::warn!("realsense: {e}");
        }
        // The session (sensor, device, pipeline, context) goes before the callback states
        // (dropped last, as fields after this body).
        self.session = None;
    }
}

/// Called by librealsense for each frame (or frameset) of the pipeline.
///
/// # Safety
/// `user` is the `FrameState` registered in `Session::start`, alive while streaming;
/// `frame` is a frame the callback owns and must release.
unsafe extern "C" fn on_frame_trampoline(frame: Handle, user: *mut c_void) {
    if user.is_null() || frame.is_null() {
        return;
    }
    // SAFETY: by the function's contract.
    let state = unsafe { &*(user as *const FrameState) };
    let api = &state.api;
    let deliver = |ev: StreamEvent| {
        // A panic must not unwind into C++.
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (state.sink)(ev)));
    };
    // SAFETY: `frame` is owned here; each extracted frame is released after use, and the
    // outer frame last.
    unsafe {
        let composite = api
            .call("reading a frameset", |e| {
                (api.is_frame_extendable_to)(frame, EXTENSION_COMPOSITE_FRAME, e)
            })
            .unwrap_or(0)
            != 0;
        if composite {
            match api.call("counting frames", |e| (api.embedded_frames_count)(frame, e)) {
                Ok(n) => {
                    for i in 0..n {
                        match api.check("extracting a frame", |e| (api.extract_frame)(frame, i, e))
                        {
                            Ok(f) => {
                                if let Some(ev) = read_pose_frame(api, f) {
                                    deliver(ev);
                                }
                                (api.release_frame)(f);
                            }
                            Err(e) => deliver(StreamEvent::Error(e)),
                        }
                    }
                }
                Err(e) => deliver(StreamEvent::Error(e)),
            }
        } else if let Some(ev) = read_pose_frame(api, frame) {
            deliver(ev);
        }
        (api.release_frame)(frame);
    }
}

/// The pose of a pose frame, `None` for another kind of frame.
///
/// # Safety
/// `f` is a live frame of `api`'s library.
unsafe fn read_pose_frame(api: &Api, f: Handle) -> Option<StreamEvent> {
    let read = || -> Result<Option<PoseFrame>, RealsenseError> {
        // SAFETY: live frame by the contract; `pose` is a valid out-pointer of the right
        // layout (checked above).
        unsafe {
            if api.call("reading a frame", |e| {
                (api.is_frame_extendable_to)(f, EXTENSION_POSE_FRAME, e)
            })? == 0
            {
                return Ok(None);
            }
            let mut pose = RawPose::default();
            api.call("reading a pose", |e| {
                (api.pose_frame_get_pose_data)(f, &mut pose, e)
            })?;
            Ok(Some(PoseFrame {
                number: api.call("reading a frame number", |e| (api.get_frame_number)(f, e))?,
                timestamp_ms: api
                    .call("reading a timestamp", |e| (api.get_frame_timestamp)(f, e))?,
                domain: api.call("reading a timestamp domain", |e| {
                    (api.get_frame_timestamp_domain)(f, e)
                })?,
                pose,
            }))
        }
    };
    match read() {
        Ok(Some(p)) => Some(StreamEvent::Pose(p)),
        Ok(None) => None,
        Err(e) => Some(StreamEvent::Error(e)),
    }
}

/// Called by librealsense for each notification of the pose sensor.
///
/// # Safety
/// `user` is the `NotificationState` registered in `Session::start`, alive while the
/// device is; `n` is valid during the call.
unsafe extern "C" fn on_notification_trampoline(n: Handle, user: *mut c_void) {
    if user.is_null() || n.is_null() {
        return;
    }
    // SAFETY: by the function's contract; the strings are copied during the call.
    let state = unsafe { &*(user as *const NotificationState) };
    let api = &state.api;
    let read = || -> Result<Notification, RealsenseError> {
        // SAFETY: `n` is valid during the callback.
        unsafe {
            Ok(Notification {
                category: api.call("reading a notification", |e| {
                    (api.get_notification_category)(n, e)
                })?,
                description: text(api.call("reading a notification", |e| {
                    (api.get_notification_description)(n, e)
                })?),
                timestamp_ms: api.call("reading a notification", |e| {
                    (api.get_notification_timestamp)(n, e)
                })?,
            })
        }
    };
    if let Ok(note) = read() {
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (state.sink)(note)));
    }
}

fn c_path(path: &Path) -> Result<CString, RealsenseError> {
    CString::new(path.as_os_str().as_encoded_bytes()).map_err(|_| RealsenseError::Config {
        key: "bag",
        detail: format!("{} contains a NUL byte", path.display()),
    })
}

/// The library's own read rate: plays `path` not in real time through
/// `rs2_pipeline_try_wait_for_frames` (the pipeline's polling API, no callback, no decoding
/// beyond counting) and returns the number of pose frames and the time from the start of
/// streaming to the end of the file. The benchmark's baseline.
pub fn count_bag_frames(
    lib: &Library,
    path: &Path,
) -> Result<(u64, std::time::Duration), RealsenseError> {
    let session = Session::resolve(
        lib,
        &Source::Bag {
            path: path.to_path_buf(),
        },
    )?;
    session.set_real_time(false)?;
    let api = &lib.api;
    // SAFETY: live pipeline and config of `session`; every frame received is released; the
    // started profile is deleted and the pipeline stopped before `session` drops.
    unsafe {
        let t0 = std::time::Instant::now();
        let started = Profile {
            api: api.clone(),
            ptr: api.check("starting the pipeline", |e| {
                (api.pipeline_start_with_config)(session.pipeline.ptr, session.config.ptr, e)
            })?,
        };
        let mut count = 0u64;
        loop {
            let mut fs: Handle = std::ptr::null_mut();
            let got = api.call("waiting for frames", |e| {
                (api.pipeline_try_wait_for_frames)(session.pipeline.ptr, &mut fs, 1000, e)
            })?;
            if got == 0 || fs.is_null() {
                let status = api.call("reading the playback status", |e| {
                    (api.playback_device_get_current_status)(session.device.ptr, e)
                })?;
                if status == PLAYBACK_STATUS_STOPPED {
                    break;
                }
                continue;
            }
            let composite = api.call("reading a frameset", |e| {
                (api.is_frame_extendable_to)(fs, EXTENSION_COMPOSITE_FRAME, e)
            })? != 0;
            count += if composite {
                api.call("counting frames", |e| (api.embedded_frames_count)(fs, e))?
                    .max(0) as u64
            } else {
                1
            };
            (api.release_frame)(fs);
        }
        let elapsed = t0.elapsed();
        api.call("stopping the pipeline", |e| {
            (api.pipeline_stop)(session.pipeline.ptr, e)
        })?;
        drop(started);
        Ok((count, elapsed))
    }
}

/// Writes a synthetic pose stream to a `.bag` through librealsense's own recorder: a
/// software device with one "Tracking Module" sensor and a 200 Hz pose stream, recorded
/// with LZ4 compression. Tests and benchmarks make their recordings with it.
pub struct BagWriter {
    // Drop order: the recorder (which finalizes the file) before the sensor and device,
    // those before the notification state their callback uses.
    recorder: Option<Device>,
    sensor: Sensor,
    device: Device,
    profile: Handle,
    api: Arc<Api>,
    streaming: bool,
    path: PathBuf,
    /// Notifications raised and recorded so far: the recorder stores a notification on
    /// librealsense's notification thread, then passes it to the callback registered
    /// before it started, which counts it here.
    recorded: Arc<(std::sync::Mutex<(u64, u64)>, std::sync::Condvar)>,
    _notes: Box<NotificationState>,
}

// SAFETY: as for `Session`.
unsafe impl Send for BagWriter {}

impl std::fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter")
            .field("path", &self.path)
            .finish()
    }
}

/// Frees the boxed pose handed to `rs2_software_sensor_on_pose_frame`.
///
/// # Safety
/// `data` came from `Box::into_raw(Box<RawPose>)` and is freed once (librealsense calls
/// the deleter once per frame).
unsafe extern "C" fn free_pose(data: *mut c_void) {
    if !data.is_null() {
        // SAFETY: by the function's contract.
        drop(unsafe { Box::from_raw(data as *mut RawPose) });
    }
}

/// The recorder needs a consumer of the sensor's frames; this one releases them.
///
/// # Safety
/// `user` is the `Api` of the writer, alive while it streams; `frame` is owned here.
unsafe extern "C" fn release_recorded(frame: Handle, user: *mut c_void) {
    if user.is_null() || frame.is_null() {
        return;
    }
    // SAFETY: by the function's contract.
    unsafe { ((*(user as *const Api)).release_frame)(frame) }
}

impl BagWriter {
    /// Creates `path` (replacing it) for a pose stream of `fps` Hz from a device named
    /// `name`.
    pub fn create(
        lib: &Library,
        path: &Path,
        fps: i32,
        name: &str,
    ) -> Result<BagWriter, RealsenseError> {
        let api = &lib.api;
        let c_file = c_path(path)?;
        let c_sensor = CString::new("Tracking Module").unwrap_or_default();
        let c_name = CString::new(name).map_err(|_| RealsenseError::Config {
            key: "device name",
            detail: format!("{name:?} contains a NUL byte"),
        })?;
        // SAFETY (this block): handles are checked and owned at once; the profile belongs to
        // the sensor (not deleted separately); the strings outlive their calls; `start` gets
        // the `Api` (kept alive by `self.api`) as user data.
        unsafe {
            let device = Device {
                api: api.clone(),
                ptr: api.check("creating a software device", |e| {
                    (api.create_software_device)(e)
                })?,
            };
            // 2.53.1 names the device "Software-Device" already: update, not register.
            api.call("naming the software device", |e| {
                (api.software_device_update_info)(device.ptr, CAMERA_INFO_NAME, c_name.as_ptr(), e)
            })?;
            let sensor = Sensor {
                api: api.clone(),
                ptr: api.check("adding a sensor", |e| {
                    (api.software_device_add_sensor)(device.ptr, c_sensor.as_ptr(), e)
                })?,
            };
            let desc = PoseStreamDesc {
                stream: STREAM_POSE,
                index: 0,
                uid: 0,
                fps,
                format: FORMAT_6DOF,
            };
            let profile = api.check("adding the pose stream", |e| {
                (api.software_sensor_add_pose_stream_ex)(sensor.ptr, desc, 1, e)
            })?;
            let recorder = Device {
                api: api.clone(),
                ptr: api.check("creating the recorder", |e| {
                    (api.create_record_device_ex)(device.ptr, c_file.as_ptr(), 1, e)
                })?,
            };
            let recorded: Arc<(std::sync::Mutex<(u64, u64)>, std::sync::Condvar)> = Arc::default();
            let counter = recorded.clone();
            let notes = Box::new(NotificationState {
                api: api.clone(),
                sink: Box::new(move |_n| {
                    let mut g = counter.0.lock().unwrap_or_else(|p| p.into_inner());
                    g.1 += 1;
                    counter.1.notify_all();
                }),
            });
            api.call("registering for notifications", |e| {
                (api.set_notifications_callback)(
                    sensor.ptr,
                    on_notification_trampoline,
                    &*notes as *const NotificationState as *mut c_void,
                    e,
                )
            })?;
            api.call("opening the sensor", |e| (api.open)(sensor.ptr, profile, e))?;
            let user = Arc::as_ptr(api) as *mut c_void;
            api.call("starting the sensor", |e| {
                (api.start)(sensor.ptr, release_recorded, user, e)
            })?;
            Ok(BagWriter {
                recorder: Some(recorder),
                sensor,
                device,
                profile,
                api: api.clone(),
                streaming: true,
                path: path.to_path_buf(),
                recorded,
                _notes: notes,
            })
        }
    }

    /// Records one pose frame.
    pub fn write_pose(
        &mut self,
        pose: &RawPose,
        timestamp_ms: f64,
        domain: i32,
        frame_number: i32,
    ) -> Result<(), RealsenseError> {
        let api = &self.api;
        let frame = SoftwarePoseFrame {
            data: Box::into_raw(Box::new(*pose)) as *mut c_void,
            deleter: free_pose,
            timestamp_ms,
            domain,
            frame_number,
            profile: self.profile,
        };
        // SAFETY: live, started software sensor and its profile; librealsense takes the box
        // and frees it through `free_pose`.
        api.call("recording a pose", |e| unsafe {
            (api.software_sensor_on_pose_frame)(self.sensor.ptr, frame, e)
        })
    }

    /// Raises a relocalization notification on the sensor (the recorder stores it).
    pub fn notify_relocalization(&mut self, description: &str) -> Result<(), RealsenseError> {
        let api = &self.api;
        let c = CString::new(description).map_err(|_| RealsenseError::Config {
            key: "notification",
            detail: "contains a NUL byte".into(),
        })?;
        let empty = CString::default();
        let n = SoftwareNotification {
            category: NOTIFICATION_RELOCALIZATION,
            kind: 0,
            severity: LOG_SEVERITY_INFO,
            description: c.as_ptr(),
            serialized_data: empty.as_ptr(),
        };
        // SAFETY: live software sensor; the strings outlive the call (copied by the library).
        api.call("recording a notification", |e| unsafe {
            (api.software_sensor_on_notification)(self.sensor.ptr, n, e)
        })?;
        // Wait until the recorder has it, so it is in the file before the next pose.
        let (lock, cv) = &*self.recorded;
        let mut g = lock.lock().unwrap_or_else(|p| p.into_inner());
        g.0 += 1;
        let want = g.0;
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        while g.1 < want {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Err(RealsenseError::Call {
                    during: "recording a notification",
                    function: "rs2_software_sensor_on_notification".into(),
                    args: String::new(),
                    message: "the recorder did not take the notification within 5 s".into(),
                    exception: "UNKNOWN".into(),
                    exception_code: 0,
                });
            }
            g = cv
                .wait_timeout(g, left)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
        Ok(())
    }

    /// Stops, closes and finalizes the file.
    pub fn finish(mut self) -> Result<PathBuf, RealsenseError> {
        self.close()?;
        self.recorder = None;
        Ok(self.path.clone())
    }

    fn close(&mut self) -> Result<(), RealsenseError> {
        if !self.streaming {
            return Ok(());
        }
        self.streaming = false;
        let api = &self.api;
        // SAFETY: live, started and opened sensor; stopped and closed once.
        unsafe {
            api.call("stopping the sensor", |e| (api.stop)(self.sensor.ptr, e))?;
            api.call("closing the sensor", |e| (api.close)(self.sensor.ptr, e))
        }
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if let Err(e) = self.close() {
            tracing::warn!("realsense bag writer: {e}");
        }
        self.recorder = None;
        let _ = &self.device;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn api_versions_2_53_and_later_2_x_are_accepted() {
        for ok in [25301, 25300, 25302, 25605, 25901] {
            assert!(accepts_api_version(ok), "{ok}");
        }
        for refused in [25201, 24900, 35301, 0, -1] {
            assert!(!accepts_api_version(refused), "{refused}");
        }
    }
}
