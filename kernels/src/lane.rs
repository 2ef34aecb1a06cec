//! The `Lane` abstraction: one code path for the SIMD batches (`f64x8`, `f64x4`) and
//! the scalar reference (`f64`). Every per-pair formula in this crate is written once,
//! generic over `Lane`; the scalar instantiation is the reference the tests hold
//! the SIMD instantiation to.

use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};
use wide::{f64x4, f64x8};

/// A batch of `WIDTH` f64 values evaluated in lock-step.
pub trait Lane:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
{
    /// Comparison result, one flag per lane.
    type Mask: Copy;
    /// Number of pairs handled by one batch.
    const WIDTH: usize;

    fn splat(v: f64) -> Self;
    /// Loads `WIDTH` consecutive values from `s` starting at `i` (`s.len() >= i + WIDTH`).
    fn load(s: &[f64], i: usize) -> Self;
    fn lt(self, other: Self) -> Self::Mask;
    fn gt(self, other: Self) -> Self::Mask;
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `mask ? if_true : if_false`, lane by lane.
    fn select(mask: Self::Mask, if_true: Self, if_false: Self) -> Self;
    fn sqrt(self) -> Self;
    /// self · a + b, fused where the target has FMA (the same on both instantiations).
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// Nearest integer, halves away from zero.
    fn round(self) -> Self;
    fn abs(self) -> Self;
    fn max(self, other: Self) -> Self;
    /// One bit per lane, set where `mask` holds (lane 0 in bit 0).
    fn bitmask(mask: Self::Mask) -> u32;
    /// Sum over lanes, in a fixed order (results never depend on threads).
    fn sum(self) -> f64;
    /// `s[idx[0]], …, s[idx[WIDTH − 1]]` (`idx.len() >= WIDTH`; panics if an index is out
    /// of bounds).
    fn gather(s: &[f64], idx: &[u32]) -> Self;
    /// Writes `base + k` for every lane k set in `bits` (lane 0 in bit 0), in order, to the
    /// front of `out` (`out.len() >= WIDTH`; the slots after them are overwritten too), and
    /// returns how many: stream compaction of the lanes a mask keeps.
    fn compact(bits: u32, base: u32, out: &mut [u32]) -> usize;
    /// Writes the lanes to `out[..WIDTH]`.
    fn store(self, out: &mut [f64]);
}

