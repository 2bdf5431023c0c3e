//! A simulated Robotiq 2F gripper behind its real wire protocols, for loopback tests and for
//! integrators without hardware.
//!
//! [`RobotiqSim`] holds the gripper: registers, activation, finger motion at the requested
//! speed, object detection and faults, on an injected [`Clock`]. It is served as
//! - Modbus RTU (slave 9, functions 03, 04, 06, 16, 23) over TCP, like the UR tool
//!   forwarder: [`serve_rtu_tcp`];
//! - Modbus RTU on a serial port or one end of a pty pair: [`serve_rtu_serial`], or on a
//!   fresh pseudo-terminal whose path a client opens: [`PtyServer`];
//! - the URCap ASCII socket: [`serve_urcap`].
//!
//! Fault injection: [`RobotiqSim::set_silent`] (no reply), [`RobotiqSim::set_reply_delay`]
//! (late replies), [`RobotiqSim::inject_fault`] (a gFLT code), [`RobotiqSim::place_object`]
//! (the fingers stop early with gOBJ = 2).

mod modbus;
mod urcap;

use std::sync::{Arc, Mutex, MutexGuard};

use fastumi_core::{Clock, Timestamp};
use serde::{Deserialize, Serialize};

use crate::registers::{
    ActionRequest, Activation, DEFAULT_SLAVE_ID, FaultClass, ObjectDetection, Status, fault_info,
};

pub use modbus::{PtyServer, RobotiqModbusService, serve_rtu_serial, serve_rtu_tcp};
pub use urcap::serve_urcap;

use crate::config::Transport;

/// Where `fastumi sim robotiq` listens by default for `transport`: loopback, on the port the
/// real service uses (54321 for the UR tool forwarder, 63352 for the URCap socket).
pub fn default_listen(transport: Transport) -> &'static str {
    match transport {
        Transport::Urcap => "127.0.0.1:63352",
        _ => "127.0.0.1:54321",
    }
}

/// Serves `sim` on a TCP listener in the wire format of `transport` until `stop`
/// (`rtu-serial` has no TCP form: use [`serve_rtu_serial`]).
pub async fn serve_tcp(
    transport: Transport,
    listener: tokio::net::TcpListener,
    sim: RobotiqSim,
    stop: impl std::future::Future<Output = ()> + Send + Sync + 'static,
) -> fastumi_core::Result<()> {
    let addr = listener
        .local_addr()
        .map(|a| a.to_string())
        .unwrap_or_default();
    let served = match transport {
        Transport::RtuTcp => serve_rtu_tcp(listener, sim, stop).await,
        Transport::Urcap => serve_urcap(listener, sim, stop).await,
        Transport::RtuSerial | Transport::Tunnel => {
            return Err(fastumi_core::Error::Unsupported {
                what: format!("serving {} on a TCP listener", transport.name()),
                by: "the robotiq simulator (rtu-serial: PtyServer; tunnel: attach RobotiqModbusService to the carrier's simulator)".into(),
            });
        }
    };
    served.map_err(|e| fastumi_core::Error::Connection {
        device: format!("robotiq simulator on {addr}"),
        reason: e.to_string(),
    })
}

/// How the simulated gripper behaves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotiqSimSettings {
    /// The Modbus slave id it answers to; requests to other ids get no reply.
    pub slave_id: u8,
    /// How long activation takes (s).
    pub activation_s: f64,
    /// Time for the full stroke at rSP = 255 (s).
    pub stroke_fast_s: f64,
    /// Time for the full stroke at rSP = 0 (s).
    pub stroke_slow_s: f64,
    /// Counts where the fingers stop when fully open.
    pub open_stop: u8,
    /// Counts where the fingertips meet.
    pub closed_stop: u8,
}

impl Default for RobotiqSimSettings {
    /// A 2F-85: 85 mm at 150 mm/s (fast) or 20 mm/s (slow), stops at 3 and 230 counts.
    fn default() -> Self {
        RobotiqSimSettings {
            slave_id: DEFAULT_SLAVE_ID,
            activation_s: 1.0,
            stroke_fast_s: 0.085 / 0.150,
            stroke_slow_s: 0.085 / 0.020,
            open_stop: 3,
            closed_stop: 230,
        }
    }
}

impl RobotiqSimSettings {
    /// Settings that move ten times faster than hardware, for quick tests.
    pub fn fast() -> Self {
        let d = RobotiqSimSettings::default();
        RobotiqSimSettings {
            activation_s: d.activation_s / 10.0,
            stroke_fast_s: d.stroke_fast_s / 10.0,
            stroke_slow_s: d.stroke_slow_s / 10.0,
            ..d
        }
    }
}

