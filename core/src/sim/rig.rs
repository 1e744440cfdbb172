//! The `rig` plant's departures from the published analytic model: what a physical QUBE-Servo 2 or
//! IP02 has that the manufacturer's model leaves out.
//!
//! The `rig` plant is the realistic plant ([`Realism`](super::Realism): stiction, cable spring, stops,
//! motor noise, quantised encoders, the one-period actuation delay) plus the effects of
//! [`RigEffects`], each a named parameter with a representative magnitude from a datasheet, Quanser's
//! scripts and manuals, or a stated estimate (`docs/rig-plant.md` and its sources,
//! `docs/rig-plant-sources.md`). A magnitude of 0 switches an effect off; [`RigEffect`] names each one
//! for the ablations and the page's toggles.
//!
//! | effect | QUBE-Servo 2 (Furuta) | IP02 (Cartpole) |
//! |---|---|---|
//! | [`Inertia`](RigEffect::Inertia) | the pendulum's own `J_p sin²α` in `H_θθ`; rotor + hub on the arm | (the nominal model already carries the rotor; nothing published beyond it) |
//! | [`Tolerances`](RigEffect::Tolerances) | masses, lengths, inertias, `k_t = k_m`, `R_m` within tolerance, drawn once per unit | the same, and `J_m` |
//! | [`Amplifier`](RigEffect::Amplifier) | PWM dead band; current limit | current limit (the VoltPAQ is linear: no dead band) |
//! | [`AsymmetricCoulomb`](RigEffect::AsymmetricCoulomb) | the arm's stiction differs by direction | the rack's |
//! | [`Ripple`](RigEffect::Ripple) | brush commutation ripple on the arm | gear-mesh ripple at the rack pitch |
//! | [`PreSliding`](RigEffect::PreSliding) | Dahl bristle on the arm: sticking as a stiff spring, hysteresis at reversals | the same on the cart |
//! | [`Tilt`](RigEffect::Tilt) | base tilt: a `θ`-dependent gravity torque on the arm | track tilt: a constant force on the cart |
//! | [`EncoderOffset`](RigEffect::EncoderOffset) | zero offsets of both encoders, drawn once per unit | the same |
//! | [`Latency`](RigEffect::Latency) | a command late by a second period with a probability | the same |
//! | [`NominalLabels`](RigEffect::NominalLabels) | the recorded motor force from the commanded voltage through the nominal constants | the same |
//!
//! ## Per-unit draws
//!
//! A physical unit has one set of parameter errors, one tilt and one pair of encoder offsets for every
//! trial run on it. [`RigUnit::draw`] makes them from [`RigEffects::unit_seed`] alone (never from a
//! trial's seed): uniform within each tolerance band, from `Rng::stream(unit_seed, UNIT_STREAM)` in a
//! fixed order, so a unit seed gives the same rig natively and in wasm.
//!
//! ## Closed forms (each pinned by a test in `core/tests/mechanics/rig_effects.rs`)
//!
//! * dead band `d`: `V_out = sign(V) max(|V| − d, 0)`;
//! * current limit `I_max`: the motor force scaled by `min(1, I_max/|i|)` with the closed-circuit current `i`;
//! * asymmetric Coulomb `a`: the stiction force times `1 + a` moving positive, `1 − a` moving negative;
//! * ripple: `τ_r = −A sin(2π q_a / P)` on the active joint;
//! * Dahl pre-sliding with stiffness `σ₀` and level `F`: a bristle state `s ∈ [−1, 1]` replaces the
//!   stiction's `tanh(q̇/v_ε)`; over a displacement `Δq` it relaxes exactly as
//!   `s' = σ + (s − σ) exp(−σ₀ |Δq| / F)`, `σ = sign Δq` (rate-independent hysteresis; at rest the
//!   bristle holds like a spring of stiffness `σ₀`);
//! * tilt `β` toward azimuth `φ` (Furuta): `V_tilt = −(m_p L_r + ½ m_r L_r) g sin β cos(θ − φ)`;
//!   (Cartpole) `V_tilt = s (M_c + m_p) g sin β x` with the slope's sign `s`;
//! * encoder offsets `e`: every measured position reads `q + e`;
//! * latency `p`: each command reaches the bridge one period late with probability `p` (then the
//!   previous command drives one more period).

use super::plant::StictionParams;
use crate::linalg::{Matrix, Vector};
use crate::math;
use crate::model::{ConfigTerms, LagrangianModel, State};
use crate::rng::Rng;
use crate::systems::{AnalyticModel, MotorModel, ParamError, System};
use alloc::string::String;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

/// Sub-stream of [`RigEffects::unit_seed`] the per-unit draws come from.
pub const UNIT_STREAM: u64 = 0x7269_675f_756e; // ASCII "rig_un"
/// Sub-stream of the plant's seed the late-command draws come from.
pub const LATENCY_STREAM: u64 = 0x7269_675f_6c61; // ASCII "rig_la"

