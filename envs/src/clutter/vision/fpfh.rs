//! Local shape descriptors of a point cloud: normals by PCA over radius
//! neighbours, keypoints by uniform (voxel) sampling, and Fast Point Feature
//! Histograms (Rusu, Blodow & Beetz, *Fast Point Feature Histograms (FPFH)
//! for 3D Registration*, ICRA 2009) at the keypoints.
//!
//! For a pair of points `p_s, p_t` with normals `n_s, n_t` (the source is
//! the one whose normal makes the smaller angle with the line between them)
//! and `d = p_t − p_s`, the Darboux frame is `u = n_s`, `v = u × d/|d|`,
//! `w = u × v`, and the pair's features are `α = v·n_t`, `φ = u·d/|d|` and
//! `θ = atan2(w·n_t, u·n_t)`. A point's simplified histogram (SPFH) bins the
//! three over its neighbours within the feature radius ([`BINS`] bins each);
//! its FPFH adds its neighbours' SPFHs weighted by the inverse distance,
//! `FPFH(p) = SPFH(p) + 1/k Σ SPFH(q_k)/|p − q_k|`, and each of the three
//! sub-histograms is normalised to sum 1.
//!
//! A descriptor has room for a fourth histogram of [`BINS`] bins, the
//! colours of the neighbourhood ([`colour_histogram`]), as the colour
//! variant of the authors' classifier appends colour to its PFH (PCL's
//! PFHRGB); left at zero it changes no distance, so a descriptor without
//! colour is the plain FPFH.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// Bins per angular feature.
pub const BINS: usize = 11;
/// Length of a descriptor: three angular histograms and one of colour.
pub const DIM: usize = 4 * BINS;
/// Where the colour histogram starts.
pub const COLOUR_AT: usize = 3 * BINS;

/// Hue bins of the colour histogram; the rest are grey levels.
pub const HUES: usize = 8;

/// The colour histogram of `colours` (linear RGB), [`BINS`] bins summing
/// to 1 (all zero without colours): each colour adds its HSV saturation `s`
/// to its hue's bin (of [`HUES`] over the circle) and `1 − s` to its grey
/// level's (by value, of the `BINS − HUES` others). Hue and saturation do
/// not change with the light's intensity, so a face turned from the light
/// keeps its hue.
pub fn colour_histogram(colours: impl IntoIterator<Item = [f32; 3]>) -> [f32; BINS] {
    let mut h = [0f32; BINS];
    let mut n = 0.0;
    for [r, g, b] in colours {
        let (max, min) = (r.max(g).max(b), r.min(g).min(b));
        let s = if max > 1e-3 { (max - min) / max } else { 0.0 };
        if max - min > 1e-6 {
            let hue = if max == r {
                ((g - b) / (max - min)).rem_euclid(6.0)
            } else if max == g {
                (b - r) / (max - min) + 2.0
            } else {
                (r - g) / (max - min) + 4.0
            };
            h[((hue / 6.0 * HUES as f32) as usize).min(HUES - 1)] += s;
        }
        let greys = BINS - HUES;
        h[HUES + ((max * greys as f32) as usize).min(greys - 1)] += 1.0 - s;
        n += 1.0;
    }
    if n > 0.0 {
        h.iter_mut().for_each(|x| *x /= n);
    }
    h
}

/// A descriptor.
pub type Descriptor = [f32; DIM];

type P = [f32; 3];

fn sub(a: P, b: P) -> P {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: P, b: P) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: P, b: P) -> P {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: P) -> f32 {
    dot(a, a).sqrt()
}

/// A cloud with a k-d tree over it.
pub struct Cloud {
    pub points: Vec<P>,
    tree: ImmutableKdTree<f32, 3>,
}

impl Cloud {
    pub fn new(points: Vec<P>) -> Cloud {
        let tree = ImmutableKdTree::new_from_slice(&points);
        Cloud { points, tree }
    }

    /// Indices of the points within `r` of `q` (including a point at `q`).
    pub fn within(&self, q: P, r: f32) -> Vec<usize> {
        let mut v: Vec<usize> = self
            .tree
            .within_unsorted::<SquaredEuclidean>(&q, r * r)
            .into_iter()
            .map(|n| n.item as usize)
            .collect();
        // The tree returns neighbours in no fixed order; sums over them must not depend on it.
        v.sort_unstable();
        v
    }