impl Lane for f64 {
    type Mask = bool;
    const WIDTH: usize = 1;

    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn load(s: &[f64], i: usize) -> Self {
        s[i]
    }
    #[inline(always)]
    fn lt(self, other: Self) -> bool {
        self < other
    }
    #[inline(always)]
    fn gt(self, other: Self) -> bool {
        self > other
    }
    #[inline(always)]
    fn and(a: bool, b: bool) -> bool {
        a && b
    }
    #[inline(always)]
    fn select(mask: bool, if_true: Self, if_false: Self) -> Self {
        if mask {
            if_true
        } else {
            if_false
        }
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        if cfg!(target_feature = "fma") {
            f64::mul_add(self, a, b)
        } else {
            self * a + b
        }
    }
    #[inline(always)]
    fn round(self) -> Self {
        f64::round(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f64::max(self, other)
    }
    #[inline(always)]
    fn bitmask(mask: bool) -> u32 {
        u32::from(mask)
    }
    #[inline(always)]
    fn sum(self) -> f64 {
        self
    }
    #[inline(always)]
    fn gather(s: &[f64], idx: &[u32]) -> Self {
        s[idx[0] as usize]
    }
    #[inline(always)]
    fn compact(bits: u32, base: u32, out: &mut [u32]) -> usize {
        out[0] = base;
        (bits & 1) as usize
    }
    #[inline(always)]
    fn store(self, out: &mut [f64]) {
        out[0] = self;
    }
}

/// `Lane` for a `wide` vector of `$width` f64: one implementation for both batch widths.
macro_rules! simd_lane {
    ($vector:ident, $width:literal, $gather:path, $compact:path) => {
        impl Lane for $vector {
            type Mask = $vector;
            const WIDTH: usize = $width;

            #[inline(always)]
            fn splat(v: f64) -> Self {
                $vector::splat(v)
            }
            #[inline(always)]
            fn load(s: &[f64], i: usize) -> Self {
                let chunk: [f64; $width] = s[i..i + $width].try_into().expect("one batch");
                $vector::from(chunk)
            }
            #[inline(always)]
            fn lt(self, other: Self) -> $vector {
                self.simd_lt(other)
            }
            #[inline(always)]
            fn gt(self, other: Self) -> $vector {
                self.simd_gt(other)
            }
            #[inline(always)]
            fn and(a: $vector, b: $vector) -> $vector {
                a & b
            }
            #[inline(always)]
            fn select(mask: $vector, if_true: Self, if_false: Self) -> Self {
                mask.select(if_true, if_false)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                $vector::sqrt(self)
            }
            #[inline(always)]
            fn mul_add(self, a: Self, b: Self) -> Self {
                $vector::mul_add(self, a, b)
            }
            #[inline(always)]
            fn round(self) -> Self {
                $vector::round(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                $vector::abs(self)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                $vector::max(self, other)
            }
            #[inline(always)]
            fn bitmask(mask: $vector) -> u32 {
                mask.to_bitmask()
            }
            #[inline(always)]
            fn sum(self) -> f64 {
                batch_ops::pairwise_sum(self.to_array())
            }
            #[inline(always)]
            fn gather(s: &[f64], idx: &[u32]) -> Self {
                let idx: &[u32; $width] = idx[..$width].try_into().expect("one batch of indices");
                $vector::from($gather(s, idx))
            }
            #[inline(always)]
            fn compact(bits: u32, base: u32, out: &mut [u32]) -> usize {
                let out: &mut [u32; $width] =
                    (&mut out[..$width]).try_into().expect("one batch of slots");
                $compact(bits as u8, base, out);
                bits.count_ones() as usize
            }
            #[inline(always)]
            fn store(self, out: &mut [f64]) {
                out[..$width].copy_from_slice(&self.to_array());
            }
        }
    };
}

simd_lane!(f64x8, 8, batch_ops::gather8, batch_ops::compact8);
simd_lane!(f64x4, 4, batch_ops::gather, batch_ops::compact);

/// The gather, the stream compaction and the lane sum of the SIMD batches, which `wide`
/// does not provide: checked loads, and AVX-512 instructions where the build targets them
/// (one vector bounds check, the compress) or a table of kept lanes elsewhere (the same
/// results).
mod batch_ops {
    /// Sum over lanes in pairs, then pairs of pairs (a fixed order).
    #[inline(always)]
    pub fn pairwise_sum<const N: usize>(mut a: [f64; N]) -> f64 {
        const { assert!(N.is_power_of_two(), "pairs need a power-of-two width") };
        let mut n = N;
        while n > 1 {
            for k in 0..n / 2 {
                a[k] = a[2 * k] + a[2 * k + 1];
            }
            n /= 2;
        }
        a[0]
    }

    /// Eight loads, not the hardware gather: on the Skylake-class Xeon VMs of this
    /// project's benchmarks `vgatherdpd` costs 30–45 cycles (most likely the microcode that
    /// mitigates Gather Data Sampling; the guest cannot tell), while eight scalar loads and
    /// the inserts that pack them cost about a fifth of that (measured: the 21 fields of an
    /// MHD batch in 92 ns against 330–480 ns). The indices are checked against `s.len()` in
    /// one vector comparison.
    #[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
    #[inline(always)]
    pub fn gather8(s: &[f64], idx: &[u32; 8]) -> [f64; 8] {
        use core::arch::x86_64::*;
        let len = u32::try_from(s.len()).unwrap_or(u32::MAX);
        // SAFETY: AVX-512F is enabled at compile time (cfg above); `idx` holds 8 u32 (256
        // bits, unaligned load).
        let out_of_bounds = unsafe {
            let vi = _mm256_loadu_si256(idx.as_ptr().cast());
            _mm512_cmpge_epu64_mask(_mm512_cvtepu32_epi64(vi), _mm512_set1_epi64(i64::from(len)))
        };
        assert!(out_of_bounds == 0, "gather index out of bounds");
        // SAFETY: every index was checked below `s.len()` just above.
        idx.map(|i| unsafe { *s.get_unchecked(i as usize) })
    }

    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx512f")))]
    pub use self::gather as gather8;

    /// Loads, not the hardware gather (see [`gather8`]; on the AMD EPYC VM of 2026-12-17,
    /// with AVX2 and batches of 8, `vgatherdpd` made the MHD passes 4% slower than loads),
    /// the indices checked together through their maximum: one branch a batch, not one a
    /// lane (there, with batches of 4, as fast as a vector comparison of the indices).
    #[inline(always)]
    pub fn gather<const N: usize>(s: &[f64], idx: &[u32; N]) -> [f64; N] {
        let max = idx.iter().fold(0, |m, &i| m.max(i));
        assert!((max as usize) < s.len(), "gather index out of bounds");
        // SAFETY: every index is at most `max`, checked below `s.len()` just above.
        idx.map(|i| unsafe { *s.get_unchecked(i as usize) })
    }

    #[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
    #[inline(always)]
    pub fn compact8(bits: u8, base: u32, out: &mut [u32; 8]) {
        use core::arch::x86_64::*;
        // SAFETY: AVX-512F is enabled at compile time (cfg above); the store writes the
        // low 256 bits (8 u32) into `out`, which holds exactly 8.
        unsafe {
            let lanes = _mm512_add_epi32(
                _mm512_set1_epi32(base as i32),
                _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
            );
            let kept = _mm512_maskz_compress_epi32(u16::from(bits), lanes);
            _mm256_storeu_si256(out.as_mut_ptr().cast(), _mm512_castsi512_si256(kept));
        }
    }

    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx512f")))]
    pub use self::compact as compact8;

    #[inline(always)]
    pub fn compact<const N: usize>(bits: u8, base: u32, out: &mut [u32; N]) {
        // branchless: the table row of the mask lists its kept lanes (a vector add and store)
        let kept = &KEPT_LANES[usize::from(bits)];
        for k in 0..N {
            out[k] = base + kept[k];
        }
    }

    /// For every 8-bit mask, the lanes it keeps in order, then zeros (the first 16 rows
    /// serve batches of 4).
    static KEPT_LANES: [[u32; 8]; 256] = {
        let mut table = [[0u32; 8]; 256];
        let mut bits = 0;
        while bits < 256 {
            let (mut k, mut n) = (0, 0);
            while k < 8 {
                if bits >> k & 1 == 1 {
                    table[bits][n] = k as u32;
                    n += 1;
                }
                k += 1;
            }
            bits += 1;
        }
        table
    };
}

/// The SIMD batch type used by the production loops: one vector register of f64. Where the
/// build targets AVX2 but not AVX-512, batches of 8 (two registers) made the MHD passes
/// 1.11× slower than batches of 4, with the same index check (AMD EPYC, 2026-12-17, median
/// of six alternating rounds; the loops keep some twenty fields of a batch live, and at two
/// registers a field they likely spill, which was not checked).
#[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
pub type Simd = f64x8;
#[cfg(not(all(target_arch = "x86_64", target_feature = "avx512f")))]
pub type Simd = f64x4;

/// Minimum-image separation: `d − L round(d/L)` along one periodic axis (`inv_size` = 1/L);
/// `None` for an open axis.
#[inline(always)]
pub fn min_image<L: Lane>(d: L, period: Option<(f64, f64)>) -> L {
    match period {
        Some((size, inv_size)) => d - L::splat(size) * (d * L::splat(inv_size)).round(),
        None => d,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every mask compacts to the kept lanes in order, on every instantiation (for the SIMD
    /// batches, AVX-512 or the table, whichever this build compiled).
    fn compacts_the_masked_lanes_in_order<L: Lane>() {
        for bits in 0u32..1 << L::WIDTH {
            let width = L::WIDTH as u32;
            let kept: Vec<u32> = (0..width)
                .filter(|k| bits >> k & 1 == 1)
                .map(|k| 40 + k)
                .collect();
            let mut out = vec![u32::MAX; L::WIDTH];
            let n = L::compact(bits, 40, &mut out);
            assert_eq!(&out[..n], &kept[..], "mask {bits:08b}, width {width}");
            let mut scalar = Vec::new();
            for k in 0..width {
                let mut one = [u32::MAX];
                let n = <f64 as Lane>::compact(bits >> k, 40 + k, &mut one);
                scalar.extend_from_slice(&one[..n]);
            }
            assert_eq!(scalar, kept, "mask {bits:08b}, scalar");
        }
    }

    #[test]
    fn compact_keeps_the_masked_lanes_in_order() {
        compacts_the_masked_lanes_in_order::<f64x8>();
        compacts_the_masked_lanes_in_order::<f64x4>();
    }

    /// Reads `s[idx[k]]` into lane k, for every instantiation.
    fn gathers<L: Lane>(to_array: impl Fn(L) -> Vec<f64>) {
        let s: Vec<f64> = (0..20).map(|i| 0.5 * i as f64).collect();
        let idx = [19, 0, 3, 3, 7, 12, 1, 18];
        for batch in idx.chunks(L::WIDTH) {
            let g = to_array(L::gather(&s, batch));
            for (k, &i) in batch.iter().enumerate() {
                assert_eq!(g[k], s[i as usize]);
            }
        }
    }

    #[test]
    fn gather_reads_the_indexed_values() {
        gathers::<f64x8>(|g| g.to_array().to_vec());
        gathers::<f64x4>(|g| g.to_array().to_vec());
        gathers::<f64>(|g| vec![g]);
    }

    #[test]
    fn lane_sums_go_in_pairs() {
        let a = [1.0, 1e16, -1e16, 3.0, 0.5, 0.25, -1.0, 2.0];
        let pairs = ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
        assert_eq!(f64x8::from(a).sum(), pairs);
        let b = [a[0], a[1], a[2], a[3]];
        assert_eq!(f64x4::from(b).sum(), (b[0] + b[1]) + (b[2] + b[3]));
    }

    #[test]
    #[should_panic]
    fn gather_out_of_bounds_panics_8() {
        let s = [1.0; 8];
        <f64x8 as Lane>::gather(&s, &[0, 1, 2, 3, 4, 5, 6, 8]);
    }

    #[test]
    #[should_panic]
    fn gather_out_of_bounds_panics_4() {
        let s = [1.0; 8];
        <f64x4 as Lane>::gather(&s, &[0, 8, 2, 3]);
    }
}
