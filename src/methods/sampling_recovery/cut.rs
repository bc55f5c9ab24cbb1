//! Step 2, the slice's light cut: the columns of its reduced matrix (methods.md §2.2,
//! supplement §1).
//!
//! The cut is a doubly linked list of light-tree nodes in tree order, starting from the roots.
//! Each node j has Γ_j = I_j · max over k ∈ N(j) and over the probe rows of F_k(x) — the
//! material × geometry term of node k's representative, borrowed for j's intensity — where
//! N(j) is the supplement's Eq. 1: walk left and right from j while the summed intensity of the
//! nodes passed over stays ≤ 2 I_j. The node with the largest Γ_j is split, its two children
//! taking its place in the list, while Γ_j > α · Σ_j Γ_j (Eq. 2).
//!
//! [choice] The walk for N(j) goes at most `max_walk` nodes each way, so a split changes Γ only
//! for nodes within that many list positions, which are the ones recomputed; colour is kept per
//! channel until the luminance of `I_j ⊙ F_k(x)`.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

use glam::Vec3;

use crate::color::luminance;
use crate::gather::GatherPoint;
use crate::light_tree::{LightTree, NONE};
use crate::methods::refine::{Ranked, Refinement, refine};
use crate::scene::Scene;
use crate::shading::ShadingPoint;
use crate::vpl::Vpl;

/// A slice's cut: its columns in tree order and each one's neighbourhood N(j).
#[derive(Clone, Debug, Default)]
pub struct SliceCut {
    /// Light-tree node of each column, in tree order.
    pub nodes: Vec<u32>,
    /// N(j) of each column as an inclusive range of column indices.
    pub nearby: Vec<(u32, u32)>,
}

/// Eq. 1, one way: of the nodes met walking away from j (their intensities `passed`, nearest
/// first), how many belong to N(j) — those passed while their summed intensity stays ≤ `bound`
/// (2 I_j) — walking at most `max_walk`.
pub fn reach(bound: f32, passed: impl IntoIterator<Item = f32>, max_walk: usize) -> usize {
    let mut sum = 0.0;
    let mut n = 0;
    for lum in passed.into_iter().take(max_walk) {
        sum += lum;
        if sum > bound {
            break;
        }
        n += 1;
    }
    n
}

/// Eq. 1 on a sequence: from position `j`, how far N(j) reaches left and right (as counts of
/// positions), given intensities `lum` and at most `max_walk` positions each way.
pub fn nearby_reach(lum: &[f32], j: usize, max_walk: usize) -> (usize, usize) {
    let bound = 2.0 * lum[j];
    (
        reach(bound, lum[..j].iter().rev().copied(), max_walk),
        reach(bound, lum[j + 1..].iter().copied(), max_walk),
    )
}

/// What the cut needs to know about its slice.
pub struct CutInputs<'a> {
    /// The scene (for materials).
    pub scene: &'a Scene,
    /// The light tree.
    pub tree: &'a LightTree,
    /// The VPLs.
    pub vpls: &'a [Vpl],
    /// The probe rows.
    pub probes: &'a [GatherPoint],
    /// d_min².
    pub d_min2: f32,
    /// α of Eq. 2.
    pub alpha: f32,
    /// Most columns.
    pub max_cut: usize,
    /// Most list positions N(j) reaches each way.
    pub max_walk: usize,
    /// Size of the cut every slice starts from.
    pub initial_cut: usize,
    /// Levels below a node whose representatives also stand for it in F_k.
    pub sub_depth: usize,
}

/// The doubly linked cut list, with Γ per slot.
struct List {
    node: Vec<u32>,
    prev: Vec<u32>,
    next: Vec<u32>,
    gamma: Vec<f32>,
    version: Vec<u32>,
}

/// The hash of a node id for [`Borrowed`]'s cache: one multiplication (the constant of the
/// Fx hash), where the standard SipHash, made to resist chosen keys, cost the cut more than
/// its probes (ids here come from the tree, not from a user).
#[derive(Clone, Copy, Default)]
struct NodeHasher(u64);

impl Hasher for NodeHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }

    fn write_u32(&mut self, n: u32) {
        self.write_u64(n as u64);
    }

    fn write_u64(&mut self, n: u64) {
        self.0 = (self.0.rotate_left(5) ^ n).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

/// F_k over the probe rows (RGB, unit intensity), cached per node.
struct Borrowed<'a> {
    inputs: &'a CutInputs<'a>,
    cache: HashMap<u32, Probed, BuildHasherDefault<NodeHasher>>,
}

