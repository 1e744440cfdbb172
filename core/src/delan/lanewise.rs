//! Lane-wise arithmetic: the per-sample mechanics of the loss (assembly of `H` and `∂H/∂q`, the
//! inverse and forward models, the energy terms, their adjoints and the friction prior) written once
//! over [`Lanewise`], so that the same code runs on one sample ([`Real`]) and on a [`Pack`] of
//! [`PACK`] samples at once, one sample per SIMD lane.
//!
//! A [`Pack`] is a plain array operated on element by element; inside the `#[target_feature]`
//! wrappers of [`kernels`](super::kernels) (or with wasm's crate-wide SIMD128) the compiler turns each
//! operation into vector instructions. Every lane performs the scalar code's operations in the scalar
//! code's order — comparisons become selects between the values the scalar code would have chosen
//! between, and no multiply-add is fused — so a lane's results are the scalar results' bits (test
//! `delan_grad_packed_mechanics_give_the_scalar_bits`).
//!
//! Natively, everything the packs' arithmetic calls must be inlined into those wrappers: a generic
//! function left out of line is compiled for the baseline instruction set (SSE2, four lanes, the packs
//! through memory). Hence [`build`] instead of `core::array::from_fn`, the `lanes!` macro for closures
//! that build packs, and [`inlined`] for the closures the mechanics bind with `let`; check the
//! disassembly of `run_avx512` for calls after changing the mechanics (BENCHMARKS.md, fifth stop).

use super::real::Arithmetic;
use super::Real;
use core::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// Samples per [`Pack`] in the training loss: natively eight (`f32` lanes fill one AVX2 register, half
/// an AVX-512 one; sixteen were no faster), four consecutive pairs of a batch; in wasm four (one
/// SIMD128 register, where V8 has sixteen of them; a pack of eight takes two: whole wasm steps were
/// 3.5 % faster with four, BENCHMARKS.md). Any width gives the same bits.
pub(crate) const PACK: usize = if cfg!(target_arch = "wasm32") { 4 } else { 8 };

/// The arithmetic the per-sample mechanics need, lane by lane: implemented for the scalars ([`Real`])
/// and for [`Pack`]s of them. Comparisons give a [`Mask`](Self::Mask) (`bool` for a scalar) that
/// [`lw_select`](Self::lw_select) consumes, so the code has no branches on values. (The `lw_` prefix
/// keeps the names apart from [`Real`]'s methods on the same scalars.)
pub(crate) trait Lanewise: Arithmetic {
    /// The scalar of one lane.
    type Elem: Real;
    /// The result of a comparison, one truth value per lane.
    type Mask: Copy;
    /// Every lane `x`.
    fn lw_splat(x: Self::Elem) -> Self;
    /// Every lane the constant `x` (rounded to the scalar type).
    #[inline(always)]
    fn lw_lit(x: f64) -> Self {
        Self::lw_splat(Self::Elem::from_f64(x))
    }
    /// `self > o` per lane.
    fn lw_gt(self, o: Self) -> Self::Mask;
    /// `self ≥ o` per lane.
    fn lw_ge(self, o: Self) -> Self::Mask;
    /// `self < o` per lane.
    fn lw_lt(self, o: Self) -> Self::Mask;
    /// `a` where the mask holds, else `b`, per lane.
    fn lw_select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// `|self|`.
    fn lw_abs(self) -> Self;
    /// [`Real::max`] per lane (`o` when either is NaN).
    #[inline(always)]
    fn lw_max(self, o: Self) -> Self {
        Self::lw_select(self.lw_gt(o), self, o)
    }
    /// [`Real::sqrt`] per lane.
    fn lw_sqrt(self) -> Self;
    /// [`Real::exp_nonpos`] per lane.
    fn lw_exp_nonpos(self) -> Self;
    /// [`Real::atanh2_small`] per lane.
    fn lw_atanh2_small(self) -> Self;
}

