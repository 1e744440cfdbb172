//! The two under-actuated systems of the lab and their analytic ("manufacturer") models.
//!
//! Conventions (DESIGN §3): `q = [q_active, q_passive]`; the pendulum angle `α = 0` is **upright**,
//! `α = ±π` hanging, positive counter-clockwise seen from the front; the potential energy is zero
//! hanging, `V = m_p g l_c (cos α + 1)`, so the upright energy is `E* = 2 m_p g l_c`.
//!
//! * [`furuta`]: Quanser QUBE-Servo 2 rotary pendulum, `q = [θ arm (rad), α pendulum (rad)]`.
//! * [`cartpole`]: Quanser IP02 cart with the long pendulum, `q = [x cart (m), α pendulum (rad)]`.
//!
//! Besides the two closed-form [`LagrangianModel`]s this module holds what both systems share:
//!
//! * [`FrictionParams`] — the per-joint friction law of the paper's eq. 4,
//!   `τ_f,i = −(τ_Cv + τ_Cs exp(−q̇_i²/ν)) sign(q̇_i) − d q̇_i`, viscous only by default;
//! * [`MotorModel`] — both rigs are driven by a DC motor through a voltage amplifier; with the armature
//!   inductance neglected (`L_m/R_m` is tens of µs, far below the 2 ms period) the generalised motor
//!   force on the active joint is affine in the voltage and the active joint's velocity,
//!   `F = a V − b q̇_a`: `a` is the stall force per volt and `b q̇_a` the back-EMF term, a viscous
//!   damping the motor adds on top of the mechanical friction;
//! * [`ActiveLimits`] — the software soft wall and the mechanical hard stop of the active joint;
//! * [`AnalyticModel`] — either system's model behind one type, a `LagrangianModel<2>` with its motor,
//!   limits and `E*`, for code that handles both systems (simulator, trial runner, emulator, session);
//! * [`CONTROL_RATE_HZ`], [`CONTROL_PERIOD_S`] — both rigs' 500 Hz control loop (`sim` re-exports them).
//!
//! Units of generalised quantities follow the joint: the Furuta's are revolute (rad, N·m), the cart's
//! first joint is prismatic (m, N).

pub mod cartpole;
pub mod furuta;

use crate::linalg::{Matrix, Vector};
use crate::math;
use crate::model::{ConfigTerms, LagrangianModel};
use alloc::format;
use serde::{Deserialize, Serialize};

pub use cartpole::{CartpoleModel, CartpoleParams};
pub use furuta::{FurutaModel, FurutaParams};

/// Gravitational acceleration used by both plants (m/s²).
pub const GRAVITY_M_S2: f64 = 9.81;

/// Which of the lab's systems.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum System {
    /// Quanser QUBE-Servo 2 rotary (Furuta) pendulum.
    #[default]
    Furuta,
    /// Quanser IP02 cart with the long pendulum.
    Cartpole,
}

impl System {
    /// Both systems, in a fixed order.
    pub const ALL: [System; 2] = [System::Furuta, System::Cartpole];

    /// Lower-case identifier used on the command line, in files and in URLs.
    pub const fn id(self) -> &'static str {
        match self {
            Self::Furuta => "furuta",
            Self::Cartpole => "cartpole",
        }
    }
    /// Human-readable name.
    pub const fn display_name(self) -> &'static str {
        match self {
            Self::Furuta => "Furuta pendulum (QUBE-Servo 2)",
            Self::Cartpole => "Cartpole (IP02)",
        }
    }
    /// Parse the identifier produced by [`id`](Self::id).
    pub fn from_id(s: &str) -> Option<Self> {
        match s {
            "furuta" => Some(Self::Furuta),
            "cartpole" => Some(Self::Cartpole),
            _ => None,
        }
    }
}

/// Moment of inertia of a slender uniform rod of `mass_kg` and `length_m` about its centre,
/// `m L² / 12` (kg·m²): what a link's inertia becomes when a user changes its mass or length.
pub fn rod_inertia_about_centre(mass_kg: f64, length_m: f64) -> f64 {
    mass_kg * length_m * length_m / 12.0
}