/// F_k at every probe, and its per-channel largest value over them.
struct Probed {
    at: Box<[Vec3]>,
    peak: Vec3,
}

impl Borrowed<'_> {
    /// F_k at every probe: the largest material × geometry term (RGB, per channel) of the
    /// representatives of `node` and of its descendants `sub_depth` levels down.
    fn get(&mut self, node: u32) -> &Probed {
        let inputs = self.inputs;
        self.cache.entry(node).or_insert_with(|| {
            let tree = inputs.tree;
            let mut reps = vec![tree.node(node).rep];
            let mut level = vec![node];
            for _ in 0..inputs.sub_depth {
                level = level
                    .iter()
                    .flat_map(|&n| {
                        let c = tree.node(n).children;
                        if c[0] == NONE { vec![] } else { c.to_vec() }
                    })
                    .collect();
                reps.extend(level.iter().map(|&n| tree.node(n).rep));
            }
            reps.sort_unstable();
            reps.dedup();
            let at: Box<[Vec3]> = inputs
                .probes
                .iter()
                .map(|p| {
                    let point = ShadingPoint::new(p, &inputs.scene.materials[p.material as usize]);
                    reps.iter().fold(Vec3::ZERO, |acc, &r| {
                        let rep = Vpl {
                            intensity: Vec3::ONE,
                            ..inputs.vpls[r as usize]
                        };
                        acc.max(point.unshadowed(&rep, inputs.d_min2))
                    })
                })
                .collect();
            // `f.max(a)`, not `a.max(f)`: a NaN channel of f is not taken into the peak.
            let peak = at.iter().fold(Vec3::ZERO, |a, &f| f.max(a));
            Probed { at, peak }
        })
    }
}

impl List {
    /// The slots of N(slot), walking the list (Eq. 1, capped), into `out` (cleared first).
    /// `lum` gives a node's intensity (luminance).
    fn nearby(&self, lum: &impl Fn(u32) -> f32, slot: u32, max_walk: usize, out: &mut Vec<u32>) {
        let bound = 2.0 * lum(self.node[slot as usize]);
        out.clear();
        out.push(slot);
        for dir in [&self.prev, &self.next] {
            let walk = || {
                std::iter::successors(Some(slot), |&s| {
                    Some(dir[s as usize]).filter(|&t| t != NONE)
                })
                .skip(1)
                .take(max_walk)
            };
            let passed = walk().map(|s| lum(self.node[s as usize]));
            out.extend(walk().take(reach(bound, passed, max_walk)));
        }
    }

    /// Γ of `slot`: its intensity on the largest borrowed F over N(slot) and the probes;
    /// `near` is scratch for N(slot).
    fn gamma(
        &self,
        inputs: &CutInputs,
        borrowed: &mut Borrowed,
        slot: u32,
        near: &mut Vec<u32>,
    ) -> f32 {
        let intensity = inputs.tree.node(self.node[slot as usize]).intensity;
        let mut g = 0.0f32;
        let lum = |n: u32| inputs.tree.node(n).lum();
        self.nearby(&lum, slot, inputs.max_walk, near);
        for &k in near.iter() {
            let probed = borrowed.get(self.node[k as usize]);
            // Intensities and F are ≥ 0 and luminance is monotone in each channel (also as
            // rounded): a node whose peak cannot raise the maximum has no probe that can.
            if luminance(intensity * probed.peak) <= g {
                continue;
            }
            for &f in &probed.at {
                g = g.max(luminance(intensity * f));
            }
        }
        g
    }
}