/// One effect of the `rig` plant, for the ablations and the page's toggles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RigEffect {
    /// Inertia the nominal model leaves out.
    Inertia,
    /// Parameter errors within manufacturing tolerance.
    Tolerances,
    /// The amplifier's dead band and current limit.
    Amplifier,
    /// Coulomb friction that differs by direction.
    AsymmetricCoulomb,
    /// Position-dependent friction ripple.
    Ripple,
    /// Pre-sliding (Dahl bristle) friction.
    PreSliding,
    /// Base / track tilt.
    Tilt,
    /// Encoder zero offsets.
    EncoderOffset,
    /// Latency varying between one and two periods.
    Latency,
    /// Motor-force labels from the commanded voltage and the nominal constants.
    NominalLabels,
}

impl RigEffect {
    /// Every effect, in the order of the tables.
    pub const ALL: [Self; 10] = [
        Self::Inertia,
        Self::Tolerances,
        Self::Amplifier,
        Self::AsymmetricCoulomb,
        Self::Ripple,
        Self::PreSliding,
        Self::Tilt,
        Self::EncoderOffset,
        Self::Latency,
        Self::NominalLabels,
    ];

    /// Identifier on the command line, in files and in the page.
    pub const fn id(self) -> &'static str {
        match self {
            Self::Inertia => "inertia",
            Self::Tolerances => "tolerances",
            Self::Amplifier => "amplifier",
            Self::AsymmetricCoulomb => "asymmetric_coulomb",
            Self::Ripple => "ripple",
            Self::PreSliding => "pre_sliding",
            Self::Tilt => "tilt",
            Self::EncoderOffset => "encoder_offset",
            Self::Latency => "latency",
            Self::NominalLabels => "nominal_labels",
        }
    }

    /// Parse [`id`](Self::id).
    pub fn from_id(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.id() == s)
    }

    /// A short human-readable name.
    pub const fn display_name(self) -> &'static str {
        match self {
            Self::Inertia => "unmodelled inertia",
            Self::Tolerances => "parameter tolerances",
            Self::Amplifier => "amplifier dead band / current limit",
            Self::AsymmetricCoulomb => "asymmetric Coulomb friction",
            Self::Ripple => "friction ripple",
            Self::PreSliding => "pre-sliding friction",
            Self::Tilt => "base tilt",
            Self::EncoderOffset => "encoder zero offsets",
            Self::Latency => "variable latency",
            Self::NominalLabels => "labels from the commanded voltage",
        }
    }

    /// What the effect does to the plant, in a phrase (the page's tooltips put the magnitude after it,
    /// [`RigEffects::magnitude`]).
    pub const fn what(self) -> &'static str {
        match self {
            Self::Inertia => "inertia the published model leaves out",
            Self::Tolerances => {
                "the unit's masses, lengths, inertias and motor constants off within their tolerances, drawn once per unit"
            }
            Self::Amplifier => "the amplifier passes nothing below its dead band and limits the motor current",
            Self::AsymmetricCoulomb => "Coulomb friction stronger in one direction than the other",
            Self::Ripple => "friction that varies with the active joint's position",
            Self::PreSliding => "sticking acts as a stiff spring (Dahl bristle), with hysteresis at reversals",
            Self::Tilt => "gravity pulls the arm or the cart: the base or the track is not level",
            Self::EncoderOffset => "both encoders' zeros off, drawn once per unit",
            Self::Latency => "a command now and then reaches the motor one period (2 ms) late",
            Self::NominalLabels => {
                "the recorded motor force comes from the commanded voltage through the nominal motor constants, as on a real rig"
            }
        }
    }

    /// Why the effect is not part of `system`'s committed rig ([`RigEffects::for_system`]), or `None`
    /// when it is.
    pub const fn absent_because(self, system: System) -> Option<&'static str> {
        match (self, system) {
            (Self::Inertia, System::Cartpole) => Some(
                "not on the IP02: its published model already carries the rotor, and nothing is published beyond it",
            ),
            _ => None,
        }
    }
}

/// Half-widths of the uniform parameter errors of one unit (relative: 0.03 = ±3 %).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tolerances {
    /// Masses (arm, pendulum, cart).
    pub mass: f64,
    /// Lengths (arm, pendulum, centre of mass).
    pub length: f64,
    /// Moments of inertia beyond what the masses and lengths imply (`J_p`, `J_m`).
    pub inertia: f64,
    /// Motor torque constant `k_t` (the back-EMF constant `k_m` follows it: the same constant in SI).
    pub torque_constant: f64,
    /// Motor resistance `R_m`.
    pub resistance: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self::none()
    }
}