/// The rigs' control rate (Hz).
pub const CONTROL_RATE_HZ: f64 = 500.0;
/// The rigs' control period (s).
pub const CONTROL_PERIOD_S: f64 = 1.0 / CONTROL_RATE_HZ;

/// A plant parameter that is out of its physical range: the dotted field (`arm_friction.viscous`) and what.
pub type ParamError = crate::error::FieldError;

/// Check that `value` is finite and `> 0` (or `≥ 0` when `allow_zero`).
pub(crate) fn check_positive(field: &str, value: f64, allow_zero: bool) -> Result<(), ParamError> {
    let ok = value.is_finite() && (value > 0.0 || (allow_zero && value == 0.0));
    if ok {
        Ok(())
    } else {
        let want = if allow_zero { "a finite number ≥ 0" } else { "a finite number > 0" };
        Err(ParamError { field: field.into(), message: format!("must be {want}, got {value}") })
    }
}

/// Friction of one joint, the paper's eq. 4:
/// `τ_f = −(τ_Cv + τ_Cs exp(−q̇²/ν)) sign(q̇) − d q̇`.
///
/// `d` = [`viscous`](Self::viscous), `τ_Cv` = [`coulomb`](Self::coulomb) (the level the friction
/// falls to at speed), `τ_Cs` = [`stribeck`](Self::stribeck) (the extra friction near standstill, so
/// the breakaway level is `τ_Cv + τ_Cs`), `ν` = [`stribeck_nu`](Self::stribeck_nu) (the square of the
/// Stribeck velocity). The law is odd in `q̇` and dissipative (`q̇ τ_f ≤ 0`) for non-negative
/// coefficients. At exactly `q̇ = 0` it gives zero (`sign(0) = 0`): a velocity-only friction law cannot
/// hold a joint at rest — that is stiction, which only the realistic plant has.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionParams {
    /// Viscous coefficient `d` (N·m·s/rad for a revolute joint, N·s/m for the cart).
    pub viscous: f64,
    /// Coulomb level `τ_Cv` (N·m or N).
    pub coulomb: f64,
    /// Stribeck excess `τ_Cs` at standstill (N·m or N).
    pub stribeck: f64,
    /// Stribeck velocity scale `ν` in `exp(−q̇²/ν)` ((rad/s)² or (m/s)²); the Stribeck term is off when
    /// `ν ≤ 0`.
    pub stribeck_nu: f64,
}

impl Default for FrictionParams {
    fn default() -> Self {
        Self { viscous: 0.0, coulomb: 0.0, stribeck: 0.0, stribeck_nu: 0.01 }
    }
}

impl FrictionParams {
    /// Pure viscous friction `τ_f = −d q̇`.
    pub const fn viscous(d: f64) -> Self {
        Self { viscous: d, coulomb: 0.0, stribeck: 0.0, stribeck_nu: 0.01 }
    }

    /// No friction at all.
    pub const fn none() -> Self {
        Self::viscous(0.0)
    }

    /// The friction force at joint velocity `dq` (N·m or N).
    #[inline]
    pub fn force(&self, dq: f64) -> f64 {
        let mut f = -self.viscous * dq;
        if self.coulomb != 0.0 || self.stribeck != 0.0 {
            let stribeck =
                if self.stribeck_nu > 0.0 { self.stribeck * math::exp(-dq * dq / self.stribeck_nu) } else { 0.0 };
            f -= (self.coulomb + stribeck) * math::sign(dq);
        }
        f
    }

    /// Range check; `field` prefixes the field names in the error.
    pub fn validate(&self, field: &str) -> Result<(), ParamError> {
        check_positive(&format!("{field}.viscous"), self.viscous, true)?;
        check_positive(&format!("{field}.coulomb"), self.coulomb, true)?;
        check_positive(&format!("{field}.stribeck"), self.stribeck, true)?;
        if !self.stribeck_nu.is_finite() {
            return Err(ParamError { field: format!("{field}.stribeck_nu"), message: "must be finite".into() });
        }
        Ok(())
    }
}

