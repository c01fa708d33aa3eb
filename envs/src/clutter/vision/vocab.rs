//! A vocabulary tree (Nistér & Stewénius, *Scalable Recognition with a
//! Vocabulary Tree*, CVPR 2006): hierarchical k-means over descriptors, and
//! TF-IDF scoring of documents (here: training views) against a query.
//!
//! Every node of the tree is a visual word. A document's vector holds, per
//! node, the number of its descriptors that pass through the node times the
//! node's weight `ln(N / N_i)` (`N` documents, `N_i` of them with a
//! descriptor through node `i`), normalised to unit L1 norm. A query is
//! scored against every document by the L1 distance of the normalised
//! vectors, computed from the inverted files of the nodes the query visits
//! (`|q − d|₁ = 2 + Σ_{q_i ≠ 0, d_i ≠ 0} (|q_i − d_i| − q_i − d_i)`); 0 is a
//! perfect match, 2 nothing in common.

use super::fpfh::{Descriptor, DIM};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// Tree shape and k-means settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TreeShape {
    pub branching: usize,
    pub depth: usize,
    pub iterations: usize,
}

/// One node: its centroid and children (empty: a leaf).
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    pub centroid: Descriptor,
    pub children: Vec<u32>,
}

/// The tree, its weights and the inverted files of the documents.
#[derive(Clone, Debug, PartialEq)]
pub struct VocabTree {
    /// Node 0 is the root (no word).
    pub nodes: Vec<Node>,
    pub weights: Vec<f32>,
    /// Per node: (document, its normalised weight at the node).
    pub inverted: Vec<Vec<(u32, f32)>>,
    pub documents: usize,
}

fn dist2(a: &Descriptor, b: &Descriptor) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

fn mean(set: &[&Descriptor]) -> Descriptor {
    let mut m = [0f32; DIM];
    for d in set {
        for (a, x) in m.iter_mut().zip(d.iter()) {
            *a += x;
        }
    }
    m.iter_mut().for_each(|a| *a /= set.len().max(1) as f32);
    m
}

/// k-means with k-means++ seeding (seeded), a fixed number of Lloyd
/// iterations; returns the centroids and each point's cluster.
fn kmeans(
    set: &[&Descriptor],
    k: usize,
    iterations: usize,
    rng: &mut StdRng,
) -> (Vec<Descriptor>, Vec<usize>) {
    let mut cents: Vec<Descriptor> = vec![*set[rng.random_range(0..set.len())]];
    let mut d2: Vec<f32> = set.iter().map(|d| dist2(d, &cents[0])).collect();
    while cents.len() < k {
        let total: f32 = d2.iter().sum();
        if total <= 0.0 {
            break; // fewer distinct points than k
        }
        let mut x = rng.random::<f32>() * total;
        let mut pick = set.len() - 1;
        for (i, &w) in d2.iter().enumerate() {
            if x < w {
                pick = i;
                break;
            }
            x -= w;
        }
        cents.push(*set[pick]);
        for (i, d) in set.iter().enumerate() {
            d2[i] = d2[i].min(dist2(d, cents.last().expect("just pushed")));
        }
    }
    let nearest = |d: &Descriptor, cents: &[Descriptor]| {
        (0..cents.len()).min_by(|&a, &b| dist2(d, &cents[a]).total_cmp(&dist2(d, &cents[b]))).expect("k > 0")
    };
    let mut assign: Vec<usize> = set.iter().map(|d| nearest(d, &cents)).collect();
    for _ in 0..iterations {
        for (c, cent) in cents.iter_mut().enumerate() {
            let members: Vec<&Descriptor> =
                set.iter().zip(&assign).filter(|(_, &a)| a == c).map(|(d, _)| *d).collect();
            if !members.is_empty() {
                *cent = mean(&members);
            }
        }
        let next: Vec<usize> = set.iter().map(|d| nearest(d, &cents)).collect();
        if next == assign {
            break;
        }
        assign = next;
    }
    (cents, assign)
}

