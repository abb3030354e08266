//! Two-lane f64 arithmetic for the batched pair kernel (`pair_batch`).
//!
//! Invariant: every lane operation is the IEEE-754 operation the scalar kernel performs (`+ − × ÷
//! √`, exact per lane; no fused multiply–add), comparisons follow the scalar operators, including
//! NaN (an unordered lane compares false, `ngt`/`nle` are their negations), and `max`/`min` return
//! the second operand when one is NaN, as `f64::max`/`f64::min` return the non-NaN one for the
//! constant second operands used here. So a lane computes bit for bit what the scalar code
//! computes when the operations are written in the same order. On x86-64 this is SSE2 (baseline,
//! no run-time dispatch): a 128-bit `sqrtpd`/`divpd` costs about as much as one scalar
//! `sqrtsd`/`divsd` on the target CPU, and roots and divisions bound the pair loop (README
//! "Engine performance"). Elsewhere a plain two-element array gives the same results.

use std::ops::{Add, Neg, Sub};

use super::Vec3;

#[cfg(target_arch = "x86_64")]
mod imp {
    use std::arch::x86_64::*;

    #[derive(Clone, Copy)]
    pub struct F2(pub __m128d);

    #[derive(Clone, Copy)]
    pub struct M2(pub __m128d);

    impl F2 {
        #[inline(always)]
        pub fn new(a: f64, b: f64) -> F2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { F2(_mm_set_pd(b, a)) }
        }
        #[inline(always)]
        pub fn splat(x: f64) -> F2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { F2(_mm_set1_pd(x)) }
        }
        #[inline(always)]
        pub fn lanes(self) -> [f64; 2] {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe {
                [
                    _mm_cvtsd_f64(self.0),
                    _mm_cvtsd_f64(_mm_unpackhi_pd(self.0, self.0)),
                ]
            }
        }
        #[inline(always)]
        pub fn sqrt(self) -> F2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { F2(_mm_sqrt_pd(self.0)) }
        }
        #[inline(always)]
        pub fn abs(self) -> F2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { F2(_mm_andnot_pd(_mm_set1_pd(-0.0), self.0)) }
        }
        #[inline(always)]
        pub fn max(self, o: F2) -> F2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { F2(_mm_max_pd(self.0, o.0)) }
        }
        #[inline(always)]
        pub fn min(self, o: F2) -> F2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { F2(_mm_min_pd(self.0, o.0)) }
        }
        #[inline(always)]
        pub fn gt(self, o: F2) -> M2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { M2(_mm_cmpgt_pd(self.0, o.0)) }
        }
        #[inline(always)]
        pub fn ge(self, o: F2) -> M2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { M2(_mm_cmpge_pd(self.0, o.0)) }
        }
        #[inline(always)]
        pub fn eq(self, o: F2) -> M2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { M2(_mm_cmpeq_pd(self.0, o.0)) }
        }
        #[inline(always)]
        pub fn nle(self, o: F2) -> M2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { M2(_mm_cmpnle_pd(self.0, o.0)) }
        }
    }

    macro_rules! binop {
        ($tr:ident, $m:ident, $op:ident) => {
            impl std::ops::$tr for F2 {
                type Output = F2;
                #[inline(always)]
                fn $m(self, o: F2) -> F2 {
                    // SAFETY: SSE2 is part of the x86-64 baseline.
                    unsafe { F2($op(self.0, o.0)) }
                }
            }
        };
    }
    binop!(Add, add, _mm_add_pd);
    binop!(Sub, sub, _mm_sub_pd);
    binop!(Mul, mul, _mm_mul_pd);
    binop!(Div, div, _mm_div_pd);

    impl std::ops::Neg for F2 {
        type Output = F2;
        #[inline(always)]
        fn neg(self) -> F2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { F2(_mm_xor_pd(self.0, _mm_set1_pd(-0.0))) }
        }
    }

    impl M2 {
        /// Lane-wise `if self { a } else { b }`.
        #[inline(always)]
        pub fn select(self, a: F2, b: F2) -> F2 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe {
                F2(_mm_or_pd(
                    _mm_and_pd(self.0, a.0),
                    _mm_andnot_pd(self.0, b.0),
                ))
            }
        }
        #[inline(always)]
        pub fn bits(self) -> u32 {
            // SAFETY: SSE2 is part of the x86-64 baseline.
            unsafe { _mm_movemask_pd(self.0) as u32 }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod imp {
    #[derive(Clone, Copy)]
    pub struct F2(pub [f64; 2]);

    #[derive(Clone, Copy)]
    pub struct M2(pub [bool; 2]);

    #[inline(always)]
    fn map(a: F2, f: impl Fn(f64) -> f64) -> F2 {
        F2([f(a.0[0]), f(a.0[1])])
    }

    #[inline(always)]
    fn zip(a: F2, b: F2, f: impl Fn(f64, f64) -> f64) -> F2 {
        F2([f(a.0[0], b.0[0]), f(a.0[1], b.0[1])])
    }

    #[inline(always)]
    fn cmp(a: F2, b: F2, f: impl Fn(f64, f64) -> bool) -> M2 {
        M2([f(a.0[0], b.0[0]), f(a.0[1], b.0[1])])
    }

    impl F2 {
        #[inline(always)]
        pub fn new(a: f64, b: f64) -> F2 {
            F2([a, b])
        }
        #[inline(always)]
        pub fn splat(x: f64) -> F2 {
            F2([x, x])
        }
        #[inline(always)]
        pub fn lanes(self) -> [f64; 2] {
            self.0
        }
        #[inline(always)]
        pub fn sqrt(self) -> F2 {
            map(self, f64::sqrt)
        }
        #[inline(always)]
        pub fn abs(self) -> F2 {
            map(self, f64::abs)
        }
        #[inline(always)]
        pub fn max(self, o: F2) -> F2 {
            zip(self, o, |a, b| if a > b { a } else { b })
        }
        #[inline(always)]
        pub fn min(self, o: F2) -> F2 {
            zip(self, o, |a, b| if a < b { a } else { b })
        }
        #[inline(always)]
        pub fn gt(self, o: F2) -> M2 {
            cmp(self, o, |a, b| a > b)
        }
        #[inline(always)]
        pub fn ge(self, o: F2) -> M2 {
            cmp(self, o, |a, b| a >= b)
        }
        #[inline(always)]
        pub fn eq(self, o: F2) -> M2 {
            cmp(self, o, |a, b| a == b)
        }
        #[inline(always)]
        pub fn nle(self, o: F2) -> M2 {
            cmp(self, o, |a, b| !(a <= b))
        }
    }

    macro_rules! binop {
        ($tr:ident, $m:ident, $op:tt) => {
            impl std::ops::$tr for F2 {
                type Output = F2;
                #[inline(always)]
                fn $m(self, o: F2) -> F2 {
                    zip(self, o, |a, b| a $op b)
                }
            }
        };
    }
    binop!(Add, add, +);
    binop!(Sub, sub, -);
    binop!(Mul, mul, *);
    binop!(Div, div, /);

    impl std::ops::Neg for F2 {
        type Output = F2;
        #[inline(always)]
        fn neg(self) -> F2 {
            map(self, |a| -a)
        }
    }

    impl M2 {
        #[inline(always)]
        pub fn select(self, a: F2, b: F2) -> F2 {
            F2([
                if self.0[0] { a.0[0] } else { b.0[0] },
                if self.0[1] { a.0[1] } else { b.0[1] },
            ])
        }
        #[inline(always)]
        pub fn bits(self) -> u32 {
            self.0[0] as u32 | (self.0[1] as u32) << 1
        }
    }
}

pub(crate) use imp::{F2, M2};

impl M2 {
    /// Some lane is set.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.bits() != 0
    }
    /// Both lanes are set.
    #[inline(always)]
    pub fn all(self) -> bool {
        self.bits() == 3
    }
    #[inline(always)]
    pub fn lane(self, k: usize) -> bool {
        self.bits() >> k & 1 != 0
    }
}