/// The cut every slice starts from: the roots, the brightest node split until there are
/// `size` nodes (or only leaves), in tree order.
///
/// [choice] Γ_j looks at node j's representative (and its neighbours'), so a coarse node whose
/// representative happens not to light the probe rows — the root, seen from the ceiling, when
/// its representative is on the downward-facing lamp — would never be split. Starting below the
/// root, from the brightest clusters, gives the borrowing of Eq. 1 something to borrow from.
pub fn initial_cut(tree: &LightTree, size: usize) -> Vec<u32> {
    /// Splits the brightest node (ties: the larger id, `Reverse`) until the cut has `size`.
    struct Brightest<'a> {
        tree: &'a LightTree,
        split: HashSet<u32>,
        count: usize,
    }
    impl Refinement for Brightest<'_> {
        type Id = Reverse<u32>;
        type Item = ();
        fn size(&self, _: usize) -> usize {
            self.count
        }
        fn is_fine(&self, _: &Ranked<Reverse<u32>, ()>) -> bool {
            false
        }
        fn split(
            &mut self,
            e: Ranked<Reverse<u32>, ()>,
            heap: &mut BinaryHeap<Ranked<Reverse<u32>, ()>>,
        ) {
            let id = e.id.0;
            self.split.insert(id);
            self.count += 1;
            for c in self.tree.node(id).children {
                if !self.tree.node(c).is_leaf() {
                    heap.push(brightness(self.tree, c));
                }
            }
        }
    }
    fn brightness(tree: &LightTree, id: u32) -> Ranked<Reverse<u32>, ()> {
        Ranked {
            key: tree.node(id).lum(),
            id: Reverse(id),
            item: (),
        }
    }
    let mut cut: Vec<u32> = tree.roots.clone();
    let mut heap: BinaryHeap<_> = tree
        .roots
        .iter()
        .filter(|&&r| !tree.node(r).is_leaf())
        .map(|&r| brightness(tree, r))
        .collect();
    let mut brightest = Brightest {
        tree,
        split: HashSet::new(),
        count: cut.len(),
    };
    refine(&mut brightest, &mut heap, size);
    let (split, count) = (brightest.split, brightest.count);
    // Expand the split nodes, keeping tree order.
    let mut out = Vec::with_capacity(count);
    let mut stack: Vec<u32> = cut.drain(..).rev().collect();
    while let Some(id) = stack.pop() {
        if split.contains(&id) {
            let [a, b] = tree.node(id).children;
            stack.push(b);
            stack.push(a);
        } else {
            out.push(id);
        }
    }
    out
}

/// The slice cut's refinement: entries are list slots keyed by Γ, with the slot's version
/// when pushed (an entry whose slot changed since is stale).
struct ByGamma<'a> {
    inputs: &'a CutInputs<'a>,
    list: List,
    borrowed: Borrowed<'a>,
    /// Σ_j Γ_j.
    sum: f64,
    /// Scratch for a slot's N(j).
    near: Vec<u32>,
}

impl ByGamma<'_> {
    /// Recompute Γ of `slot` and push it if it can be split.
    fn refresh(&mut self, heap: &mut BinaryHeap<Ranked<u32, u32>>, slot: u32) {
        let list = &mut self.list;
        let g = list.gamma(self.inputs, &mut self.borrowed, slot, &mut self.near);
        self.sum += g as f64 - list.gamma[slot as usize] as f64;
        list.gamma[slot as usize] = g;
        list.version[slot as usize] += 1;
        if !self.inputs.tree.node(list.node[slot as usize]).is_leaf() {
            heap.push(Ranked {
                key: g,
                id: slot,
                item: list.version[slot as usize],
            });
        }
    }
}

impl Refinement for ByGamma<'_> {
    type Id = u32;
    type Item = u32;

    fn size(&self, _: usize) -> usize {
        self.list.node.len()
    }

    fn is_stale(&self, e: &Ranked<u32, u32>) -> bool {
        e.item != self.list.version[e.id as usize]
    }

    fn is_fine(&self, largest: &Ranked<u32, u32>) -> bool {
        (largest.key as f64) <= self.inputs.alpha as f64 * self.sum
    }

    fn split(&mut self, e: Ranked<u32, u32>, heap: &mut BinaryHeap<Ranked<u32, u32>>) {
        let inputs = self.inputs;
        let list = &mut self.list;
        let s = e.id;
        let [left, right] = inputs.tree.node(list.node[s as usize]).children;
        let t = list.node.len() as u32;
        let after = list.next[s as usize];
        list.node[s as usize] = left;
        list.node.push(right);
        list.prev.push(s);
        list.next.push(after);
        list.gamma.push(0.0);
        list.version.push(0);
        list.next[s as usize] = t;
        if after != NONE {
            list.prev[after as usize] = t;
        }
        // Γ changes for the children and for every node whose N can reach them.
        let mut first = s;
        for _ in 0..=inputs.max_walk {
            match list.prev[first as usize] {
                NONE => break,
                p => first = p,
            }
        }
        let mut slot = first;
        let mut past = 0;
        loop {
            self.refresh(heap, slot);
            if slot == t || past > 0 {
                past += 1;
            }
            if past > inputs.max_walk + 1 {
                break;
            }
            match self.list.next[slot as usize] {
                NONE => break,
                n => slot = n,
            }
        }
    }
}