#[derive(Debug)]
struct Core {
    settings: RobotiqSimSettings,
    action_regs: [u16; 3],
    action: ActionRequest,
    activated: bool,
    go_to: bool,
    activation: Activation,
    activation_started: Timestamp,
    object: ObjectDetection,
    fault: u8,
    requested: u8,
    position: f64,
    current: u8,
    last_tick: Timestamp,
    silent: bool,
    reply_delay: std::time::Duration,
    object_at: Option<u8>,
    requests: u64,
}

impl Core {
    fn tick(&mut self, now: Timestamp) {
        let dt = now.saturating_since(self.last_tick).as_secs_f64();
        self.last_tick = now;
        if self.activation == Activation::InProgress
            && now.saturating_since(self.activation_started).as_secs_f64()
                >= self.settings.activation_s
        {
            self.activation = Activation::Completed;
            self.position = f64::from(self.settings.open_stop);
            // "Action delayed": a go-to requested during activation runs now.
            if self.action.go_to {
                self.go_to = true;
                self.requested = self.action.position;
                self.object = ObjectDetection::Moving;
                if self.fault == 0x05 {
                    self.fault = 0;
                }
            }
        }
        if fault_info(self.fault).0 == FaultClass::Major {
            self.current = 0;
            return;
        }
        if !(self.go_to && self.activation == Activation::Completed) {
            return;
        }
        let lo = f64::from(self.settings.open_stop);
        let hi = f64::from(self.settings.closed_stop);
        let mut target = f64::from(self.requested).clamp(lo, hi);
        let closing = target > self.position;
        let mut blocked = false;
        if let Some(obj) = self.object_at.map(f64::from) {
            if closing && obj >= self.position && obj < target {
                target = obj;
                blocked = true;
            }
        }
        let span = (hi - lo).max(1.0);
        let frac = f64::from(self.action.speed) / 255.0;
        let v_slow = span / self.settings.stroke_slow_s.max(1e-6);
        let v_fast = span / self.settings.stroke_fast_s.max(1e-6);
        let step = (v_slow + (v_fast - v_slow) * frac) * dt;
        let err = target - self.position;
        self.position += err.clamp(-step, step);
        if (target - self.position).abs() < 1e-9 {
            if blocked {
                self.object = ObjectDetection::ContactClosing;
                self.current = 20 + self.action.force / 4;
            } else {
                self.object = ObjectDetection::AtRequest;
                self.current = 0;
            }
        } else {
            self.object = ObjectDetection::Moving;
            self.current = 10 + self.action.speed / 32;
        }
    }

    fn write_action(&mut self, regs: [u16; 3], now: Timestamp) {
        self.tick(now);
        let previous = self.action;
        let a = ActionRequest::from_registers(regs);
        self.action_regs = regs;
        self.action = a;
        if !a.activate {
            // Reset: clears the activation and every fault.
            self.activated = false;
            self.go_to = false;
            self.activation = Activation::Reset;
            self.object = ObjectDetection::Moving;
            self.current = 0;
            // A go-to without the activation bit is refused with its own code.
            self.fault = if a.go_to { 0x07 } else { 0 };
            return;
        }
        if !previous.activate || self.activation == Activation::Reset {
            self.activated = true;
            self.activation = Activation::InProgress;
            self.activation_started = now;
            self.fault = 0;
            self.go_to = false;
        }
        if a.go_to {
            match self.activation {
                Activation::Completed if fault_info(self.fault).0 != FaultClass::Major => {
                    if fault_info(self.fault).0 == FaultClass::Priority {
                        self.fault = 0;
                    }
                    self.go_to = true;
                    self.requested = a.position;
                    self.object = ObjectDetection::Moving;
                }
                Activation::Completed => {}
                _ => self.fault = 0x05,
            }
        } else {
            self.go_to = false;
        }
    }

    fn status(&mut self, now: Timestamp) -> Status {
        self.tick(now);
        Status {
            activated: self.activated,
            go_to: self.go_to,
            activation: self.activation,
            object: if self.go_to {
                self.object
            } else {
                ObjectDetection::Moving
            },
            fault: self.fault,
            controller_fault: 0,
            requested_position: self.requested,
            position: self.position.round().clamp(0.0, 255.0) as u8,
            current: self.current,
        }
    }
}

/// The simulated gripper, shared by cloning: the servers hold one clone, tests another.
#[derive(Debug, Clone)]
pub struct RobotiqSim {
    core: Arc<Mutex<Core>>,
    clock: Arc<dyn Clock>,
}

