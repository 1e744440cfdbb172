//! Energy-based swing-up (paper eq. 9) for any Lagrangian model.
//!
//! ## The law
//!
//! The pendulum energy `E_p = ½ H_pp(q) α̇² + V(q)` and the desired energy
//! `E* = E_p(q*, 0) = V([q*_a, 0])` — the energy of the pendulum at rest upright — both come from the
//! **model in use** through [`LagrangianModel`], so a learned model is regulated to its own energy
//! scale, consistently. The law commands an acceleration of the active joint,
//!
//! ```text
//! a = sat_{a_E}( k_E (E* − E_p)/|E*| · sign(α̇ cos α) ) + K_p (q*_a − q_a) − K_d q̇_a ,   |a| ≤ a_max,
//! ```
//!
//! the paper's eq. 9 with its energy error written for the lab's coordinates (below), a saturation of
//! the pumping term (as Quanser's swing-up has), the active-joint P-term that keeps the arm / cart
//! near `q*_a`, and the negative derivative gain `−K_d q̇_a` the paper adds on the Cartpole. The energy
//! error is taken relative to `|E*|`: the paper's gain is `k_E / |E*|`, and the law is invariant to the
//! energy scale of the model (a learned model whose `T` and `V` are both scaled by the same factor —
//! as the paper reports for DeLaN and SysID on the real rigs — is pumped exactly as the analytic one).
//!
//! ## Sign convention
//!
//! The lab measures `α` from upright (`α = 0` up, `±π` hanging) and both plants have
//! `H_ap = −c cos α` with `c > 0`. Along the motion, `dE_p/dt = α̇ (H_pp α̈ + ∂V/∂α)`, and the
//! pendulum's equation `H_ap q̈_a + H_pp α̈ + c_p + ∂V/∂α = τ_f,p` gives
//! `dE_p/dt = c cos α α̇ q̈_a − α̇ c_p + α̇ τ_f,p`: the active joint's acceleration pumps energy in
//! when it has the sign of `α̇ cos α` (the Cartpole's `c_p` is 0; the Furuta's is the small centrifugal
//! term `−¼ m_p L_p² sin α cos α θ̇²`). So `k_E > 0` multiplies `(E* − E_p)`: with the paper's literal
//! `(E_p − E*)` — written for `α = 0` hanging — and a positive gain the pendulum would be braked.
//! `core/tests/control/control.rs` pins this for both systems.
//!
//! ## From acceleration to volts
//!
//! The commanded acceleration becomes a generalised force by collocated partial feedback
//! linearisation **through the model**: the model's forward dynamics is affine in the motor force,
//! `q̈_a(τ) = q̈_a(0) + (H⁻¹)_aa τ`, so `τ = (a − q̈_a(0)) / (H⁻¹)_aa` (the passive joint unactuated).
//! `q̈_a(0)` includes the model's Coriolis, gravity and — with
//! [`friction_compensation`](SwingUpGains::friction_compensation) — its friction, so the force also
//! cancels the friction the model knows. The system's [`MotorModel`] then turns the force into volts
//! with the back-EMF compensated, `V = (τ + b q̇_a) / a`. The controller knows the actuator, never
//! which model it has. A model whose `H` is singular or not positive definite gives a non-finite or
//! meaningless command, which the [safety layer](super::safety) turns into 0 V.

use crate::linalg::Vector;
use crate::math;
use crate::model::{LagrangianModel, State, StateTerms};
use crate::systems::{MotorModel, System};
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

/// Gains of the energy-pumping law. Accelerations are of the active joint: rad/s² for the QUBE arm,
/// m/s² for the IP02 cart.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwingUpGains {
    /// Energy gain `k_E` (rad/s² or m/s²): the pumping acceleration at a relative energy error
    /// `(E* − E_p)/|E*|` of 1, i.e. at rest hanging.
    pub energy_gain: f64,
    /// Saturation `a_E` of the pumping term `k_E (E* − E_p) sign(α̇ cos α)` (rad/s² or m/s²).
    pub max_pump_acceleration: f64,
    /// Active-joint position gain `K_p` (1/s²).
    pub position_gain: f64,
    /// Active-joint derivative gain `K_d` (1/s): the term is `−K_d q̇_a`.
    pub velocity_gain: f64,
    /// Saturation `a_max` of the whole commanded acceleration (rad/s² or m/s²).
    pub max_acceleration: f64,
    /// Cancel the model's friction in the conversion to force.
    pub friction_compensation: bool,
    /// Active-joint set point `q*_a` (rad or m); also where `E*` is evaluated.
    pub active_target: f64,
    /// Scale of the desired energy: the law regulates `E_p` to `energy_scale · E*` (1 swings up;
    /// below 1 the pendulum settles on a lower orbit — the exploration policy and the lab's "E* scale"
    /// slider use it).
    pub energy_scale: f64,
}

