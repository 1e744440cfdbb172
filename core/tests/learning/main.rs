//! Learning models from data, one test binary (issue 16: one binary per theme, each module a former
//! `core/tests/*.rs` file): the DeLaN engine (gradients, kernels, training, learning claims), the
//! learning loop's quality gate, and the SysID baseline. Runs natively and in wasm; the heavy tests
//! are native only (each module says which).

#[path = "../delan_common/mod.rs"]
mod delan_common;

mod delan_grad;
mod delan_kernels;
mod delan_learn;
mod delan_train;
mod learning_gate;
mod sysid;
mod sysid_svd;
