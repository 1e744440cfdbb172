//! Learning models from data, one test binary of lab-core's five (issue 16: one binary per theme;
//! lab-core has no unit tests, so the library is compiled once for them): the DeLaN engine (gradients,
//! kernels and their dispatch, the networks' own exp/ln, training, learning claims), the learning loop's
//! preprocessing and quality gate, and the SysID baseline. Runs natively and in wasm; the heavy tests
//! are native only (each module says which).

#[path = "../delan_common/mod.rs"]
mod delan_common;

mod delan_grad;
mod delan_kernels;
mod delan_learn;
mod delan_train;
mod eval_learning;
mod kernel_dispatch;
mod learning_gate;
mod real;
mod sysid;
mod sysid_svd;