impl Default for SwingUpGains {
    fn default() -> Self {
        Self::furuta()
    }
}

impl SwingUpGains {
    /// QUBE-Servo 2 (`E* ≈ 30.4 mJ`, pendulum period ≈ 0.59 s): the pump saturates at 40 rad/s² of
    /// arm acceleration (3.4 m/s² at the arm tip) until the energy is within 4 % of `E*`; the arm P-D
    /// (`K_p = 25 s⁻²`, `K_d = 3 s⁻¹`, natural frequency 5 rad/s, half the pendulum's) keeps the arm
    /// within ≈ ±1.2 rad of its ±1.5 rad soft wall. Swings up in ≈ 1.4 s (ideal) / 1.6 s (realistic).
    /// Tuned on the trial runner: pumps of 20 rad/s² lose to the realistic plant's stiction and noise,
    /// 50 rad/s² drives the arm into the wall; `k_E` from 500 to 2000 all work.
    pub const fn furuta() -> Self {
        Self {
            energy_gain: 1000.0,
            max_pump_acceleration: 40.0,
            position_gain: 25.0,
            velocity_gain: 3.0,
            max_acceleration: 80.0,
            friction_compensation: true,
            active_target: 0.0,
            energy_scale: 1.0,
        }
    }
    /// IP02 with the long pendulum (`E* ≈ 1.49 J`, period ≈ 1.32 s): a 2.5 m/s² pump (≈ 0.25 g; a
    /// square wave of it alone moves the cart ±0.14 m), saturated until the energy is within 1.7 % of
    /// `E*`, and a cart P-D (`K_p = 6 s⁻²`, `K_d = 3 s⁻¹` — the paper's negative derivative gain) that
    /// keeps the cart within ≈ ±0.25 m of the centre of its ±0.407 m track. Swings up in ≈ 5.7 s
    /// (ideal) / 8.5 s (realistic: the rack's stiction eats part of the pump). `k_E` must stay above
    /// ≈ 100 on the realistic plant (below it the proportional band leaves the pendulum short of the
    /// 10° capture region); 100–250 all work.
    pub const fn cartpole() -> Self {
        Self {
            energy_gain: 150.0,
            max_pump_acceleration: 2.5,
            position_gain: 6.0,
            velocity_gain: 3.0,
            max_acceleration: 5.0,
            friction_compensation: true,
            active_target: 0.0,
            energy_scale: 1.0,
        }
    }
    /// The defaults for a system.
    pub const fn for_system(system: System) -> Self {
        match system {
            System::Furuta => Self::furuta(),
            System::Cartpole => Self::cartpole(),
        }
    }
}

/// The pendulum energy `E_p = ½ H_pp α̇² + V(q)` of a model (the passive joint is the last one).
pub fn pendulum_energy<const N: usize, M: LagrangianModel<N> + ?Sized>(model: &M, state: &State<N>) -> f64 {
    let t = model.config_terms(&state.q);
    let p = N - 1;
    0.5 * t.mass[p][p] * state.dq[p] * state.dq[p] + t.potential
}

/// The desired energy `E*` of a 2-DoF model: its pendulum energy at rest upright with the active joint
/// at `active_target`, i.e. `V([q*_a, 0])` in the model's own energy scale.
pub fn target_energy<M: LagrangianModel<2> + ?Sized>(model: &M, active_target: f64) -> f64 {
    model.potential_energy(&[active_target, 0.0])
}

/// The energy the law regulates to: `gains.energy_scale ·` [`target_energy`].
pub fn desired_energy<M: LagrangianModel<2> + ?Sized>(model: &M, gains: &SwingUpGains) -> f64 {
    gains.energy_scale * target_energy(model, gains.active_target)
}

/// What the swing-up law computed at one state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SwingUpCommand {
    /// Voltage command (V), before the safety layer (not clamped; may be non-finite for a broken model).
    pub voltage_v: f64,
    /// Commanded active-joint acceleration `a` (rad/s² or m/s²).
    pub acceleration: f64,
    /// Generalised motor force the model says produces `a` (N·m or N).
    pub force: f64,
    /// Pendulum energy `E_p` from the model (J).
    pub pendulum_energy_j: f64,
    /// Desired energy `E*` from the model (J).
    pub target_energy_j: f64,
}