    /// Unit normals by PCA of the neighbours within `r` (the eigenvector of
    /// the smallest eigenvalue of their covariance), turned towards
    /// `viewpoint`; `None` where fewer than 3 neighbours.
    pub fn normals(&self, r: f32, viewpoint: P) -> Vec<Option<P>> {
        let all: Vec<Vec<usize>> = self.points.iter().map(|&p| self.within(p, r)).collect();
        self.normals_from(&all, r, viewpoint)
    }

    /// [`Cloud::normals`] from precomputed neighbour lists (of any radius
    /// at least `r`; farther neighbours are left out).
    pub fn normals_from(&self, neighbours: &[Vec<usize>], r: f32, viewpoint: P) -> Vec<Option<P>> {
        self.points
            .iter()
            .zip(neighbours)
            .map(|(&p, nb)| {
                let nb: Vec<usize> = nb
                    .iter()
                    .copied()
                    .filter(|&j| dot(sub(self.points[j], p), sub(self.points[j], p)) <= r * r)
                    .collect();
                if nb.len() < 3 {
                    return None;
                }
                let n = nb.len() as f64;
                let mut mean = [0f64; 3];
                for &i in &nb {
                    for (m, x) in mean.iter_mut().zip(self.points[i]) {
                        *m += f64::from(x) / n;
                    }
                }
                let mut c = nalgebra::Matrix3::<f64>::zeros();
                for &i in &nb {
                    let d = nalgebra::Vector3::from_fn(|k, _| f64::from(self.points[i][k]) - mean[k]);
                    c += d * d.transpose();
                }
                let e = nalgebra::SymmetricEigen::new(c);
                let k = e.eigenvalues.imin();
                let v = e.eigenvectors.column(k);
                let mut nrm = [v[0] as f32, v[1] as f32, v[2] as f32];
                let l = norm(nrm);
                if l.is_nan() || l <= 0.0 {
                    return None;
                }
                nrm = nrm.map(|x| x / l);
                if dot(nrm, sub(viewpoint, p)) < 0.0 {
                    nrm = nrm.map(|x| -x);
                }
                Some(nrm)
            })
            .collect()
    }

    /// The centroid of the points in each occupied voxel of side `voxel`, in
    /// voxel order (a uniform-density cloud, whatever the distance it was
    /// seen from), and the mean colour of each voxel's points.
    pub fn downsample_coloured(points: &[P], colours: &[[f32; 3]], voxel: f32) -> (Vec<P>, Vec<[f32; 3]>) {
        type Cell = ([f64; 3], [f64; 3], u32);
        let mut cells: std::collections::BTreeMap<(i32, i32, i32), Cell> = Default::default();
        for (p, c) in points.iter().zip(colours) {
            let key =
                ((p[0] / voxel).floor() as i32, (p[1] / voxel).floor() as i32, (p[2] / voxel).floor() as i32);
            let e = cells.entry(key).or_insert(([0.0; 3], [0.0; 3], 0));
            for (s, x) in e.0.iter_mut().zip(p) {
                *s += f64::from(*x);
            }
            for (s, x) in e.1.iter_mut().zip(c) {
                *s += f64::from(*x);
            }
            e.2 += 1;
        }
        let mean = |s: &[f64; 3], n: u32| s.map(|x| (x / f64::from(n)) as f32);
        cells.values().map(|(p, c, n)| (mean(p, *n), mean(c, *n))).unzip()
    }

    /// One point per occupied voxel of side `voxel`: the point nearest the
    /// voxel's centroid, in order of first appearance.
    pub fn keypoints(&self, voxel: f32, valid: &[bool]) -> Vec<usize> {
        let mut cells: std::collections::BTreeMap<(i32, i32, i32), Vec<usize>> = Default::default();
        for (i, p) in self.points.iter().enumerate().filter(|(i, _)| valid[*i]) {
            let key =
                ((p[0] / voxel).floor() as i32, (p[1] / voxel).floor() as i32, (p[2] / voxel).floor() as i32);
            cells.entry(key).or_default().push(i);
        }
        let mut out: Vec<usize> = cells
            .values()
            .map(|v| {
                let n = v.len() as f32;
                let c = v.iter().fold([0.0; 3], |a, &i| {
                    let p = self.points[i];
                    [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]
                });
                *v.iter()
                    .min_by(|&&a, &&b| {
                        norm(sub(self.points[a], c)).total_cmp(&norm(sub(self.points[b], c))).then(a.cmp(&b))
                    })
                    .expect("a voxel holds a point")
            })
            .collect();
        out.sort_unstable();
        out
    }

