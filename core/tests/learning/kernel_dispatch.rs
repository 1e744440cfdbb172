//! The DeLaN kernels' entry points: which instruction sets this machine offers, and shapes the
//! matrix products refuse.

use lab_core::delan::kernels::*;

#[test]
#[should_panic(expected = "gemm: C too short")]
fn regression_gemm_shapes_that_overflow_usize_are_refused_not_wrapped() {
    // (m − 1) · rsc wraps to a small number without checked arithmetic.
    let (a, b, mut c) = ([0f32; 4], [0f32; 4], [0f32; 4]);
    gemm(Isa::Scalar, usize::MAX / 2 + 2, 1, 1, &a, 1, 1, &b, 1, &mut c, 2, false);
}

#[test]
#[should_panic(expected = "act_backward: Tanh with σ'' stored: false")]
fn regression_tanh_backward_without_its_second_derivative_is_refused_not_given_softplus() {
    // An empty `d2` means softplus's `σ'(1 − σ')`; for tanh that would be a wrong gradient, silently.
    let (u, d1, mut g) = ([0f32; 3], [0.5f32; 1], [0f32; 3]);
    let act = lab_core::delan::config::Activation::Tanh;
    act_backward(Isa::Scalar, act, 2, &u, &d1, &[], &mut g, &mut []);
}

/// The kernels' own CPUID reading agrees with the standard library's feature detection.
#[cfg(target_arch = "x86_64")]
#[test]
fn cpuid_detection_agrees_with_std() {
    let avx512 = std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512dq")
        && std::is_x86_feature_detected!("avx512vl")
        && std::is_x86_feature_detected!("avx512bw");
    let avx2 = std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
    assert_eq!(Isa::Avx512.is_available(), avx512);
    assert_eq!(Isa::Avx2.is_available(), avx2 || avx512);
    let mut want = vec![Isa::Scalar];
    want.extend((avx2 || avx512).then_some(Isa::Avx2));
    want.extend(avx512.then_some(Isa::Avx512));
    assert_eq!(Isa::available(), want);
}
