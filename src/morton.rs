//! Morton (Z-order) keys: positions quantised to 21 bits per axis, interleaved into a
//! 63-bit key. Sorting by (key, id) gives a cache order that depends only on positions
//! and ids, never on the previous order or on threads.

use rayon::prelude::*;

pub const BITS: u32 = 21;

/// Spreads the low 21 bits of `v` so that bit i lands at bit 3i.
#[inline]
fn spread(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | x << 32) & 0x1f00000000ffff;
    x = (x | x << 16) & 0x1f0000ff0000ff;
    x = (x | x << 8) & 0x100f00f00f00f00f;
    x = (x | x << 4) & 0x10c30c30c30c30c3;
    x = (x | x << 2) & 0x1249249249249249;
    x
}

/// Key of a position inside the box [lo, lo + size] (clamped to it).
#[inline]
pub fn key(p: [f64; 3], lo: [f64; 3], size: [f64; 3]) -> u64 {
    let scale = (1u64 << BITS) as f64;
    let mut k = 0;
    for d in 0..3 {
        let t = ((p[d] - lo[d]) / size[d] * scale).clamp(0.0, scale - 1.0) as u64;
        k |= spread(t) << (2 - d);
    }
    k
}

/// Keys of every particle and the order that sorts them by (key, id).
pub fn sort_order(
    pos: &[Vec<f64>; 3],
    id: &[u64],
    lo: [f64; 3],
    size: [f64; 3],
) -> (Vec<u64>, Vec<usize>) {
    let mut keyed: Vec<(u64, u64, usize)> = (0..id.len())
        .into_par_iter()
        .map(|i| (key([pos[0][i], pos[1][i], pos[2][i]], lo, size), id[i], i))
        .collect();
    keyed.par_sort_unstable();
    let keys = keyed.iter().map(|t| t.0).collect();
    let order = keyed.iter().map(|t| t.2).collect();
    (keys, order)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interleaves_bits() {
        let lo = [0.0; 3];
        let size = [1.0; 3];
        // the top octant digit of x is the key's bit 62, of y bit 61, of z bit 60
        assert_eq!(key([0.75, 0.25, 0.25], lo, size) >> 60, 0b100);
        assert_eq!(key([0.25, 0.75, 0.25], lo, size) >> 60, 0b010);
        assert_eq!(key([0.25, 0.25, 0.75], lo, size) >> 60, 0b001);
        assert_eq!(spread(0x1f_ffff).count_ones(), 21);
    }
}
