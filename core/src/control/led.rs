//! The status LED's colour for each phase of a run: one table for the rig (the Command frame's LED
//! bytes) and the page's drawing of the QUBE-Servo 2's LED strip, so both show the same thing.

/// What the controller is doing, as the LED shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LedPhase {
    /// Amplifier off: before a run, after it, or stopped by a fault.
    Idle,
    /// A calibration or identification move before the run.
    Calibrating,
    /// Energy swing-up.
    SwingUp,
    /// Balancing the upright pendulum.
    Balance,
}

impl LedPhase {
    /// The phase of a running controller.
    pub const fn of_run(balancing: bool) -> Self {
        if balancing {
            Self::Balance
        } else {
            Self::SwingUp
        }
    }

    /// The commanded colour, 0–255 per channel (dim: the QUBE's LEDs are bright at a tenth of full
    /// scale): idle blue, calibration amber, swing-up cyan-blue, balance green.
    pub const fn rgb(self) -> [u8; 3] {
        match self {
            Self::Idle => [0, 0, 40],
            Self::Calibrating => [40, 30, 0],
            Self::SwingUp => [0, 20, 60],
            Self::Balance => [0, 60, 0],
        }
    }
}