impl Tolerances {
    /// No parameter error.
    pub const fn none() -> Self {
        Self { mass: 0.0, length: 0.0, inertia: 0.0, torque_constant: 0.0, resistance: 0.0 }
    }

    fn is_none(&self) -> bool {
        *self == Self::none()
    }
}

/// What the `rig` plant adds to the realistic plant (module docs). A magnitude of 0 (or `false`)
/// switches that effect off.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigEffects {
    /// Which physical unit: the seed of the per-unit draws ([`RigUnit::draw`]).
    pub unit_seed: u64,
    /// Furuta: coefficient of the pendulum's `J sin²α` term in `H_θθ` (kg·m²).
    pub pendulum_spin_inertia_kg_m2: f64,
    /// Inertia on the active joint the nominal model leaves out: the QUBE's rotor and hub (kg·m²);
    /// for the IP02 an equivalent mass at the cart (kg).
    pub active_extra_inertia: f64,
    /// Parameter errors of the unit.
    pub tolerances: Tolerances,
    /// Amplifier dead band `d` (V).
    pub deadband_v: f64,
    /// Amplifier current limit `I_max` (A); 0 = none.
    pub current_limit_a: f64,
    /// Asymmetry `a` of each joint's stiction `[active, passive]`: `1 + a` positive, `1 − a` negative.
    pub coulomb_asymmetry: [f64; 2],
    /// Amplitude `A` of the active joint's position-dependent friction ripple (N·m or N).
    pub ripple_amplitude: f64,
    /// Period `P` of the ripple in the active joint's position (rad or m).
    pub ripple_period: f64,
    /// Dahl bristle stiffness `σ₀` per joint (N·m/rad or N/m); 0 = the realistic plant's regularised
    /// stiction.
    pub bristle_stiffness: [f64; 2],
    /// Tilt `β` of the base (Furuta) or the track (Cartpole) (rad); its direction is drawn per unit.
    pub tilt_rad: f64,
    /// Half-widths of the per-unit encoder zero offsets `[active, passive]` (rad or m).
    pub encoder_offset: [f64; 2],
    /// Probability that a command reaches the bridge a period late.
    pub late_probability: f64,
    /// Record the motor force from the commanded voltage through the nominal constants (as a real rig
    /// must), not from the simulator's truth.
    pub nominal_labels: bool,
}

impl Default for RigEffects {
    fn default() -> Self {
        Self::none()
    }
}

impl RigEffects {
    /// No effect: the `rig` plant is then the realistic plant.
    pub const fn none() -> Self {
        Self {
            unit_seed: 0,
            pendulum_spin_inertia_kg_m2: 0.0,
            active_extra_inertia: 0.0,
            tolerances: Tolerances::none(),
            deadband_v: 0.0,
            current_limit_a: 0.0,
            coulomb_asymmetry: [0.0; 2],
            ripple_amplitude: 0.0,
            ripple_period: 1.0,
            bristle_stiffness: [0.0; 2],
            tilt_rad: 0.0,
            encoder_offset: [0.0; 2],
            late_probability: 0.0,
            nominal_labels: false,
        }
    }

    /// True when no effect is on and the unit seed is 0 (the value of every non-`rig` plant).
    pub fn is_off(&self) -> bool {
        *self == Self::none()
    }

    /// The committed `rig` configuration of a system (`docs/rig-plant.md` gives every value's source
    /// or says it is an estimate; fixed before the first Table I run on it).
    pub fn for_system(system: System) -> Self {
        match system {
            System::Furuta => Self {
                unit_seed: 0,
                // J_p = m_p L_p²/12 (Cazzolato & Prime's structure; furuta.rs leaves the term out).
                pendulum_spin_inertia_kg_m2: 3.33e-5,
                // Rotor 4.0e-6 + module hub 0.6e-6 (QUBE-Servo 2 user manual, as transcribed).
                active_extra_inertia: 4.6e-6,
                tolerances: Tolerances {
                    mass: 0.03,
                    length: 0.01,
                    inertia: 0.05,
                    torque_constant: 0.12,
                    resistance: 0.12,
                },
                deadband_v: 0.3,
                current_limit_a: 2.0,
                coulomb_asymmetry: [0.2, 0.0],
                ripple_amplitude: 1e-4,
                ripple_period: core::f64::consts::TAU / 7.0,
                bristle_stiffness: [5.0, 0.0],
                tilt_rad: 0.0131,
                encoder_offset: [6.1e-3, 2.8e-3],
                late_probability: 0.03,
                nominal_labels: true,
            },
            System::Cartpole => Self {
                unit_seed: 0,
                pendulum_spin_inertia_kg_m2: 0.0,
                active_extra_inertia: 0.0,
                tolerances: Tolerances {
                    mass: 0.03,
                    length: 0.01,
                    inertia: 0.10,
                    torque_constant: 0.12,
                    resistance: 0.12,
                },
                deadband_v: 0.0,
                current_limit_a: 4.0,
                coulomb_asymmetry: [0.25, 0.0],
                ripple_amplitude: 0.15,
                ripple_period: 1.664e-3,
                bristle_stiffness: [3e4, 0.0],
                tilt_rad: 0.0131,
                encoder_offset: [2e-3, 3.5e-3],
                late_probability: 0.03,
                nominal_labels: true,
            },
        }
    }