    /// FPFH descriptors at `keys` over neighbours within `r`; a keypoint
    /// without a normal, or without a neighbour that has one, gets none.
    pub fn fpfh(&self, normals: &[Option<P>], keys: &[usize], r: f32) -> Vec<(usize, Descriptor)> {
        self.fpfh_with(normals, keys, r, vec![None; self.points.len()])
    }

    /// [`Cloud::fpfh`] with some points' neighbour lists within `r` known.
    pub fn fpfh_with(
        &self,
        normals: &[Option<P>],
        keys: &[usize],
        r: f32,
        mut neighbours: Vec<Option<Vec<usize>>>,
    ) -> Vec<(usize, Descriptor)> {
        let n = self.points.len();
        // The SPFH of every keypoint and of every neighbour of one.
        let mut need = vec![false; n];
        for &k in keys.iter().filter(|&&k| normals[k].is_some()) {
            need[k] = true;
            let nb = neighbours[k].get_or_insert_with(|| self.within(self.points[k], r));
            for &q in nb.iter() {
                need[q] = true;
            }
        }
        let mut spfh: Vec<Descriptor> = vec![[0.0; DIM]; n];
        for i in (0..n).filter(|&i| need[i]) {
            let nb = neighbours[i].get_or_insert_with(|| self.within(self.points[i], r));
            spfh[i] = self.spfh(i, nb, normals);
        }
        let mut out = Vec::new();
        for &k in keys {
            if normals[k].is_none() {
                continue;
            }
            let nb = neighbours[k].as_deref().expect("computed above");
            let mut count = 0;
            let mut acc = [0f32; DIM];
            for &q in nb.iter().filter(|&&q| q != k && normals[q].is_some()) {
                let d = norm(sub(self.points[q], self.points[k]));
                if d <= 0.0 {
                    continue;
                }
                for (a, x) in acc.iter_mut().zip(&spfh[q]) {
                    *a += x / d;
                }
                count += 1;
            }
            if count == 0 {
                continue;
            }
            let mut f = spfh[k];
            for (x, a) in f.iter_mut().zip(acc) {
                *x += a / count as f32;
            }
            for h in f[..COLOUR_AT].chunks_mut(BINS) {
                let s: f32 = h.iter().sum();
                if s > 0.0 {
                    h.iter_mut().for_each(|x| *x /= s);
                }
            }
            out.push((k, f));
        }
        out
    }

    /// The simplified histogram of point `i` over its neighbours `nb`
    /// (normalised per feature).
    fn spfh(&self, i: usize, nb: &[usize], normals: &[Option<P>]) -> Descriptor {
        let mut h = [0f32; DIM];
        let Some(ni) = normals[i] else { return h };
        let bin = |x: f32, lo: f32, hi: f32| (((x - lo) / (hi - lo) * BINS as f32) as usize).min(BINS - 1);
        let mut n = 0;
        for &j in nb {
            let Some(nj) = normals[j] else { continue };
            if j == i {
                continue;
            }
            let Some((alpha, phi, theta)) = pair(self.points[i], ni, self.points[j], nj) else { continue };
            h[bin(theta, -std::f32::consts::PI, std::f32::consts::PI)] += 1.0;
            h[BINS + bin(alpha, -1.0, 1.0)] += 1.0;
            h[2 * BINS + bin(phi, -1.0, 1.0)] += 1.0;
            n += 1;
        }
        if n > 0 {
            h.iter_mut().for_each(|x| *x /= n as f32);
        }
        h
    }
}

