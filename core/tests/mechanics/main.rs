//! The plants' mechanics, one test binary of lab-core's five (issue 16: one binary per theme; lab-core
//! has no unit tests, so the library is compiled once for them): the analytic models, the simulator,
//! the sensor pipeline, the rig plant and its effects' closed forms, the determinism goldens, and the
//! numerics under them (RNG, linear algebra, scalar math). Runs natively and in wasm (`wasm-pack test
//! --node core`).

mod determinism;
mod linalg;
mod math;
mod plant_model;
mod plant_rig;
mod plant_sensor;
mod plant_sim;
mod rig_effects;
mod rng;
