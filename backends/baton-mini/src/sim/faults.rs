//! The faults the simulator can inject, and their pending state.

use std::collections::VecDeque;

use fastumi_core::Timestamp;
use fastumi_sdk::sim::SimRng;

use crate::protocol::odom::FRAME_LEN;

/// A fault to inject into a running [`super::MiniSimulator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MiniFault {
    /// The next N fast-odometry frames carry a wrong checksum.
    BadChecksum(u32),
    /// The next N fast-odometry frames end with a wrong trailer.
    BadTrailer(u32),
    /// N random bytes go out before the next fast-odometry frame.
    Garbage(usize),
    /// Pose data and status reports stop for this long (s); the sockets stay open.
    Stall(f64),
    /// Every data connection (fast odometry, stream, heartbeat) is closed.
    Disconnect,
    /// The status drops to 7 (stereo3_initializing) for this long (s), then back to 8.
    Initializing(f64),
    /// Every later pose is displaced this far along X (m): a relocalization jump.
    PoseJump(f64),
    /// The next N fast-odometry frames repeat the previous timestamp.
    RepeatTimestamp(u32),
    /// The next N PUT requests are answered with this `errCode`.
    HttpErrCode(u32, i64),
    /// The next N requests are answered with this HTTP status.
    HttpStatus(u32, u16),
    /// The next N requests are answered with bytes that are not HTTP.
    HttpGarbage(u32),
    /// The next N requests get no answer.
    HttpSilent(u32),
    /// Heartbeats go unanswered (`true`) or are answered again (`false`).
    HeartbeatSilent(bool),
}

impl MiniFault {
    /// Parses `kind[:arg[:arg]]`, the `fastumi sim mini --fault` syntax: `bad-checksum:N`,
    /// `bad-trailer:N`, `garbage:BYTES`, `stall:S`, `disconnect`, `initializing:S`,
    /// `jump:M`, `repeat-timestamp:N`, `http-errcode:N:CODE`, `http-status:N:STATUS`,
    /// `http-garbage:N`, `http-silent:N`, `heartbeat-silent`, `heartbeat-resume`.
    pub fn parse(spec: &str) -> Result<Self, String> {
        let mut parts = spec.split(':');
        let kind = parts.next().unwrap_or("");
        let args: Vec<&str> = parts.collect();
        fn num<T: std::str::FromStr>(
            spec: &str,
            a: Option<&&str>,
            what: &str,
        ) -> Result<T, String> {
            a.ok_or_else(|| format!("fault {spec:?} needs {what}"))?
                .parse()
                .map_err(|_| format!("fault {spec:?}: {what} is not a number"))
        }
        fn secs(spec: &str, a: Option<&&str>) -> Result<f64, String> {
            let s: f64 = num(spec, a, "a duration in seconds")?;
            if s.is_finite() && s >= 0.0 {
                Ok(s)
            } else {
                Err(format!("fault {spec:?}: the duration must be >= 0"))
            }
        }
        Ok(match kind {
            "bad-checksum" => MiniFault::BadChecksum(num(spec, args.first(), "a frame count")?),
            "bad-trailer" => MiniFault::BadTrailer(num(spec, args.first(), "a frame count")?),
            "garbage" => MiniFault::Garbage(num(spec, args.first(), "a byte count")?),
            "stall" => MiniFault::Stall(secs(spec, args.first())?),
            "disconnect" => MiniFault::Disconnect,
            "initializing" => MiniFault::Initializing(secs(spec, args.first())?),
            "jump" => {
                let m: f64 = num(spec, args.first(), "a distance in metres")?;
                if !m.is_finite() {
                    return Err(format!("fault {spec:?}: the distance must be finite"));
                }
                MiniFault::PoseJump(m)
            }
            "repeat-timestamp" => {
                MiniFault::RepeatTimestamp(num(spec, args.first(), "a frame count")?)
            }
            "http-errcode" => MiniFault::HttpErrCode(
                num(spec, args.first(), "a request count")?,
                num(spec, args.get(1), "an errCode")?,
            ),
            "http-status" => MiniFault::HttpStatus(
                num(spec, args.first(), "a request count")?,
                num(spec, args.get(1), "an HTTP status")?,
            ),
            "http-garbage" => MiniFault::HttpGarbage(num(spec, args.first(), "a request count")?),
            "http-silent" => MiniFault::HttpSilent(num(spec, args.first(), "a request count")?),
            "heartbeat-silent" => MiniFault::HeartbeatSilent(true),
            "heartbeat-resume" => MiniFault::HeartbeatSilent(false),
            other => {
                return Err(format!(
                    "unknown fault {other:?} (see `fastumi sim mini --help`)"
                ));
            }
        })
    }
}

