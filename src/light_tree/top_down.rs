//! Top-down build: split the VPLs recursively by binned planes in (position, normal) space,
//! choosing the plane that minimises the children's summed Lightcuts metric.
//!
//! A subtree over k VPLs has 2k − 1 nodes, so the tree is written straight into depth-first
//! pre-order (a node's left child follows it, its right child follows the left subtree), and
//! halves are built in parallel into disjoint slices.

use glam::Vec3;

use super::{Cone, NONE, RawTree, metric};
use crate::color::luminance;
use crate::vpl::{Vpl, VplKind};

/// Bins per dimension.
const BINS: usize = 12;

/// What a bin (or a run of bins) accumulates.
#[derive(Clone, Copy)]
struct Stats {
    lum: f32,
    lo: Vec3,
    hi: Vec3,
    nlo: Vec3,
    nhi: Vec3,
    count: u32,
}

impl Stats {
    const EMPTY: Stats = Stats {
        lum: 0.0,
        lo: Vec3::INFINITY,
        hi: Vec3::NEG_INFINITY,
        nlo: Vec3::INFINITY,
        nhi: Vec3::NEG_INFINITY,
        count: 0,
    };

    fn add(&mut self, v: &Vpl) {
        self.lum += luminance(v.intensity);
        self.lo = self.lo.min(v.position);
        self.hi = self.hi.max(v.position);
        self.nlo = self.nlo.min(v.normal);
        self.nhi = self.nhi.max(v.normal);
        self.count += 1;
    }

    fn merge(a: Stats, b: Stats) -> Stats {
        Stats {
            lum: a.lum + b.lum,
            lo: a.lo.min(b.lo),
            hi: a.hi.max(b.hi),
            nlo: a.nlo.min(b.nlo),
            nhi: a.nhi.max(b.nhi),
            count: a.count + b.count,
        }
    }

    /// The metric, with the normal cone estimated from the box of normals.
    fn cost(&self, kind: VplKind, c: f32) -> f32 {
        if self.count == 0 {
            return 0.0;
        }
        let diag2 = if kind == VplKind::Directional {
            0.0
        } else {
            (self.hi - self.lo).length_squared()
        };
        let cone = match kind {
            VplKind::Omni => return self.lum * diag2,
            _ => cone_of_normal_box(self.nlo, self.nhi),
        };
        metric(self.lum, diag2, &cone, c)
    }
}

/// A cone holding every unit vector in the box `[lo, hi]` (approximately: from its corners).
fn cone_of_normal_box(lo: Vec3, hi: Vec3) -> Cone {
    let mid = 0.5 * (lo + hi);
    if mid.length_squared() < 1e-12 {
        return Cone::SPHERE;
    }
    let axis = mid.normalize();
    let mut cos_half = 1.0f32;
    for i in 0..8 {
        let p = Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        let l = p.length();
        cos_half = cos_half.min(if l > 0.0 { axis.dot(p) / l } else { -1.0 });
    }
    Cone { axis, cos_half }
}

/// The coordinate of VPL `v` in split dimension `d` (0–2 position, 3–5 normal).
fn coord(v: &Vpl, d: usize) -> f32 {
    if d < 3 {
        v.position[d]
    } else {
        v.normal[d - 3]
    }
}

/// Build over `members` (all of one kind).
pub(crate) fn build(vpls: &[Vpl], members: &[u32], c: f32) -> RawTree {
    let mut idx = members.to_vec();
    let mut children = vec![[NONE; 2]; 2 * idx.len() - 1];
    let kind = vpls[idx[0] as usize].kind;
    subtree(vpls, kind, c, &mut idx, &mut children, 0);
    RawTree { children, root: 0 }
}

/// Fill `out` (2k − 1 slots, the first at global index `base`) with the subtree over `idx`.
fn subtree(vpls: &[Vpl], kind: VplKind, c: f32, idx: &mut [u32], out: &mut [[u32; 2]], base: u32) {
    if idx.len() == 1 {
        out[0] = [NONE, idx[0]];
        return;
    }
    let mid = split(vpls, kind, c, idx);
    let left_nodes = 2 * mid - 1;
    out[0] = [base + 1, base + 1 + left_nodes as u32];
    let (left_idx, right_idx) = idx.split_at_mut(mid);
    let (left_out, right_out) = out[1..].split_at_mut(left_nodes);
    let (lb, rb) = (base + 1, base + 1 + left_nodes as u32);
    if idx_len_large(left_idx.len() + right_idx.len()) {
        rayon::join(
            || subtree(vpls, kind, c, left_idx, left_out, lb),
            || subtree(vpls, kind, c, right_idx, right_out, rb),
        );
    } else {
        subtree(vpls, kind, c, left_idx, left_out, lb);
        subtree(vpls, kind, c, right_idx, right_out, rb);
    }
}

fn idx_len_large(n: usize) -> bool {
    n > 4096
}

/// Reorder `idx` so that the best split is at the returned position (0 < mid < len).
fn split(vpls: &[Vpl], kind: VplKind, c: f32, idx: &mut [u32]) -> usize {
    let dims: &[usize] = match kind {
        VplKind::Oriented => &[0, 1, 2, 3, 4, 5],
        VplKind::Omni => &[0, 1, 2],
        VplKind::Directional => &[3, 4, 5],
    };
    let mut best: Option<(f32, usize, f32, f32)> = None; // (cost, dim, lo, scale)
    let mut best_bin = 0;
    for &d in dims {
        let (lo, hi) = idx
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &i| {
                let x = coord(&vpls[i as usize], d);
                (lo.min(x), hi.max(x))
            });
        if hi - lo <= 1e-9 * lo.abs().max(hi.abs()).max(1.0) {
            continue;
        }
        let scale = BINS as f32 / (hi - lo);
        let mut bins = [Stats::EMPTY; BINS];
        for &i in idx.iter() {
            let v = &vpls[i as usize];
            let b = (((coord(v, d) - lo) * scale) as usize).min(BINS - 1);
            bins[b].add(v);
        }
        let mut suffix = [Stats::EMPTY; BINS];
        let mut acc = Stats::EMPTY;
        for b in (0..BINS).rev() {
            acc = Stats::merge(acc, bins[b]);
            suffix[b] = acc;
        }
        let mut prefix = Stats::EMPTY;
        for b in 0..BINS - 1 {
            prefix = Stats::merge(prefix, bins[b]);
            let right = suffix[b + 1];
            if prefix.count == 0 || right.count == 0 {
                continue;
            }
            let cost = prefix.cost(kind, c) + right.cost(kind, c);
            if best.is_none_or(|(bc, ..)| cost < bc) {
                best = Some((cost, d, lo, scale));
                best_bin = b;
            }
        }
    }
    let Some((_, d, lo, scale)) = best else {
        // Every coordinate equal (say, many VPLs of one point light): halve by index.
        return idx.len() / 2;
    };
    let in_left =
        |i: u32| (((coord(&vpls[i as usize], d) - lo) * scale) as usize).min(BINS - 1) <= best_bin;
    let mut mid = 0;
    for k in 0..idx.len() {
        if in_left(idx[k]) {
            idx.swap(k, mid);
            mid += 1;
        }
    }
    if mid == 0 || mid == idx.len() {
        idx.len() / 2
    } else {
        mid
    }
}