    /// Only `effect` of the system's committed configuration, every other effect off.
    pub fn only(system: System, effect: RigEffect) -> Self {
        let full = Self::for_system(system);
        let mut e = Self { unit_seed: full.unit_seed, ripple_period: full.ripple_period, ..Self::none() };
        e.set(effect, &full);
        e
    }

    /// Switch `effect` on at `full`'s magnitude.
    pub fn set(&mut self, effect: RigEffect, full: &Self) {
        match effect {
            RigEffect::Inertia => {
                self.pendulum_spin_inertia_kg_m2 = full.pendulum_spin_inertia_kg_m2;
                self.active_extra_inertia = full.active_extra_inertia;
            }
            RigEffect::Tolerances => self.tolerances = full.tolerances,
            RigEffect::Amplifier => {
                self.deadband_v = full.deadband_v;
                self.current_limit_a = full.current_limit_a;
            }
            RigEffect::AsymmetricCoulomb => self.coulomb_asymmetry = full.coulomb_asymmetry,
            RigEffect::Ripple => {
                self.ripple_amplitude = full.ripple_amplitude;
                self.ripple_period = full.ripple_period;
            }
            RigEffect::PreSliding => self.bristle_stiffness = full.bristle_stiffness,
            RigEffect::Tilt => self.tilt_rad = full.tilt_rad,
            RigEffect::EncoderOffset => self.encoder_offset = full.encoder_offset,
            RigEffect::Latency => self.late_probability = full.late_probability,
            RigEffect::NominalLabels => self.nominal_labels = full.nominal_labels,
        }
    }

    /// Switch `effect` off.
    pub fn clear(&mut self, effect: RigEffect) {
        let none = Self { unit_seed: self.unit_seed, ripple_period: self.ripple_period, ..Self::none() };
        self.set(effect, &none);
    }

    /// Whether `effect` is on.
    pub fn is_on(&self, effect: RigEffect) -> bool {
        match effect {
            RigEffect::Inertia => self.pendulum_spin_inertia_kg_m2 != 0.0 || self.active_extra_inertia != 0.0,
            RigEffect::Tolerances => !self.tolerances.is_none(),
            RigEffect::Amplifier => self.deadband_v != 0.0 || self.current_limit_a != 0.0,
            RigEffect::AsymmetricCoulomb => self.coulomb_asymmetry != [0.0; 2],
            RigEffect::Ripple => self.ripple_amplitude != 0.0,
            RigEffect::PreSliding => self.bristle_stiffness != [0.0; 2],
            RigEffect::Tilt => self.tilt_rad != 0.0,
            RigEffect::EncoderOffset => self.encoder_offset != [0.0; 2],
            RigEffect::Latency => self.late_probability != 0.0,
            RigEffect::NominalLabels => self.nominal_labels,
        }
    }

