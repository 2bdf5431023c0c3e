//! The algorithm's system state (stream channel 1, frame type 8) and what it means for
//! [`Confidence`].
//!
//! The MINI reports no confidence, covariance or tracking-lost flag; this state is the only
//! thing it says about its own tracking. Running maps to High, everything else (ready =
//! algorithm stopped, initializing, an unknown value) to Failed, so the quality checks
//! exclude those poses and refill them.

use fastumi_core::Confidence;

/// The vendor's status values (`vio_sdk.h`; the MINI's header keeps 0, 7 and 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SystemStatus {
    /// 0: the algorithm is not running.
    Ready,
    /// 1, 3, 5, 7: an algorithm is initializing (7 is stereo3, the MINI's).
    Initializing(u8),
    /// 2, 4, 6, 8: an algorithm is running (8 is stereo3, the MINI's).
    Running(u8),
    /// Anything else.
    Unknown(u8),
}

/// Status byte of stereo3 initializing.
pub const STEREO3_INITIALIZING: u8 = 7;
/// Status byte of stereo3 running.
pub const STEREO3_RUNNING: u8 = 8;
/// The algorithm number the MINI's HTTP endpoints take (`/Algorithm/enable/4`: stereo3).
pub const STEREO3_ALGORITHM: u8 = 4;

impl SystemStatus {
    /// From the status byte.
    pub fn from_byte(b: u8) -> Self {
        match b {
            0 => SystemStatus::Ready,
            1 | 3 | 5 | 7 => SystemStatus::Initializing(b),
            2 | 4 | 6 | 8 => SystemStatus::Running(b),
            _ => SystemStatus::Unknown(b),
        }
    }

    /// The status byte.
    pub fn byte(self) -> u8 {
        match self {
            SystemStatus::Ready => 0,
            SystemStatus::Initializing(b) | SystemStatus::Running(b) | SystemStatus::Unknown(b) => {
                b
            }
        }
    }

    /// The vendor's name of the state.
    pub fn name(self) -> &'static str {
        match self.byte() {
            0 => "ready",
            1 => "stereo1_initializing",
            2 => "stereo1_running",
            3 => "stereo2_initializing",
            4 => "stereo2_running",
            5 => "mono1_initializing",
            6 => "mono1_running",
            7 => "stereo3_initializing",
            8 => "stereo3_running",
            _ => "unknown",
        }
    }

    /// The confidence a pose reported in this state gets.
    pub fn confidence(self) -> Confidence {
        match self {
            SystemStatus::Running(_) => Confidence::High,
            SystemStatus::Ready | SystemStatus::Initializing(_) | SystemStatus::Unknown(_) => {
                Confidence::Failed
            }
        }
    }
}

impl std::fmt::Display for SystemStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({})", self.byte(), self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_is_high_and_everything_else_failed() {
        assert_eq!(SystemStatus::from_byte(8).confidence(), Confidence::High);
        assert_eq!(SystemStatus::from_byte(7).confidence(), Confidence::Failed);
        assert_eq!(SystemStatus::from_byte(0).confidence(), Confidence::Failed);
        assert_eq!(
            SystemStatus::from_byte(200).confidence(),
            Confidence::Failed
        );
        assert_eq!(
            SystemStatus::from_byte(7).to_string(),
            "7 (stereo3_initializing)"
        );
        for b in 0..=255u8 {
            assert_eq!(SystemStatus::from_byte(b).byte(), b);
        }
    }
}