impl RobotiqSim {
    /// A gripper, powered up but not activated, fingers at the open stop.
    pub fn new(settings: RobotiqSimSettings, clock: Arc<dyn Clock>) -> Self {
        let now = clock.now();
        let open = f64::from(settings.open_stop);
        RobotiqSim {
            core: Arc::new(Mutex::new(Core {
                settings,
                action_regs: [0; 3],
                action: ActionRequest::RESET,
                activated: false,
                go_to: false,
                activation: Activation::Reset,
                activation_started: now,
                object: ObjectDetection::Moving,
                fault: 0,
                requested: 0,
                position: open,
                current: 0,
                last_tick: now,
                silent: false,
                reply_delay: std::time::Duration::ZERO,
                object_at: None,
                requests: 0,
            })),
            clock,
        }
    }

    fn lock(&self) -> MutexGuard<'_, Core> {
        self.core.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The settings.
    pub fn settings(&self) -> RobotiqSimSettings {
        self.lock().settings.clone()
    }

    /// The status registers now.
    pub fn status(&self) -> Status {
        let now = self.clock.now();
        self.lock().status(now)
    }

    /// The last action request written.
    pub fn action(&self) -> ActionRequest {
        self.lock().action
    }

    /// Requests served so far (a silent request still counts).
    pub fn requests(&self) -> u64 {
        self.lock().requests
    }

    /// While set, requests are read but never answered.
    pub fn set_silent(&self, silent: bool) {
        self.lock().silent = silent;
    }

    /// Every reply is sent this late (real time); a delay longer than the client's timeout
    /// makes the reply arrive after the client gave up, as a slow bus does.
    pub fn set_reply_delay(&self, delay: std::time::Duration) {
        self.lock().reply_delay = delay;
    }

    fn reply_delay(&self) -> std::time::Duration {
        self.lock().reply_delay
    }

    /// Raises gFLT `code` now (0 clears). A major fault stops the fingers until a reset.
    pub fn inject_fault(&self, code: u8) {
        let now = self.clock.now();
        let mut c = self.lock();
        c.tick(now);
        c.fault = code & 0x0F;
    }

    /// Puts an object between the fingers at `count` (None removes it): a closing motion
    /// stops there with gOBJ = 2.
    pub fn place_object(&self, count: Option<u8>) {
        let now = self.clock.now();
        let mut c = self.lock();
        c.tick(now);
        c.object_at = count;
    }

    /// Whether a request should go unanswered; counts it.
    fn begin_request(&self) -> bool {
        let mut c = self.lock();
        c.requests += 1;
        !c.silent
    }

    fn write_registers(&self, offset: usize, words: &[u16]) {
        let now = self.clock.now();
        let mut c = self.lock();
        let mut regs = c.action_regs;
        for (slot, w) in regs.iter_mut().skip(offset).zip(words) {
            *slot = *w;
        }
        c.write_action(regs, now);
    }

    fn action_registers(&self) -> [u16; 3] {
        self.lock().action_regs
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use fastumi_core::SimClock;

    use super::*;

    #[test]
    fn activation_motion_object_and_faults_follow_the_manual() {
        let clock = SimClock::manual();
        let sim = RobotiqSim::new(RobotiqSimSettings::default(), Arc::new(clock.clone()));
        // Go-to before activation is refused with "activation must complete first".
        sim.write_registers(0, &ActionRequest::go_to(100, 255, 0).to_registers());
        assert_eq!(sim.status().activation, Activation::InProgress);
        assert_eq!(sim.status().fault, 0x05);
        clock.advance(Duration::from_secs_f64(1.01));
        assert_eq!(sim.status().activation, Activation::Completed);
        // Close at full speed: 227 counts in 0.567 s.
        sim.write_registers(0, &ActionRequest::go_to(255, 255, 100).to_registers());
        assert_eq!(sim.status().fault, 0);
        clock.advance(Duration::from_millis(100));
        let s = sim.status();
        assert_eq!(s.object, ObjectDetection::Moving);
        assert!(s.position > 3 && s.position < 230, "{s:?}");
        clock.advance(Duration::from_secs(1));
        let s = sim.status();
        assert_eq!((s.object, s.position), (ObjectDetection::AtRequest, 230));
        // Open, then close on an object at 120.
        sim.write_registers(0, &ActionRequest::go_to(0, 255, 100).to_registers());
        clock.advance(Duration::from_secs(1));
        sim.place_object(Some(120));
        sim.write_registers(0, &ActionRequest::go_to(255, 255, 100).to_registers());
        clock.advance(Duration::from_secs(1));
        let s = sim.status();
        assert_eq!(
            (s.object, s.position),
            (ObjectDetection::ContactClosing, 120)
        );
        // A major fault freezes motion; a reset clears it.
        sim.place_object(None);
        sim.inject_fault(0x0E);
        clock.advance(Duration::from_secs(1));
        assert_eq!(sim.status().position, 120);
        sim.write_registers(0, &ActionRequest::RESET.to_registers());
        let s = sim.status();
        assert_eq!(
            (s.fault, s.activation, s.activated),
            (0, Activation::Reset, false)
        );
    }
}
