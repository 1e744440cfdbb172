//! Evaluation and outside input, one test binary of lab-core's five (issue 16: one binary per theme;
//! lab-core has no unit tests, so the library is compiled once for them): the Table I pipeline, its
//! statistics and batched trials, the data set's CSV, the regression tests of hostile input, and the
//! loaders' property tests (native only; they install this binary's counting global allocator).

#[path = "../delan_common/mod.rs"]
mod delan_common;

mod bad_input;
mod batch;
mod dataset;
// proptest does not build for wasm32 (core/Cargo.toml).
#[cfg(not(target_arch = "wasm32"))]
mod loaders_prop;
mod stats;
mod table1;
mod table1_cell;