impl VocabTree {
    /// Build the tree on every document's descriptors and index the documents.
    pub fn build(docs: &[Vec<Descriptor>], shape: TreeShape, seed: u64) -> VocabTree {
        let all: Vec<&Descriptor> = docs.iter().flatten().collect();
        let mut nodes = vec![Node { centroid: mean(&all), children: Vec::new() }];
        let mut rng = StdRng::seed_from_u64(seed);
        // Breadth-first splitting: (node, its descriptors, level).
        let mut queue = std::collections::VecDeque::from([(0usize, all, 0usize)]);
        while let Some((node, set, level)) = queue.pop_front() {
            if level >= shape.depth || set.len() < shape.branching.max(2) {
                continue;
            }
            let (cents, assign) = kmeans(&set, shape.branching, shape.iterations, &mut rng);
            if cents.len() < 2 {
                continue;
            }
            for (c, cent) in cents.into_iter().enumerate() {
                let id = nodes.len();
                nodes.push(Node { centroid: cent, children: Vec::new() });
                nodes[node].children.push(id as u32);
                let members: Vec<&Descriptor> =
                    set.iter().zip(&assign).filter(|(_, &a)| a == c).map(|(d, _)| *d).collect();
                queue.push_back((id, members, level + 1));
            }
        }
        let mut t = VocabTree {
            weights: vec![0.0; nodes.len()],
            inverted: vec![Vec::new(); nodes.len()],
            nodes,
            documents: docs.len(),
        };
        let counts: Vec<Vec<(u32, f32)>> = docs.iter().map(|d| t.counts(d)).collect();
        let mut df = vec![0usize; t.nodes.len()];
        for c in &counts {
            for &(n, _) in c {
                df[n as usize] += 1;
            }
        }
        for (w, &n) in t.weights.iter_mut().zip(&df) {
            *w = if n > 0 { (docs.len() as f32 / n as f32).ln() } else { 0.0 };
        }
        for (doc, c) in counts.iter().enumerate() {
            for (n, v) in t.vector(c) {
                t.inverted[n as usize].push((doc as u32, v));
            }
        }
        t
    }

    /// The nodes a descriptor passes through, root excluded.
    pub fn path(&self, d: &Descriptor) -> Vec<u32> {
        let mut out = Vec::new();
        let mut n = 0usize;
        while !self.nodes[n].children.is_empty() {
            let c = *self.nodes[n]
                .children
                .iter()
                .min_by(|&&a, &&b| {
                    dist2(d, &self.nodes[a as usize].centroid)
                        .total_cmp(&dist2(d, &self.nodes[b as usize].centroid))
                })
                .expect("an inner node has children");
            out.push(c);
            n = c as usize;
        }
        out
    }

    /// Per visited node, how many of `descs` pass through it (sorted by node).
    fn counts(&self, descs: &[Descriptor]) -> Vec<(u32, f32)> {
        let mut m: std::collections::BTreeMap<u32, f32> = Default::default();
        for d in descs {
            for n in self.path(d) {
                *m.entry(n).or_insert(0.0) += 1.0;
            }
        }
        m.into_iter().collect()
    }

    /// Counts x weights, L1-normalised (zero-weight nodes dropped).
    fn vector(&self, counts: &[(u32, f32)]) -> Vec<(u32, f32)> {
        let v: Vec<(u32, f32)> = counts
            .iter()
            .map(|&(n, c)| (n, c * self.weights[n as usize]))
            .filter(|&(_, x)| x > 0.0)
            .collect();
        let s: f32 = v.iter().map(|x| x.1).sum();
        if s <= 0.0 {
            return Vec::new();
        }
        v.into_iter().map(|(n, x)| (n, x / s)).collect()
    }

    /// The L1 distance (0..=2) of the query to every document.
    pub fn score(&self, descs: &[Descriptor]) -> Vec<f32> {
        let q = self.vector(&self.counts(descs));
        let mut s = vec![2.0f32; self.documents];
        for (n, qi) in q {
            for &(doc, di) in &self.inverted[n as usize] {
                s[doc as usize] += (qi - di).abs() - qi - di;
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn desc(seed: u64) -> Vec<Descriptor> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..40)
            .map(|_| {
                let mut d = [0f32; DIM];
                let centre = rng.random_range(0..DIM);
                d[centre] = 1.0;
                d[(centre + seed as usize) % DIM] += rng.random::<f32>();
                d
            })
            .collect()
    }

    #[test]
    fn a_document_is_nearest_to_itself_and_scores_lie_in_0_2() {
        let docs: Vec<Vec<Descriptor>> = (1..=6).map(desc).collect();
        let shape = TreeShape { branching: 4, depth: 3, iterations: 8 };
        let t = VocabTree::build(&docs, shape, 3);
        assert_eq!(t, VocabTree::build(&docs, shape, 3), "seeded: the same tree");
        for (i, d) in docs.iter().enumerate() {
            let s = t.score(d);
            assert!(s.iter().all(|x| (-1e-4..=2.0 + 1e-4).contains(x)), "{s:?}");
            assert!(s[i].abs() < 1e-4, "doc {i} against itself: {}", s[i]);
            let best = (0..s.len()).min_by(|&a, &b| s[a].total_cmp(&s[b])).unwrap();
            assert_eq!(best, i);
        }
    }
}