/// The pair features (α, φ, θ) of two oriented points (see the module docs).
pub fn pair(ps: P, ns: P, pt: P, nt: P) -> Option<(f32, f32, f32)> {
    let d = sub(pt, ps);
    let l = norm(d);
    if l <= 0.0 {
        return None;
    }
    let dn = d.map(|x| x / l);
    // The source is the point whose normal is closer to the line between
    // them (the smaller angle: the larger |cos|).
    let (ns, nt, dn) =
        if dot(ns, dn).abs() < dot(nt, dn).abs() { (nt, ns, dn.map(|x| -x)) } else { (ns, nt, dn) };
    let v = cross(ns, dn);
    let lv = norm(v);
    if lv <= 1e-9 {
        return None;
    }
    let v = v.map(|x| x / lv);
    let w = cross(ns, v);
    Some((dot(v, nt), dot(ns, dn), dot(w, nt).atan2(dot(ns, nt))))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(n: usize, step: f32) -> Vec<P> {
        (0..n * n).map(|i| [(i % n) as f32 * step, 0.0, (i / n) as f32 * step]).collect()
    }

    #[test]
    fn normals_of_a_plane_face_the_viewpoint() {
        let c = Cloud::new(plane(10, 0.01));
        for n in c.normals(0.025, [0.05, 1.0, 0.05]).into_iter().flatten() {
            assert!((n[1] - 1.0).abs() < 1e-4, "{n:?}");
        }
        let below = c.normals(0.025, [0.05, -1.0, 0.05]);
        assert!(below.iter().flatten().all(|n| (n[1] + 1.0).abs() < 1e-4));
    }

    #[test]
    fn pair_features_by_hand() {
        // Two points on a plane with parallel normals: α = 0, φ = 0, θ = 0.
        let (a, p, t) = pair([0.0; 3], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]).unwrap();
        assert!(a.abs() < 1e-6 && p.abs() < 1e-6 && t.abs() < 1e-6);
        // The source's normal tilted towards the line: u = (0.6, 0.8, 0), v =
        // (0, 0, −1), w = (−0.8, 0.6, 0); so α = 0, φ = 0.6, θ = atan2(0.6, 0.8).
        let (a, p, t) = pair([0.0; 3], [0.6, 0.8, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]).unwrap();
        assert!(
            a.abs() < 1e-6 && (p - 0.6).abs() < 1e-6 && (t - 0.6f32.atan2(0.8)).abs() < 1e-6,
            "{a} {p} {t}"
        );
        // Parallel normals along the line: no frame.
        assert!(pair([0.0; 3], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]).is_none());
        // Symmetric in the two points (the source rule picks the same frame).
        let f = pair([0.0; 3], [0.0, 1.0, 0.0], [1.0, 0.2, 0.0], [0.6, 0.8, 0.0]);
        let g = pair([1.0, 0.2, 0.0], [0.6, 0.8, 0.0], [0.0; 3], [0.0, 1.0, 0.0]);
        assert_eq!(f, g);
    }

    #[test]
    fn fpfh_is_normalised_and_tells_a_plane_from_a_sphere() {
        let flat = Cloud::new(plane(12, 0.01));
        let nf = flat.normals(0.025, [0.06, 1.0, 0.06]);
        let mut sphere = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                let (t, p) = (i as f32 / 19.0 * 1.2, j as f32 / 20.0 * std::f32::consts::TAU);
                sphere.push([0.06 * t.sin() * p.cos(), 0.06 * t.cos(), 0.06 * t.sin() * p.sin()]);
            }
        }
        let round = Cloud::new(sphere);
        let ns = round.normals(0.025, [0.0, 1.0, 0.0]);
        let keys_f = flat.keypoints(0.03, &vec![true; flat.points.len()]);
        let keys_s = round.keypoints(0.03, &vec![true; round.points.len()]);
        let df = flat.fpfh(&nf, &keys_f, 0.03);
        let ds = round.fpfh(&ns, &keys_s, 0.03);
        assert!(!df.is_empty() && !ds.is_empty());
        for (_, d) in df.iter().chain(&ds) {
            for h in d[..COLOUR_AT].chunks(BINS) {
                assert!((h.iter().sum::<f32>() - 1.0).abs() < 1e-4);
            }
            assert!(d[COLOUR_AT..].iter().all(|&x| x == 0.0), "no colour asked for, none given");
        }
        // On a plane every pair has α = φ = θ = 0: all mass in the middle bins.
        let mid = BINS / 2;
        assert!(df.iter().all(|(_, d)| d[mid] > 0.99 && d[BINS + mid] > 0.99));
        assert!(ds.iter().all(|(_, d)| d[mid] < 0.9));
    }

    /// Hue and saturation do not change with the light: one albedo lit at
    /// any intensity fills the same hue bin; a grey fills grey bins only.
    #[test]
    fn colour_histograms_keep_hue_under_shading() {
        let red = [0.75, 0.12, 0.12];
        for lit in [0.35f32, 0.6, 1.0] {
            let h = colour_histogram([red.map(|c| c * lit)]);
            assert!((h.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{h:?}");
            assert!(h[0] > 0.8, "red's hue bin at light {lit}: {h:?}");
        }
        let blue = colour_histogram([[0.15, 0.25, 0.6]]);
        assert_eq!(blue.iter().take(HUES).enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0, 5);
        let grey = colour_histogram([[0.5, 0.5, 0.5], [0.2, 0.2, 0.2]]);
        assert!(
            grey[..HUES].iter().all(|&x| x == 0.0) && (grey[HUES..].iter().sum::<f32>() - 1.0).abs() < 1e-5
        );
        assert_eq!(colour_histogram(std::iter::empty()), [0.0; BINS]);
    }
}
