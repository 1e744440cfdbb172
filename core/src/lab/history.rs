//! Fixed-capacity histories for the lab's live plots.
//!
//! The simulation runs at 500 Hz; plots need a few seconds of it at screen resolution. A [`Ring`]
//! keeps the newest `capacity` values; [`Decimator`] lets a shell record every `k`-th control period.
//! Everything is plain data so the browser (or a test) reads it without copying the simulator.

use alloc::collections::VecDeque;
use alloc::vec::Vec;

/// The newest `capacity` values of a series, oldest first.
#[derive(Clone, Debug, PartialEq)]
pub struct Ring<T> {
    data: VecDeque<T>,
    capacity: usize,
}

impl<T: Clone> Ring<T> {
    /// An empty ring keeping at most `capacity` values (at least 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self { data: VecDeque::with_capacity(capacity), capacity }
    }
    /// Append a value, dropping the oldest when full.
    pub fn push(&mut self, v: T) {
        if self.data.len() == self.capacity {
            self.data.pop_front();
        }
        self.data.push_back(v);
    }
    /// Drop everything.
    pub fn clear(&mut self) {
        self.data.clear();
    }
    /// Number of values held.
    pub fn len(&self) -> usize {
        self.data.len()
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// Most values held.
    pub fn capacity(&self) -> usize {
        self.capacity
    }
    /// Oldest to newest.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = &T> + '_ {
        self.data.iter()
    }
    /// The newest value.
    pub fn last(&self) -> Option<&T> {
        self.data.back()
    }
    /// A copy, oldest first.
    pub fn to_vec(&self) -> Vec<T> {
        self.data.iter().cloned().collect()
    }
}

/// Passes every `every`-th tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decimator {
    every: u32,
    count: u32,
}

impl Decimator {
    /// Pass one tick in `every` (at least 1); the first tick passes.
    pub fn new(every: u32) -> Self {
        Self { every: every.max(1), count: 0 }
    }
    /// Count a tick; true when it passes.
    pub fn tick(&mut self) -> bool {
        let pass = self.count == 0;
        self.count += 1;
        if self.count >= self.every {
            self.count = 0;
        }
        pass
    }
    /// Start over (the next tick passes).
    pub fn reset(&mut self) {
        self.count = 0;
    }
}

/// Force components recorded per joint, in order: motor, inertial, Coriolis/centrifugal,
/// gravitational, frictional.
pub const FORCE_COMPONENTS: [&str; 5] = ["motor", "inertial", "coriolis", "gravity", "friction"];

/// What the lab's plots show, recorded every `decimation`-th control period.
#[derive(Clone, Debug, PartialEq)]
pub struct Histories {
    /// Simulated time of each record (s).
    pub t_s: Ring<f64>,
    /// The plant's true forces per joint, [`FORCE_COMPONENTS`] order.
    pub truth: [Ring<[f64; 5]>; 2],
    /// The model in use's forces per joint at the true `(q, q̇, q̈)`, same order.
    pub model: [Ring<[f64; 5]>; 2],
    /// The plant's true kinetic, potential and total energy (J).
    pub energy_true: Ring<[f64; 3]>,
    /// The model in use's kinetic energy, potential energy, pendulum energy `E_p` and the energy the
    /// controller regulates to (J), at the true state.
    pub energy_model: Ring<[f64; 4]>,
    /// Voltage applied (V).
    pub voltage: Ring<f64>,
    /// Controller mode code (dataset `mode` codes).
    pub mode: Ring<f64>,
    /// The pendulum's true `(α wrapped to (−π, π], α̇)`.
    pub orbit: Ring<[f64; 2]>,
    /// The ghost's `(α, α̇)`, when a ghost runs.
    pub ghost_orbit: Ring<[f64; 2]>,
    decimator: Decimator,
}

impl Histories {
    /// Histories holding `seconds` of time plots and `orbit_seconds` of orbits, recording every
    /// `decimation`-th period of `period_s`.
    pub fn new(seconds: f64, orbit_seconds: f64, period_s: f64, decimation: u32) -> Self {
        let per_s = 1.0 / (period_s * f64::from(decimation.max(1)));
        let n = (seconds * per_s) as usize + 1;
        let n_orbit = (orbit_seconds * per_s) as usize + 1;
        Self {
            t_s: Ring::new(n),
            truth: [Ring::new(n), Ring::new(n)],
            model: [Ring::new(n), Ring::new(n)],
            energy_true: Ring::new(n),
            energy_model: Ring::new(n),
            voltage: Ring::new(n),
            mode: Ring::new(n),
            orbit: Ring::new(n_orbit),
            ghost_orbit: Ring::new(n_orbit),
            decimator: Decimator::new(decimation),
        }
    }
    /// Count a period; true when this one is to be recorded.
    pub fn due(&mut self) -> bool {
        self.decimator.tick()
    }
    /// Forget everything (after a reset or a change of system).
    pub fn clear(&mut self) {
        self.t_s.clear();
        for r in self.truth.iter_mut().chain(self.model.iter_mut()) {
            r.clear();
        }
        self.energy_true.clear();
        self.energy_model.clear();
        self.voltage.clear();
        self.mode.clear();
        self.orbit.clear();
        self.ghost_orbit.clear();
        self.decimator.reset();
    }
}