/// The DC motor and amplifier of a rig as seen by the active joint: `F = a V − b q̇_a`.
///
/// `a` = [`force_per_volt`](Self::force_per_volt) is the stall force per volt and `b` =
/// [`back_emf_damping`](Self::back_emf_damping) the back-EMF damping, both referred to the active
/// joint (QUBE: `a = k_t/R_m`, `b = k_t k_m/R_m`; IP02: `a = η_g K_g η_m² K_t/(R_m r_mp)`,
/// `b = η_g K_g² η_m K_t K_m/(R_m r_mp²)`). The amplifier saturates at
/// ±[`voltage_limit_v`](Self::voltage_limit_v).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotorModel {
    /// Stall force per volt `a` (N·m/V or N/V).
    pub force_per_volt: f64,
    /// Back-EMF damping `b` (N·m·s/rad or N·s/m).
    pub back_emf_damping: f64,
    /// Amplifier saturation (V).
    pub voltage_limit_v: f64,
}

impl MotorModel {
    /// The amplifier's output for a command: clamped to ±limit; NaN or infinite commands give 0 V.
    #[inline]
    pub fn clamp_voltage(&self, voltage_v: f64) -> f64 {
        if voltage_v.is_finite() {
            let lim = self.voltage_limit_v.abs();
            voltage_v.clamp(-lim, lim)
        } else {
            0.0
        }
    }

    /// Generalised motor force `a V − b q̇_a` at voltage `voltage_v` (not clamped) and active-joint
    /// velocity `active_velocity`.
    #[inline]
    pub fn force(&self, voltage_v: f64, active_velocity: f64) -> f64 {
        self.force_per_volt * voltage_v - self.back_emf_damping * active_velocity
    }

    /// The force the amplifier and motor actually produce for a command: [`force`](Self::force) of
    /// the [clamped](Self::clamp_voltage) voltage.
    #[inline]
    pub fn applied_force(&self, command_v: f64, active_velocity: f64) -> f64 {
        self.force(self.clamp_voltage(command_v), active_velocity)
    }

    /// The voltage that produces force `force` at active velocity `active_velocity` (inverse of
    /// [`force`](Self::force), not clamped; a controller clamps afterwards).
    #[inline]
    pub fn voltage_for_force(&self, force: f64, active_velocity: f64) -> f64 {
        // A motor with no torque constant (a plant parameter a user may set to 0) produces no force
        // whatever the voltage: 0 V, not an infinite command.
        if self.force_per_volt == 0.0 {
            return 0.0;
        }
        (force + self.back_emf_damping * active_velocity) / self.force_per_volt
    }

    /// The generalised motor force vector `[F, 0]` of a 2-DoF `[active, passive]` system.
    #[inline]
    pub fn generalised_force(&self, voltage_v: f64, dq: &Vector<2>) -> Vector<2> {
        [self.force(voltage_v, dq[0]), 0.0]
    }
}

/// Limits of the active joint (rad for the QUBE arm, m for the IP02 cart), symmetric about zero.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActiveLimits {
    /// Software soft wall: the safety layer keeps commands from driving the joint beyond ±this.
    pub soft: f64,
    /// Mechanical hard stop / track end at ±this; the realistic plant simulates contact there.
    pub hard: f64,
}

/// Either system's analytic model behind one type (a [`LagrangianModel<2>`] with its motor, limits
/// and upright energy).
///
/// Serialised adjacently tagged: `{"system": "furuta", "params": { …FurutaParams… }}`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "system", content = "params", rename_all = "lowercase")]
pub enum AnalyticModel {
    /// The QUBE-Servo 2 Furuta pendulum.
    Furuta(FurutaModel),
    /// The IP02 cart with the long pendulum.
    Cartpole(CartpoleModel),
}

impl Default for AnalyticModel {
    fn default() -> Self {
        Self::default_for(System::Furuta)
    }
}

