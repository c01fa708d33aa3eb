//! Exact Euclidean distance transform in linear time (Felzenszwalb &
//! Huttenlocher, *Distance Transforms of Sampled Functions*, 2012), and the
//! paper's inverse distance map `1 / (1 + d)`.

use crate::grid::Grid;

/// Stand-in for +infinity in squared distances: larger than any squared
/// distance on a grid we can allocate, small enough that sums stay finite.
const FAR: f64 = 1e20;

/// 1-D squared distance transform of `f` (lower envelope of parabolas),
/// written to `d`. `v` and `z` are scratch buffers of length `n` and `n + 1`.
fn dt1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let fq = f[q] + (q * q) as f64;
        // Pop parabolas hidden by the new one; z[0] = -inf stops at k = 0.
        let s = loop {
            let p = v[k];
            let s = (fq - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            if s <= z[k] {
                k -= 1;
            } else {
                break s;
            }
        };
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let diff = q as f64 - p as f64;
        *dq = diff * diff + f[p];
    }
}

/// Reusable buffers for [`DistanceTransform::compute`], so the per-step feature
/// computation allocates nothing once warm.
#[derive(Default, Clone, Debug)]
pub struct DistanceTransform {
    f: Vec<f64>,
    d: Vec<f64>,
    v: Vec<usize>,
    z: Vec<f64>,
}

impl DistanceTransform {
    pub fn new() -> Self {
        Self::default()
    }

    /// Squared Euclidean distance from every cell to the nearest cell where
    /// `is_site` holds. Where there is no site at all every value is `>= 1e20`.
    pub fn squared(&mut self, sites: &Grid<bool>, out: &mut Grid<f64>) {
        let (rows, cols) = (sites.rows(), sites.cols());
        if out.rows() != rows || out.cols() != cols {
            *out = Grid::filled(rows, cols, 0.0);
        }
        let n = rows.max(cols);
        self.f.resize(n, 0.0);
        self.d.resize(n, 0.0);
        self.v.resize(n, 0);
        self.z.resize(n + 1, 0.0);
        let o = out.as_mut_slice();
        for (oi, &s) in o.iter_mut().zip(sites.as_slice()) {
            *oi = if s { 0.0 } else { FAR };
        }
        // Columns.
        for c in 0..cols {
            for r in 0..rows {
                self.f[r] = o[r * cols + c];
            }
            dt1d(&self.f[..rows], &mut self.d[..rows], &mut self.v[..rows], &mut self.z[..rows + 1]);
            for r in 0..rows {
                o[r * cols + c] = self.d[r];
            }
        }
        // Rows.
        for r in 0..rows {
            let row = &mut o[r * cols..(r + 1) * cols];
            self.f[..cols].copy_from_slice(row);
            dt1d(&self.f[..cols], &mut self.d[..cols], &mut self.v[..cols], &mut self.z[..cols + 1]);
            row.copy_from_slice(&self.d[..cols]);
        }
    }

    /// The paper's inverse distance transform: `1 / (1 + d)` with `d` the
    /// Euclidean distance to the nearest site; 0 everywhere if there is none.
    pub fn inverse(&mut self, sites: &Grid<bool>, out: &mut Grid<f64>) {
        self.squared(sites, out);
        for v in out.as_mut_slice() {
            *v = if *v >= FAR * 0.5 { 0.0 } else { 1.0 / (1.0 + v.sqrt()) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(sites: &Grid<bool>) -> Vec<f64> {
        let pts: Vec<_> = (0..sites.len()).filter(|&i| sites.as_slice()[i]).collect();
        (0..sites.len())
            .map(|i| {
                let a = sites.cell(i);
                pts.iter()
                    .map(|&j| {
                        let b = sites.cell(j);
                        let dr = a.row as f64 - b.row as f64;
                        let dc = a.col as f64 - b.col as f64;
                        dr * dr + dc * dc
                    })
                    .fold(FAR, f64::min)
            })
            .collect()
    }

    #[test]
    fn single_site() {
        let mut s = Grid::filled(5, 7, false);
        s[crate::grid::Cell::new(2, 3)] = true;
        let mut out = Grid::filled(1, 1, 0.0);
        DistanceTransform::new().squared(&s, &mut out);
        assert_eq!(out[crate::grid::Cell::new(0, 0)], 4.0 + 9.0);
        assert_eq!(out[crate::grid::Cell::new(2, 3)], 0.0);
        DistanceTransform::new().inverse(&s, &mut out);
        assert_eq!(out[crate::grid::Cell::new(2, 3)], 1.0);
        assert_eq!(out[crate::grid::Cell::new(2, 4)], 0.5);
    }

    #[test]
    fn no_sites_gives_zero_inverse() {
        let s = Grid::filled(3, 3, false);
        let mut out = Grid::filled(3, 3, 0.0);
        DistanceTransform::new().inverse(&s, &mut out);
        assert!(out.as_slice().iter().all(|&v| v == 0.0));
    }

    proptest! {
        #[test]
        fn matches_brute_force(rows in 1usize..12, cols in 1usize..12, bits in proptest::collection::vec(any::<u8>(), 144)) {
            let data: Vec<bool> = (0..rows * cols).map(|i| bits[i] < 40).collect();
            let s = Grid::from_vec(rows, cols, data).unwrap();
            let mut out = Grid::filled(rows, cols, 0.0);
            DistanceTransform::new().squared(&s, &mut out);
            let b = brute(&s);
            for (x, y) in out.as_slice().iter().zip(&b) {
                if *y < FAR { prop_assert!((x - y).abs() < 1e-9, "{x} vs {y}"); } else { prop_assert!(*x >= FAR * 0.5); }
            }
        }
    }
}