    /// The magnitude of `effect` in `self`, with units, as `system`'s joints name them (`"dead band
    /// 0.3 V, current limit 2 A"`); `None` when the effect is off.
    pub fn magnitude(&self, effect: RigEffect, system: System) -> Option<String> {
        use alloc::format;
        if !self.is_on(effect) {
            return None;
        }
        let furuta = system == System::Furuta;
        let (joint, passive) = if furuta { ("arm", "pendulum") } else { ("cart", "pendulum") };
        let pct = |x: f64| format!("±{:.0} %", 100.0 * x);
        let signed = |x: f64| format!("{}{:.0} %", if x < 0.0 { '−' } else { '+' }, 100.0 * x.abs());
        let mut parts: Vec<String> = Vec::new();
        match effect {
            RigEffect::Inertia => {
                if self.pendulum_spin_inertia_kg_m2 != 0.0 {
                    parts.push(format!("pendulum spin J_p sin²α, J_p = {:e} kg·m²", self.pendulum_spin_inertia_kg_m2));
                }
                if self.active_extra_inertia != 0.0 {
                    parts.push(if furuta {
                        format!("rotor + hub {:e} kg·m² on the arm", self.active_extra_inertia)
                    } else {
                        format!("{:e} kg more at the cart", self.active_extra_inertia)
                    });
                }
            }
            RigEffect::Tolerances => {
                let t = &self.tolerances;
                for (name, v) in [
                    ("masses", t.mass),
                    ("lengths", t.length),
                    ("inertias", t.inertia),
                    ("k_t", t.torque_constant),
                    ("R_m", t.resistance),
                ] {
                    if v != 0.0 {
                        parts.push(format!("{name} {}", pct(v)));
                    }
                }
            }
            RigEffect::Amplifier => {
                if self.deadband_v != 0.0 {
                    parts.push(format!("dead band {} V", self.deadband_v));
                }
                if self.current_limit_a != 0.0 {
                    parts.push(format!("current limit {} A", self.current_limit_a));
                }
            }
            RigEffect::AsymmetricCoulomb => {
                for (name, a) in [(joint, self.coulomb_asymmetry[0]), (passive, self.coulomb_asymmetry[1])] {
                    if a != 0.0 {
                        parts.push(format!(
                            "the {name}'s {} moving positive, {} moving negative",
                            signed(a),
                            signed(-a)
                        ));
                    }
                }
            }
            RigEffect::Ripple => parts.push(if furuta {
                format!(
                    "{:.1} mN·m, period {:.3} rad ({:.0} per turn)",
                    1e3 * self.ripple_amplitude,
                    self.ripple_period,
                    core::f64::consts::TAU / self.ripple_period
                )
            } else {
                format!("{:.2} N, period {:.3} mm", self.ripple_amplitude, 1e3 * self.ripple_period)
            }),
            RigEffect::PreSliding => {
                let unit = if furuta { "N·m/rad" } else { "N/m" };
                for (name, k, unit) in
                    [(joint, self.bristle_stiffness[0], unit), (passive, self.bristle_stiffness[1], "N·m/rad")]
                {
                    if k != 0.0 {
                        parts.push(format!("the {name}'s stiffness {k} {unit}"));
                    }
                }
            }
            RigEffect::Tilt => parts.push(format!(
                "{} tilted {:.2}° ({} rad), {} drawn per unit",
                if furuta { "base" } else { "track" },
                self.tilt_rad.to_degrees(),
                self.tilt_rad,
                if furuta { "direction" } else { "slope's sign" }
            )),
            RigEffect::EncoderOffset => {
                // rad or m, shown in mrad or mm.
                let unit = if furuta { "mrad" } else { "mm" };
                for (name, e, unit) in
                    [(joint, self.encoder_offset[0], unit), (passive, self.encoder_offset[1], "mrad")]
                {
                    if e != 0.0 {
                        parts.push(format!("{name} up to ±{:.1} {unit}", 1e3 * e));
                    }
                }
            }
            RigEffect::Latency => {
                parts.push(format!("{:.0} % of the commands one period late", 100.0 * self.late_probability))
            }
            RigEffect::NominalLabels => {
                parts.push("the command of the period before through the nominal k_t, k_m, R_m".into())
            }
        }
        Some(parts.join(", "))
    }

    /// These effects carried over to another system: `to`'s committed configuration with every effect
    /// switched off that is off here although `from`'s committed configuration has it (an effect `from`
    /// does not have stays at `to`'s committed magnitude); the unit seed is kept.
    pub fn carried_to(&self, from: System, to: System) -> Self {
        let from_full = Self::for_system(from);
        let mut out = Self { unit_seed: self.unit_seed, ..Self::for_system(to) };
        for e in RigEffect::ALL {
            if from_full.is_on(e) && !self.is_on(e) {
                out.clear(e);
            }
        }
        out
    }

    /// Range check; the error names the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let non_negative = |field: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(ParamError { field: field.into(), message: alloc::format!("must be finite and ≥ 0, found {v}") })
            }
        };
        let t = &self.tolerances;
        for (f, v) in [
            ("tolerances.mass", t.mass),
            ("tolerances.length", t.length),
            ("tolerances.inertia", t.inertia),
            ("tolerances.torque_constant", t.torque_constant),
            ("tolerances.resistance", t.resistance),
        ] {
            non_negative(f, v)?;
            if v >= 0.5 {
                return Err(ParamError {
                    field: f.into(),
                    message: alloc::format!("must be below 0.5 (±50 %), found {v}"),
                });
            }
        }
        non_negative("pendulum_spin_inertia_kg_m2", self.pendulum_spin_inertia_kg_m2)?;
        non_negative("active_extra_inertia", self.active_extra_inertia)?;
        non_negative("deadband_v", self.deadband_v)?;
        non_negative("current_limit_a", self.current_limit_a)?;
        for (i, a) in self.coulomb_asymmetry.iter().enumerate() {
            if !(a.is_finite() && a.abs() < 1.0) {
                return Err(ParamError {
                    field: alloc::format!("coulomb_asymmetry[{i}]"),
                    message: alloc::format!("must be within (−1, 1), found {a}"),
                });
            }
        }
        non_negative("ripple_amplitude", self.ripple_amplitude)?;
        // A period of a micro-radian or a micro-metre is far below any cogging or belt period (the
        // phase `2π q / period` of a tinier one loses every digit, then overflows to NaN).
        if !(self.ripple_period.is_finite() && self.ripple_period >= 1e-6) {
            return Err(ParamError {
                field: "ripple_period".into(),
                message: alloc::format!("must be finite and ≥ 1e-6, found {}", self.ripple_period),
            });
        }
        non_negative("bristle_stiffness[0]", self.bristle_stiffness[0])?;
        non_negative("bristle_stiffness[1]", self.bristle_stiffness[1])?;
        non_negative("tilt_rad", self.tilt_rad)?;
        if self.tilt_rad > 0.2 {
            return Err(ParamError {
                field: "tilt_rad".into(),
                message: alloc::format!("a tilt above 0.2 rad is not a level bench, found {}", self.tilt_rad),
            });
        }
        non_negative("encoder_offset[0]", self.encoder_offset[0])?;
        non_negative("encoder_offset[1]", self.encoder_offset[1])?;
        if !(self.late_probability.is_finite() && (0.0..=1.0).contains(&self.late_probability)) {
            return Err(ParamError {
                field: "late_probability".into(),
                message: alloc::format!("must be within [0, 1], found {}", self.late_probability),
            });
        }
        Ok(())
    }
}