/// Two 3-vectors, one per lane. The products and sums are written in nalgebra's order (`dot` =
/// `(x·x' + y·y') + z·z'`, `cross` = `(y z' − z y', z x' − x z', x y' − y x')`), so that a lane
/// equals the `Vec3` expression it replaces.
#[derive(Clone, Copy)]
pub(crate) struct V2 {
    pub x: F2,
    pub y: F2,
    pub z: F2,
}

impl V2 {
    #[inline(always)]
    pub fn new(a: &Vec3, b: &Vec3) -> V2 {
        V2 {
            x: F2::new(a.x, b.x),
            y: F2::new(a.y, b.y),
            z: F2::new(a.z, b.z),
        }
    }
    #[inline(always)]
    pub fn zero() -> V2 {
        let z = F2::splat(0.0);
        V2 { x: z, y: z, z }
    }
    #[inline(always)]
    pub fn lanes(self) -> [Vec3; 2] {
        let ([x0, x1], [y0, y1], [z0, z1]) = (self.x.lanes(), self.y.lanes(), self.z.lanes());
        [Vec3::new(x0, y0, z0), Vec3::new(x1, y1, z1)]
    }
    #[inline(always)]
    pub fn dot(self, o: V2) -> F2 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    /// `|v|²`; nalgebra adds this to a zero, which changes no bit of a sum of squares.
    #[inline(always)]
    pub fn norm_squared(self) -> F2 {
        self.dot(self)
    }
    #[inline(always)]
    pub fn cross(self, o: V2) -> V2 {
        V2 {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }
    /// `s·v`, lane-wise.
    #[inline(always)]
    pub fn scale(self, s: F2) -> V2 {
        V2 {
            x: s * self.x,
            y: s * self.y,
            z: s * self.z,
        }
    }
    /// `v / s`, component by component (as nalgebra divides, not by a reciprocal).
    #[inline(always)]
    pub fn div(self, s: F2) -> V2 {
        V2 {
            x: self.x / s,
            y: self.y / s,
            z: self.z / s,
        }
    }
    #[inline(always)]
    pub fn select(m: M2, a: V2, b: V2) -> V2 {
        V2 {
            x: m.select(a.x, b.x),
            y: m.select(a.y, b.y),
            z: m.select(a.z, b.z),
        }
    }
}

impl Add for V2 {
    type Output = V2;
    #[inline(always)]
    fn add(self, o: V2) -> V2 {
        V2 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
}

impl Sub for V2 {
    type Output = V2;
    #[inline(always)]
    fn sub(self, o: V2) -> V2 {
        V2 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
}

impl Neg for V2 {
    type Output = V2;
    #[inline(always)]
    fn neg(self) -> V2 {
        V2 {
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }
}

/// Ask for the cache line holding `*x` ahead of use; a hint only, it changes no value. Used for
/// the contact histories of the pairs a range pre-filter kept, which are read a few dozen pair
/// evaluations later and otherwise miss the cache on first touch (a profile put ~5 % of a step
/// on that first load).
#[inline(always)]
pub(super) fn prefetch<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of the x86-64 baseline; a prefetch never faults.
    unsafe {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        _mm_prefetch::<_MM_HINT_T0>((x as *const T).cast::<i8>());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}
