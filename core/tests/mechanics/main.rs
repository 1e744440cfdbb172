//! The plants' mechanics, one test binary (issue 16: one binary per theme, each module a former
//! `core/tests/*.rs` file): the analytic models, the simulator, the sensor pipeline, the rig plant and
//! the determinism goldens. Runs natively and in wasm (`wasm-pack test --node core`).

mod determinism;
mod plant_model;
mod plant_rig;
mod plant_sensor;
mod plant_sim;