/// One physical unit: the nominal model with this unit's parameter errors and the effects' per-unit
/// draws (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigUnit {
    /// The unit's true parameters (the nominal ones with the drawn errors).
    pub truth: AnalyticModel,
    /// The unit's true motor (from its true parameters).
    pub motor: MotorModel,
    /// Direction of the tilt: the azimuth `φ` of the downhill side (Furuta, rad) or the slope's sign
    /// (Cartpole, ±1).
    pub tilt_direction: f64,
    /// Encoder zero offsets `[active, passive]` (rad or m).
    pub encoder_offset: Vector<2>,
}

impl RigUnit {
    /// The unit of `effects.unit_seed` built on `nominal` (module docs: the draws' order is fixed:
    /// the parameter factors, then the tilt direction, then the two encoder offsets).
    pub fn draw(nominal: &AnalyticModel, effects: &RigEffects) -> Self {
        let mut rng = Rng::stream(effects.unit_seed, UNIT_STREAM);
        let mut factor = |half: f64| if half > 0.0 { 1.0 + rng.uniform_range(-half, half) } else { 1.0 };
        let t = effects.tolerances;
        let mut truth = *nominal;
        match &mut truth {
            AnalyticModel::Furuta(m) => {
                let p = &mut m.params;
                let (fm_r, fl_r, fm_p, fl_p) = (factor(t.mass), factor(t.length), factor(t.mass), factor(t.length));
                let (fj_r, fj_p) = (factor(t.inertia), factor(t.inertia));
                let (fk, fr) = (factor(t.torque_constant), factor(t.resistance));
                p.arm_mass_kg *= fm_r;
                p.arm_length_m *= fl_r;
                p.arm_inertia_kg_m2 *= fm_r * fl_r * fl_r * fj_r;
                p.pendulum_mass_kg *= fm_p;
                p.pendulum_length_m *= fl_p;
                p.pendulum_inertia_kg_m2 *= fm_p * fl_p * fl_p * fj_p;
                p.motor_torque_constant *= fk;
                p.motor_back_emf_constant *= fk;
                p.motor_resistance_ohm *= fr;
            }
            AnalyticModel::Cartpole(m) => {
                let p = &mut m.params;
                let (fm_c, fm_p, fl_p) = (factor(t.mass), factor(t.mass), factor(t.length));
                let (fj_p, fj_m) = (factor(t.inertia), factor(t.inertia));
                let (fk, fr) = (factor(t.torque_constant), factor(t.resistance));
                p.cart_mass_kg *= fm_c;
                p.pendulum_mass_kg *= fm_p;
                p.pendulum_com_m *= fl_p;
                p.pendulum_length_m *= fl_p;
                p.pendulum_inertia_kg_m2 *= fm_p * fl_p * fl_p * fj_p;
                p.rotor_inertia_kg_m2 *= fj_m;
                p.motor_torque_constant *= fk;
                p.motor_back_emf_constant *= fk;
                p.motor_resistance_ohm *= fr;
            }
        }
        let tilt_direction = match nominal.system() {
            System::Furuta => rng.uniform_range(-core::f64::consts::PI, core::f64::consts::PI),
            System::Cartpole => {
                if rng.uniform() < 0.5 {
                    -1.0
                } else {
                    1.0
                }
            }
        };
        let mut offset = |half: f64| if half > 0.0 { rng.uniform_range(-half, half) } else { 0.0 };
        let encoder_offset = [offset(effects.encoder_offset[0]), offset(effects.encoder_offset[1])];
        Self { motor: truth.motor(), truth, tilt_direction, encoder_offset }
    }
}

