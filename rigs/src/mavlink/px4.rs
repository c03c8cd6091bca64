//! PX4's flight modes as MAVLink carries them: HEARTBEAT's `custom_mode` holds the main mode in
//! bits 16-23 and the sub mode in bits 24-31 (PX4's `px4_custom_mode.h`); MAV_CMD_DO_SET_MODE
//! takes `MAV_MODE_FLAG_CUSTOM_MODE_ENABLED` in param1, the main mode in param2 and the sub mode
//! in param3.

/// A PX4 flight mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Px4Mode {
    /// Main mode (1 manual, 2 altitude, 3 position, 4 auto, 5 acro, 6 offboard, 7 stabilized).
    pub main: u8,
    /// Sub mode (with auto: 2 takeoff, 3 loiter/hold, 4 mission, 5 RTL, 6 land).
    pub sub: u8,
}

impl Px4Mode {
    /// Manual.
    pub const MANUAL: Px4Mode = Px4Mode { main: 1, sub: 0 };
    /// Position control (the pilot's usual mode).
    pub const POSITION: Px4Mode = Px4Mode { main: 3, sub: 0 };
    /// Offboard.
    pub const OFFBOARD: Px4Mode = Px4Mode { main: 6, sub: 0 };
    /// Hold (auto loiter): where an offboard failsafe or a hand-back ends.
    pub const HOLD: Px4Mode = Px4Mode { main: 4, sub: 3 };

    /// From HEARTBEAT's `custom_mode`.
    pub fn from_custom_mode(custom_mode: u32) -> Self {
        Px4Mode {
            main: ((custom_mode >> 16) & 0xff) as u8,
            sub: ((custom_mode >> 24) & 0xff) as u8,
        }
    }

    /// As HEARTBEAT's `custom_mode`.
    pub fn custom_mode(self) -> u32 {
        (u32::from(self.main) << 16) | (u32::from(self.sub) << 24)
    }

    /// Whether the vehicle holds its position by itself in this mode (position, hold, mission,
    /// offboard): a mode an escape may hand back to.
    pub fn holds_position(self) -> bool {
        matches!(self.main, 3 | 4 | 6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_mode_round_trips() {
        assert_eq!(Px4Mode::OFFBOARD.custom_mode(), 0x0006_0000);
        assert_eq!(Px4Mode::HOLD.custom_mode(), 0x0304_0000);
        for m in [
            Px4Mode::MANUAL,
            Px4Mode::POSITION,
            Px4Mode::OFFBOARD,
            Px4Mode::HOLD,
        ] {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), m);
        }
        assert!(!Px4Mode::MANUAL.holds_position());
    }
}