impl<R: Real> Lanewise for R {
    type Elem = R;
    type Mask = bool;
    #[inline(always)]
    fn lw_splat(x: R) -> Self {
        x
    }
    #[inline(always)]
    fn lw_gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn lw_ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn lw_lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn lw_select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn lw_abs(self) -> Self {
        Real::abs(self)
    }
    #[inline(always)]
    fn lw_sqrt(self) -> Self {
        Real::sqrt(self)
    }
    #[inline(always)]
    fn lw_exp_nonpos(self) -> Self {
        R::exp_nonpos(self)
    }
    #[inline(always)]
    fn lw_atanh2_small(self) -> Self {
        R::atanh2_small(self)
    }
}

/// `[f(0), f(1), …, f(W − 1)]`, always inlined natively. `core::array::from_fn` is only `#[inline]`:
/// LLVM kept some of the mechanics' uses of it out of line, and an out-of-line generic function is
/// compiled for the baseline instruction set, not for the `#[target_feature]` wrapper that calls it
/// (the AVX-512 mechanics ran parts of the packs' arithmetic as SSE2 code, four lanes at a time, the
/// packs passed through memory; BENCHMARKS.md). In wasm, where every function has SIMD128, it is
/// `from_fn` (forcing the inlining there made V8's code 3.5–6 % slower). The same calls of `f` in
/// the same order either way.
#[inline(always)]
pub(crate) fn build<T: Copy, const W: usize>(mut f: impl FnMut(usize) -> T) -> [T; W] {
    if W == 0 || cfg!(target_arch = "wasm32") {
        return core::array::from_fn(f);
    }
    let mut a = [f(0); W];
    for (l, v) in a.iter_mut().enumerate().skip(1) {
        *v = f(l);
    }
    a
}

/// [`build`] with its closure always inlined as well natively (LLVM kept some of the mechanics'
/// closures out of line even inside an inlined `build`; not in wasm, as for `build`): `lanes!(|l| f(l))`.
macro_rules! lanes {
    (|$i:ident| $body:expr) => {
        $crate::delan::lanewise::build(
            #[cfg_attr(not(target_arch = "wasm32"), inline(always))]
            |$i| $body,
        )
    };
}
pub(crate) use lanes;

/// The closure it is given: lets a closure bound by `let` carry `#[inline(always)]` (attributes on
/// closure expressions are accepted as call arguments), for the closures of the per-sample mechanics
/// that LLVM otherwise kept out of line natively (the same reason as [`build`]).
#[inline(always)]
pub(crate) fn inlined<F>(f: F) -> F {
    f
}

/// `W` samples' values of one quantity, one per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Pack<R: Real, const W: usize>(pub [R; W]);

impl<R: Real, const W: usize> Pack<R, W> {
    /// Lane `l`.
    #[inline(always)]
    pub(crate) fn lane(self, l: usize) -> R {
        self.0[l]
    }

    #[inline(always)]
    fn map(self, f: impl Fn(R) -> R) -> Self {
        Pack(lanes!(|l| f(self.0[l])))
    }

    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(R, R) -> R) -> Self {
        Pack(lanes!(|l| f(self.0[l], o.0[l])))
    }
}

macro_rules! pack_binop {
    ($tr:ident, $f:ident, $op:tt, $tra:ident, $fa:ident) => {
        impl<R: Real, const W: usize> $tr for Pack<R, W> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                self.zip(
                    o,
                    #[cfg_attr(not(target_arch = "wasm32"), inline(always))]
                    |a, b| a $op b,
                )
            }
        }
        impl<R: Real, const W: usize> $tra for Pack<R, W> {
            #[inline(always)]
            fn $fa(&mut self, o: Self) {
                *self = *self $op o;
            }
        }
    };
}

pack_binop!(Add, add, +, AddAssign, add_assign);
pack_binop!(Sub, sub, -, SubAssign, sub_assign);
pack_binop!(Mul, mul, *, MulAssign, mul_assign);
pack_binop!(Div, div, /, DivAssign, div_assign);