/// The unit's rigid-body model: its true parameters plus the inertia and tilt terms the nominal model
/// leaves out. The plant integrates this; no controller sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigModel {
    /// The unit's true parameters.
    pub base: AnalyticModel,
    /// Coefficient of `sin²α` added to `H_θθ` (Furuta, kg·m²).
    pub spin_inertia: f64,
    /// Constant added to `H₀₀` (kg·m² or kg).
    pub active_extra_inertia: f64,
    /// Amplitude of the tilt potential (J per unit of `cos(θ − φ)` for the Furuta, N for the Cartpole).
    pub tilt_amplitude: f64,
    /// The tilt's direction ([`RigUnit::tilt_direction`]).
    pub tilt_direction: f64,
}

impl RigModel {
    /// The model of `unit` under `effects`.
    pub fn new(unit: &RigUnit, effects: &RigEffects) -> Self {
        let s_beta = math::sin(effects.tilt_rad);
        let tilt_amplitude = match &unit.truth {
            AnalyticModel::Furuta(m) => {
                let p = &m.params;
                (p.pendulum_mass_kg * p.arm_length_m + 0.5 * p.arm_mass_kg * p.arm_length_m) * p.g_m_s2 * s_beta
            }
            AnalyticModel::Cartpole(m) => {
                let p = &m.params;
                (p.cart_mass_kg + p.pendulum_mass_kg) * p.g_m_s2 * s_beta
            }
        };
        Self {
            base: unit.truth,
            spin_inertia: effects.pendulum_spin_inertia_kg_m2,
            active_extra_inertia: effects.active_extra_inertia,
            tilt_amplitude,
            tilt_direction: unit.tilt_direction,
        }
    }
}

impl LagrangianModel<2> for RigModel {
    fn config_terms(&self, q: &Vector<2>) -> ConfigTerms<2> {
        let mut t = self.base.config_terms(q);
        let (s, c) = math::sin_cos(q[1]);
        t.mass[0][0] += self.active_extra_inertia + self.spin_inertia * s * s;
        t.mass_dq[1][0][0] += 2.0 * self.spin_inertia * s * c;
        if self.tilt_amplitude != 0.0 {
            match self.base.system() {
                System::Furuta => {
                    let (st, ct) = math::sin_cos(q[0] - self.tilt_direction);
                    t.potential -= self.tilt_amplitude * ct;
                    t.gravity[0] += self.tilt_amplitude * st;
                }
                System::Cartpole => {
                    t.potential += self.tilt_direction * self.tilt_amplitude * q[0];
                    t.gravity[0] += self.tilt_direction * self.tilt_amplitude;
                }
            }
        }
        t
    }

    fn friction(&self, q: &Vector<2>, dq: &Vector<2>) -> Vector<2> {
        self.base.friction(q, dq)
    }

    fn mass_matrix(&self, q: &Vector<2>) -> Matrix<2> {
        self.config_terms(q).mass
    }
}

/// The `rig` plant's running state (the plant holds one on the `rig` plant): the unit and its model,
/// the bristle states and the commands in flight.
#[derive(Clone, Debug, PartialEq)]
pub struct RigState {
    /// The effects.
    pub effects: RigEffects,
    /// The unit.
    pub unit: RigUnit,
    /// The unit's rigid-body model.
    pub model: RigModel,
    /// Dahl bristle state per joint, in `[−1, 1]`.
    pub bristle: Vector<2>,
    late_rng: Rng,
    /// `(command, late)` sent one and two periods ago.
    sent: [(f64, bool); 2],
    held_v: f64,
}

impl RigState {
    /// The state at rest of the unit of `effects` built on `nominal`; the late commands are drawn from
    /// `Rng::stream(seed, LATENCY_STREAM)`.
    pub fn new(nominal: &AnalyticModel, effects: &RigEffects, seed: u64) -> Self {
        let unit = RigUnit::draw(nominal, effects);
        Self {
            effects: *effects,
            model: RigModel::new(&unit, effects),
            unit,
            bristle: [0.0; 2],
            late_rng: Rng::stream(seed, LATENCY_STREAM),
            sent: [(0.0, false); 2],
            held_v: 0.0,
        }
    }

    /// Queue this period's `command` and return `(drives, believed)`: the command that drives this
    /// period — the one sent a period ago if it arrived on time, else the one sent two periods ago if
    /// that one arrives late now, else the one held — and the one the host believes drives it (sent a
    /// period ago: the protocol's one-period delay).
    pub fn arrive(&mut self, command: f64) -> (f64, f64) {
        let [(last, last_late), (before, before_late)] = self.sent;
        let drives = if !last_late {
            last
        } else if before_late {
            before
        } else {
            self.held_v
        };
        self.held_v = drives;
        let p = self.effects.late_probability;
        let late = p > 0.0 && self.late_rng.uniform() < p;
        self.sent = [(command, late), (last, last_late)];
        (drives, last)
    }

