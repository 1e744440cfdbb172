//! # lab-web-view — what the page draws, without the GPU or the DOM
//!
//! The pure half of `lab-web`: the geometry of the plots and of the 3D scene, computed on the CPU as
//! vertex data that `lab-web`'s renderer uploads as it is. It depends on neither wgpu nor web-sys, so it
//! builds and tests quickly on every target (`cargo test`, `wasm-pack test --node web/view`); `lab-web`
//! re-exports both modules (`lab_web::plots`, `lab_web::scene`).
//!
//! * [`plots`]: axes, grid and ticks, thick (optionally dashed) polylines as screen-space quads.
//! * [`scene`]: the QUBE-Servo 2 and the IP02 in world coordinates (`world_from_arm`…), planar
//!   shadows, the orbit camera that frames them, and picking the pendulum on screen.

pub mod plots;
pub mod scene;