impl<R: Real, const W: usize> Neg for Pack<R, W> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(
            #[cfg_attr(not(target_arch = "wasm32"), inline(always))]
            |a| -a,
        )
    }
}

/// A comparison of two [`Pack`]s. Natively it is made lane by lane where [`Lanewise::lw_select`]
/// consumes it: the compare and the choice in one expression per lane, which the compiler turns into a
/// vector compare and a blend (a `[bool; W]` between them went through bytes: on AVX-512 the mask
/// registers were rebuilt lane by lane, ≈ 7 % of the mechanics' time, BENCHMARKS.md). In wasm it is
/// the `[bool; W]` (there the deferred compare was ≈ 1 % slower). The same comparison per lane either
/// way, so the same choices and bits.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PackCmp<R: Real, const W: usize> {
    #[cfg(not(target_arch = "wasm32"))]
    a: [R; W],
    #[cfg(not(target_arch = "wasm32"))]
    b: [R; W],
    #[cfg(not(target_arch = "wasm32"))]
    op: CmpOp,
    #[cfg(target_arch = "wasm32")]
    holds: [bool; W],
    #[cfg(target_arch = "wasm32")]
    elem: core::marker::PhantomData<R>,
}

impl<R: Real, const W: usize> PackCmp<R, W> {
    #[inline(always)]
    fn new(a: [R; W], b: [R; W], op: CmpOp) -> Self {
        #[cfg(not(target_arch = "wasm32"))]
        return Self { a, b, op };
        #[cfg(target_arch = "wasm32")]
        return Self { holds: lanes!(|l| op.holds(a[l], b[l])), elem: core::marker::PhantomData };
    }

    /// Whether the comparison holds in lane `l`.
    #[inline(always)]
    fn lane(&self, l: usize) -> bool {
        #[cfg(not(target_arch = "wasm32"))]
        return self.op.holds(self.a[l], self.b[l]);
        #[cfg(target_arch = "wasm32")]
        return self.holds[l];
    }
}

/// The comparison of a [`PackCmp`].
#[derive(Clone, Copy, Debug)]
enum CmpOp {
    Gt,
    Ge,
    Lt,
}

impl CmpOp {
    #[inline(always)]
    fn holds<R: Real>(self, a: R, b: R) -> bool {
        match self {
            CmpOp::Gt => a > b,
            CmpOp::Ge => a >= b,
            CmpOp::Lt => a < b,
        }
    }
}

impl<R: Real, const W: usize> Lanewise for Pack<R, W> {
    type Elem = R;
    type Mask = PackCmp<R, W>;
    #[inline(always)]
    fn lw_splat(x: R) -> Self {
        Pack([x; W])
    }
    #[inline(always)]
    fn lw_gt(self, o: Self) -> PackCmp<R, W> {
        PackCmp::new(self.0, o.0, CmpOp::Gt)
    }
    #[inline(always)]
    fn lw_ge(self, o: Self) -> PackCmp<R, W> {
        PackCmp::new(self.0, o.0, CmpOp::Ge)
    }
    #[inline(always)]
    fn lw_lt(self, o: Self) -> PackCmp<R, W> {
        PackCmp::new(self.0, o.0, CmpOp::Lt)
    }
    #[inline(always)]
    fn lw_select(m: PackCmp<R, W>, a: Self, b: Self) -> Self {
        Pack(lanes!(|l| if m.lane(l) { a.0[l] } else { b.0[l] }))
    }
    #[inline(always)]
    fn lw_abs(self) -> Self {
        self.map(Real::abs)
    }
    #[inline(always)]
    fn lw_sqrt(self) -> Self {
        self.map(Real::sqrt)
    }
    #[inline(always)]
    fn lw_exp_nonpos(self) -> Self {
        self.map(R::exp_nonpos)
    }
    #[inline(always)]
    fn lw_atanh2_small(self) -> Self {
        self.map(R::atanh2_small)
    }
}