    /// The command sent a period ago (what drives the next period if it arrives on time).
    pub fn pending_v(&self) -> f64 {
        self.sent[0].0
    }

    /// The unit's motor force at amplifier input `voltage_v` (clamped) and active velocity `dq0`:
    /// dead band, the unit's motor constants, current limit.
    #[inline]
    pub fn motor_force(&self, voltage_v: f64, dq0: f64) -> f64 {
        let v = deadband(voltage_v, self.effects.deadband_v);
        current_limited_force(&self.unit.truth, &self.unit.motor, v, dq0, self.effects.current_limit_a)
    }

    /// The stiction of each joint on the `rig` plant (module docs): the level of `stiction` times the
    /// direction's asymmetry factor, times the bristle state where the bristle is on (else the
    /// realistic plant's `tanh` regularisation); plus the ripple on the active joint.
    #[inline]
    pub fn stiction(&self, stiction: &[StictionParams; 2], s: &State<2>) -> Vector<2> {
        let e = &self.effects;
        let mut out = [0.0; 2];
        for j in 0..2 {
            let p = &stiction[j];
            if p.breakaway == 0.0 && p.coulomb == 0.0 {
                continue;
            }
            let shape =
                if e.bristle_stiffness[j] > 0.0 { self.bristle[j] } else { math::tanh(s.dq[j] / p.smoothing_velocity) };
            out[j] = -p.level(s.dq[j]) * asymmetry_factor(s.dq[j], e.coulomb_asymmetry[j]) * shape;
        }
        out[0] += ripple(s.q[0], e.ripple_amplitude, e.ripple_period);
        out
    }

    /// Relax the bristles over the displacement from `before` to `after` (module docs).
    pub fn update_bristles(&mut self, stiction: &[StictionParams; 2], before: &State<2>, after: &State<2>) {
        for j in 0..2 {
            let k = self.effects.bristle_stiffness[j];
            if k > 0.0 {
                let dx = after.q[j] - before.q[j];
                let level = stiction[j].level(after.dq[j]) * asymmetry_factor(dx, self.effects.coulomb_asymmetry[j]);
                self.bristle[j] = dahl_update(self.bristle[j], dx, k, level);
            }
        }
    }

    /// Any bristle on (the plant then integrates sub-step by sub-step, relaxing them in between).
    pub fn has_bristles(&self) -> bool {
        self.effects.bristle_stiffness != [0.0; 2]
    }
}

/// The amplifier's dead band: `sign(V) max(|V| − d, 0)`.
#[inline]
pub fn deadband(voltage_v: f64, deadband_v: f64) -> f64 {
    if deadband_v <= 0.0 {
        voltage_v
    } else {
        math::sign(voltage_v) * (voltage_v.abs() - deadband_v).max(0.0)
    }
}

/// The motor force of `motor` at `voltage_v` and active velocity `dq0`, limited to the current
/// `current_limit_a` (0 = no limit) with the closed-circuit current of `truth`: the force scales with
/// the current, so beyond the limit it is scaled by `I_max/|i|`.
#[inline]
pub fn current_limited_force(
    truth: &AnalyticModel,
    motor: &MotorModel,
    voltage_v: f64,
    dq0: f64,
    current_limit_a: f64,
) -> f64 {
    let force = motor.force(voltage_v, dq0);
    if current_limit_a > 0.0 {
        let i = truth.motor_current_a(voltage_v, dq0).abs();
        if i > current_limit_a {
            return force * (current_limit_a / i);
        }
    }
    force
}

/// The asymmetric-Coulomb factor of a friction force at velocity `dq`: `1 + a` moving positive,
/// `1 − a` moving negative (1 at rest).
#[inline]
pub fn asymmetry_factor(dq: f64, asymmetry: f64) -> f64 {
    if dq > 0.0 {
        1.0 + asymmetry
    } else if dq < 0.0 {
        1.0 - asymmetry
    } else {
        1.0
    }
}

/// The friction ripple on the active joint at position `q0`: `−A sin(2π q₀ / P)`.
#[inline]
pub fn ripple(q0: f64, amplitude: f64, period: f64) -> f64 {
    if amplitude == 0.0 {
        0.0
    } else {
        -amplitude * math::sin(core::f64::consts::TAU * q0 / period)
    }
}

/// The Dahl bristle state after a displacement `dq_displacement` from state `s` (module docs):
/// `s' = σ + (s − σ) exp(−σ₀ |Δq| / F)`, `σ = sign Δq`; unchanged for no displacement or no level.
#[inline]
pub fn dahl_update(s: f64, dq_displacement: f64, stiffness: f64, level: f64) -> f64 {
    if dq_displacement == 0.0 || level <= 0.0 {
        return s;
    }
    let sigma = math::sign(dq_displacement);
    sigma + (s - sigma) * math::exp(-stiffness * dq_displacement.abs() / level)
}