/// How the next HTTP request is answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum HttpFault {
    ErrCode(i64),
    Status(u16),
    Garbage,
    Silent,
}

/// Faults waiting to take effect.
#[derive(Debug, Default)]
pub(super) struct Pending {
    pub bad_checksum: u32,
    pub bad_trailer: u32,
    pub garbage: usize,
    pub stall_for: Option<f64>,
    pub stall_until: Option<Timestamp>,
    pub initializing_for: Option<f64>,
    pub jump_m: f64,
    pub repeat_timestamp: u32,
    pub http: VecDeque<HttpFault>,
    pub heartbeat_silent: bool,
}

impl Pending {
    pub fn apply(&mut self, f: MiniFault) {
        let queue = |q: &mut VecDeque<HttpFault>, n: u32, f: HttpFault| {
            q.extend(std::iter::repeat_n(f, n as usize));
        };
        match f {
            MiniFault::BadChecksum(n) => self.bad_checksum += n,
            MiniFault::BadTrailer(n) => self.bad_trailer += n,
            MiniFault::Garbage(n) => self.garbage += n,
            MiniFault::Stall(s) => self.stall_for = Some(s),
            MiniFault::Disconnect => {}
            MiniFault::Initializing(s) => self.initializing_for = Some(s),
            MiniFault::PoseJump(m) => self.jump_m += m,
            MiniFault::RepeatTimestamp(n) => self.repeat_timestamp += n,
            MiniFault::HttpErrCode(n, c) => queue(&mut self.http, n, HttpFault::ErrCode(c)),
            MiniFault::HttpStatus(n, s) => queue(&mut self.http, n, HttpFault::Status(s)),
            MiniFault::HttpGarbage(n) => queue(&mut self.http, n, HttpFault::Garbage),
            MiniFault::HttpSilent(n) => queue(&mut self.http, n, HttpFault::Silent),
            MiniFault::HeartbeatSilent(on) => self.heartbeat_silent = on,
        }
    }

    /// Spoils a frame about to be sent, if a checksum or trailer fault is pending.
    pub fn corrupt(&mut self, frame: &mut [u8; FRAME_LEN]) {
        if self.bad_checksum > 0 {
            self.bad_checksum -= 1;
            frame[62] = frame[62].wrapping_add(1);
        } else if self.bad_trailer > 0 {
            self.bad_trailer -= 1;
            frame[64] = 0x00;
        }
    }

    /// The garbage to send before the next frame (never a header, so the count of skipped
    /// bytes is exact).
    pub fn take_garbage(&mut self, rng: &mut SimRng) -> Vec<u8> {
        let n = std::mem::take(&mut self.garbage);
        (0..n)
            .map(|_| {
                let b = rng.next_u64() as u8;
                if b == 0x66 { 0x65 } else { b }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_specs_parse_and_bad_ones_say_why() {
        assert_eq!(MiniFault::parse("garbage:100"), Ok(MiniFault::Garbage(100)));
        assert_eq!(MiniFault::parse("stall:1.5"), Ok(MiniFault::Stall(1.5)));
        assert_eq!(
            MiniFault::parse("http-errcode:2:500"),
            Ok(MiniFault::HttpErrCode(2, 500))
        );
        assert_eq!(MiniFault::parse("disconnect"), Ok(MiniFault::Disconnect));
        let e = MiniFault::parse("stall").unwrap_err();
        assert!(e.contains("duration"), "{e}");
        let e = MiniFault::parse("stall:-1").unwrap_err();
        assert!(e.contains(">= 0"), "{e}");
        let e = MiniFault::parse("melt").unwrap_err();
        assert!(e.contains("unknown fault"), "{e}");
    }
}