/// The commanded active-joint acceleration of the law (module docs) for a given energy and target.
pub fn swingup_acceleration(
    state: &State<2>,
    pendulum_energy_j: f64,
    target_energy_j: f64,
    gains: &SwingUpGains,
) -> f64 {
    let (alpha, alpha_dot) = (state.q[1], state.dq[1]);
    let lim_e = gains.max_pump_acceleration.abs();
    let relative_error = (target_energy_j - pendulum_energy_j) / target_energy_j.abs().max(f64::MIN_POSITIVE);
    let pump = (gains.energy_gain * relative_error * math::sign(alpha_dot * math::cos(alpha))).clamp(-lim_e, lim_e);
    let hold = gains.position_gain * (gains.active_target - state.q[0]) - gains.velocity_gain * state.dq[0];
    let lim = gains.max_acceleration.abs();
    (pump + hold).clamp(-lim, lim)
}

/// The generalised force on the active joint that gives it acceleration `accel` according to the model
/// (collocated partial feedback linearisation, module docs); NaN when the model's `H` is singular or
/// says the active joint does not respond to its force.
pub fn force_for_acceleration<M: LagrangianModel<2> + ?Sized>(
    model: &M,
    state: &State<2>,
    accel: f64,
    friction_compensation: bool,
) -> f64 {
    let config = model.config_terms(&state.q);
    let friction: Vector<2> = if friction_compensation { model.friction(&state.q, &state.dq) } else { [0.0; 2] };
    let terms = StateTerms::from_config(config, &state.dq, friction);
    let (Some(free), Some(unit)) = (terms.forward(&[0.0, 0.0]), terms.forward(&[1.0, 0.0])) else {
        return f64::NAN;
    };
    let response = unit[0] - free[0];
    if !(response > 0.0) || !response.is_finite() {
        return f64::NAN;
    }
    (accel - free[0]) / response
}

/// The swing-up command for a 2-DoF `[active, passive]` system: law, model-based force, motor volts.
pub fn swingup_command<M: LagrangianModel<2> + ?Sized>(
    model: &M,
    motor: &MotorModel,
    state: &State<2>,
    gains: &SwingUpGains,
) -> SwingUpCommand {
    let e_p = pendulum_energy(model, state);
    let e_star = desired_energy(model, gains);
    let acceleration = swingup_acceleration(state, e_p, e_star, gains);
    let force = force_for_acceleration(model, state, acceleration, gains.friction_compensation);
    SwingUpCommand {
        voltage_v: motor.voltage_for_force(force, state.dq[0]),
        acceleration,
        force,
        pendulum_energy_j: e_p,
        target_energy_j: e_star,
    }
}

/// The swing-up voltage (V), clamped to the motor's limit; 0 V when it is not finite. A convenience
/// for callers without the safety layer (the browser slice); closed loops should go through
/// [`SafeController`](super::SafeController).
pub fn swingup_voltage<M: LagrangianModel<2> + ?Sized>(
    model: &M,
    motor: &MotorModel,
    state: &State<2>,
    gains: &SwingUpGains,
) -> f64 {
    motor.clamp_voltage(swingup_command(model, motor, state, gains).voltage_v)
}

/// The `E*` orbit of a model in the phase plane of the pendulum: the level set
/// `½ H_pp α̇² + V([q_a, α]) = E*` with the active joint held at `active`, sampled at `n` angles
/// from `alpha_from` to `alpha_to` as `(α, α̇ ≥ 0)`; the orbit is this curve and its mirror `−α̇`.
/// Where the level set does not reach (`V > E*`) the speed is 0.
pub fn energy_orbit<M: LagrangianModel<2> + ?Sized>(
    model: &M,
    target_energy_j: f64,
    active: f64,
    alpha_from: f64,
    alpha_to: f64,
    n: usize,
) -> Vec<[f64; 2]> {
    let n = n.max(2);
    (0..n)
        .map(|i| {
            let alpha = alpha_from + (alpha_to - alpha_from) * i as f64 / (n - 1) as f64;
            let t = model.config_terms(&[active, alpha]);
            let kinetic = (target_energy_j - t.potential).max(0.0);
            let h = t.mass[1][1];
            let speed = if h > 0.0 { math::sqrt(2.0 * kinetic / h) } else { 0.0 };
            [alpha, speed]
        })
        .collect()
}
