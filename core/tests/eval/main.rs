//! Evaluation and outside input, one test binary (issue 16: one binary per theme, each module a former
//! `core/tests/*.rs` file): the Table I pipeline, the regression tests of hostile input, and the
//! loaders' property tests (native only; they install this binary's counting global allocator).

#[path = "../delan_common/mod.rs"]
mod delan_common;

mod bad_input;
// proptest does not build for wasm32 (core/Cargo.toml).
#[cfg(not(target_arch = "wasm32"))]
mod loaders_prop;
mod table1;