impl AnalyticModel {
    /// The model with the lab's default parameters (DESIGN §4).
    pub fn default_for(system: System) -> Self {
        match system {
            System::Furuta => Self::Furuta(FurutaModel::default()),
            System::Cartpole => Self::Cartpole(CartpoleModel::default()),
        }
    }
    /// Which system this is.
    pub fn system(&self) -> System {
        match self {
            Self::Furuta(_) => System::Furuta,
            Self::Cartpole(_) => System::Cartpole,
        }
    }
    /// The motor and amplifier, volts ↔ generalised force on the active joint.
    pub fn motor(&self) -> MotorModel {
        match self {
            Self::Furuta(m) => m.params.motor(),
            Self::Cartpole(m) => m.params.motor(),
        }
    }
    /// The friction law of each joint `[active, passive]`.
    pub fn friction_params(&self) -> [FrictionParams; 2] {
        match self {
            Self::Furuta(m) => [m.params.arm_friction, m.params.pendulum_friction],
            Self::Cartpole(m) => [m.params.cart_friction, m.params.pendulum_friction],
        }
    }
    /// Replace the friction laws `[active, passive]`.
    pub fn set_friction_params(&mut self, friction: [FrictionParams; 2]) {
        match self {
            Self::Furuta(m) => [m.params.arm_friction, m.params.pendulum_friction] = friction,
            Self::Cartpole(m) => [m.params.cart_friction, m.params.pendulum_friction] = friction,
        }
    }
    /// Soft wall and hard stop of the active joint.
    pub fn active_limits(&self) -> ActiveLimits {
        match self {
            Self::Furuta(m) => ActiveLimits { soft: m.params.arm_soft_limit_rad, hard: m.params.arm_hard_stop_rad },
            Self::Cartpole(m) => ActiveLimits { soft: m.params.cart_soft_limit_m, hard: m.params.track_half_length_m },
        }
    }
    /// Motor current (A) at motor voltage `voltage_v` and active-joint velocity `dq0`, closed circuit:
    /// `(V − k_m θ̇)/R_m` on the QUBE, `(η_m V − K_g k_m ẋ/r_mp)/R_m` on the IP02 (what a rig's current
    /// sense reads; the emulator and the HIL test double report it).
    pub fn motor_current_a(&self, voltage_v: f64, dq0: f64) -> f64 {
        match self {
            Self::Furuta(m) => {
                let p = &m.params;
                (voltage_v - p.motor_back_emf_constant * dq0) / p.motor_resistance_ohm
            }
            Self::Cartpole(m) => {
                let p = &m.params;
                (p.motor_efficiency * voltage_v - p.gear_ratio * p.motor_back_emf_constant * dq0 / p.pinion_radius_m)
                    / p.motor_resistance_ohm
            }
        }
    }

    /// Energy of the pendulum at rest upright, `E* = V(upright) = 2 m_p g l_c` (J).
    pub fn upright_energy_j(&self) -> f64 {
        match self {
            Self::Furuta(m) => m.params.upright_energy_j(),
            Self::Cartpole(m) => m.params.upright_energy_j(),
        }
    }
    /// Range check of every parameter; the error names the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        match self {
            Self::Furuta(m) => m.params.validate(),
            Self::Cartpole(m) => m.params.validate(),
        }
    }
}

impl LagrangianModel<2> for AnalyticModel {
    #[inline]
    fn config_terms(&self, q: &Vector<2>) -> ConfigTerms<2> {
        match self {
            Self::Furuta(m) => m.config_terms(q),
            Self::Cartpole(m) => m.config_terms(q),
        }
    }
    #[inline]
    fn friction(&self, q: &Vector<2>, dq: &Vector<2>) -> Vector<2> {
        match self {
            Self::Furuta(m) => m.friction(q, dq),
            Self::Cartpole(m) => m.friction(q, dq),
        }
    }
    #[inline]
    fn mass_matrix(&self, q: &Vector<2>) -> Matrix<2> {
        match self {
            Self::Furuta(m) => m.mass_matrix(q),
            Self::Cartpole(m) => m.mass_matrix(q),
        }
    }
    #[inline]
    fn potential_energy(&self, q: &Vector<2>) -> f64 {
        match self {
            Self::Furuta(m) => m.potential_energy(q),
            Self::Cartpole(m) => m.potential_energy(q),
        }
    }
}