/// The cut of a slice.
pub fn cut(inputs: &CutInputs) -> SliceCut {
    let tree = inputs.tree;
    let mut list = List {
        node: Vec::new(),
        prev: Vec::new(),
        next: Vec::new(),
        gamma: Vec::new(),
        version: Vec::new(),
    };
    for (i, &root) in initial_cut(tree, inputs.initial_cut).iter().enumerate() {
        list.node.push(root);
        list.prev.push(if i == 0 { NONE } else { i as u32 - 1 });
        list.next.push(NONE);
        if i > 0 {
            list.next[i - 1] = i as u32;
        }
        list.gamma.push(0.0);
        list.version.push(0);
    }
    let mut by_gamma = ByGamma {
        inputs,
        list,
        borrowed: Borrowed {
            inputs,
            cache: HashMap::default(),
        },
        sum: 0.0,
        near: Vec::new(),
    };
    let mut heap = BinaryHeap::new();
    for slot in 0..by_gamma.list.node.len() as u32 {
        by_gamma.refresh(&mut heap, slot);
    }
    // Eq. 2: split the largest Γ_j while it exceeds α Σ Γ_j.
    refine(&mut by_gamma, &mut heap, inputs.max_cut);
    let list = by_gamma.list;
    // The list in order, and N(j) as column ranges.
    let mut nodes = Vec::with_capacity(list.node.len());
    let mut slot = 0u32;
    while list.prev[slot as usize] != NONE {
        slot = list.prev[slot as usize];
    }
    loop {
        nodes.push(list.node[slot as usize]);
        match list.next[slot as usize] {
            NONE => break,
            n => slot = n,
        }
    }
    let lum: Vec<f32> = nodes.iter().map(|&n| tree.node(n).lum()).collect();
    let nearby = (0..nodes.len())
        .map(|j| {
            let (l, r) = nearby_reach(&lum, j, inputs.max_walk);
            ((j - l) as u32, (j + r) as u32)
        })
        .collect();
    SliceCut { nodes, nearby }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearby_sets_of_the_supplements_figure_1() {
        // Nodes j−3 … j+2 with intensities (8, 4, 2, 2, 2, 2); j is position 3.
        let lum = [8.0, 4.0, 2.0, 2.0, 2.0, 2.0];
        let set = |j: usize| {
            let (l, r) = nearby_reach(&lum, j, 16);
            ((j - l) as i32 - 3, (j + r) as i32 - 3)
        };
        assert_eq!(set(1), (-3, 2), "N(j−2) = {{j−3 … j+2}}");
        assert_eq!(set(2), (-2, 1), "N(j−1) = {{j−2 … j+1}}");
        assert_eq!(set(3), (-1, 2), "N(j) = {{j−1 … j+2}}");
        assert_eq!(set(4), (-1, 2), "N(j+1) = {{j−1 … j+2}}");
        // The walk cap holds.
        assert_eq!(nearby_reach(&lum, 1, 1), (1, 1));
    }

    #[test]
    fn the_cut_lists_walk_gives_figure_1_too() {
        // The same six nodes as a doubly linked list, in an order the slots do not follow (as
        // after splits): node k at slot order[k].
        let lum = [8.0f32, 4.0, 2.0, 2.0, 2.0, 2.0];
        let order = [3u32, 0, 5, 1, 4, 2];
        let mut list = List {
            node: vec![0; 6],
            prev: vec![NONE; 6],
            next: vec![NONE; 6],
            gamma: vec![0.0; 6],
            version: vec![0; 6],
        };
        for (k, &slot) in order.iter().enumerate() {
            list.node[slot as usize] = k as u32;
            if k > 0 {
                list.prev[slot as usize] = order[k - 1];
                list.next[order[k - 1] as usize] = slot;
            }
        }
        let nearby = |slot: u32, max_walk: usize| {
            let mut out = vec![7, 7];
            list.nearby(&|n| lum[n as usize], slot, max_walk, &mut out);
            out
        };
        let set = |j: usize| {
            let mut nodes: Vec<i32> = nearby(order[j], 16)
                .iter()
                .map(|&s| list.node[s as usize] as i32 - 3)
                .collect();
            nodes.sort_unstable();
            nodes
        };
        assert_eq!(set(1), vec![-3, -2, -1, 0, 1, 2], "N(j−2)");
        assert_eq!(set(2), vec![-2, -1, 0, 1], "N(j−1)");
        assert_eq!(set(3), vec![-1, 0, 1, 2], "N(j)");
        assert_eq!(set(4), vec![-1, 0, 1, 2], "N(j+1)");
        assert_eq!(nearby(order[1], 1).len(), 3, "walk cap");
    }
}
