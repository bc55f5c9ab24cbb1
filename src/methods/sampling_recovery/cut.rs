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
//!
//! [choice] With the per-row refinement on (step 9), the cut of Eq. 2 is then refined by the
//! splits that refinement would make at the probe rows ([`split_for_rows`]): a node whose
//! Lightcuts bound at some probe exceeds ε_row × the probe's unshadowed sum over the cut is
//! split, and its children tested the same way. A node that most of a slice's rows split costs
//! each of them two node evaluations with a shadow ray each; as columns, its children are
//! sampled and predicted like the others. On the many small lights at 128², 10k VPLs, α 0.01,
//! ε_row 0.02, most of the rows' splits had been of nodes that 256 or more of the slice's
//! rows split (per slice, e.g. 25 481 of 39 674 splits, in slices of 864 rows and 229 columns).
//! The nodes so split form the cut's families, the columns that stand for one node of Eq. 2's
//! cut; the refinement checks a row's guessed entries by their family's guessed U.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashSet};

use glam::Vec3;

use crate::color::luminance;
use crate::gather::GatherPoint;
use crate::light_tree::bounds::Receiver;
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
    /// The columns as ranges `lo..hi` covering them in order: the descendants of one node of
    /// Eq. 2's cut split by [`split_for_rows`] (one column where it was not split).
    pub families: Vec<(u32, u32)>,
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
    /// ε_row of the rows' refinement, whose splits the probes bring into the cut
    /// ([`split_for_rows`]); `None` (no refinement) leaves the cut of Eq. 2.
    pub row_epsilon: Option<f32>,
}

/// The doubly linked cut list, with Γ per slot and what Γ reads of each slot's node.
struct List {
    node: Vec<u32>,
    prev: Vec<u32>,
    next: Vec<u32>,
    gamma: Vec<f32>,
    version: Vec<u32>,
    /// What Γ needs of each slot's node, kept with the slot: the light tree's nodes are large
    /// and scattered in memory, and every split recomputes Γ for the slots within reach of it,
    /// each walking up to `max_walk` slots each way. (Read from the tree, and F_k looked up
    /// in a hash map by node, the cut phase was a third of the samples at 256², 100k VPLs,
    /// 256-row slices.)
    held: Vec<Held>,
}

/// A slot's node as Γ reads it.
struct Held {
    /// The node's intensity, and its luminance (the walk of Eq. 1).
    intensity: Vec3,
    lum: f32,
    leaf: bool,
    /// F_k at every probe: the largest material × geometry term (RGB, per channel, unit
    /// intensity) of the representatives of the node and of its descendants `sub_depth` levels
    /// down.
    at: Box<[Vec3]>,
    /// Its per-channel largest value over the probes.
    peak: Vec3,
}

impl Held {
    fn new(inputs: &CutInputs, node: u32) -> Self {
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
        let n = tree.node(node);
        Held {
            intensity: n.intensity,
            lum: n.lum(),
            leaf: n.is_leaf(),
            at,
            peak,
        }
    }
}

impl List {
    /// The list of `nodes` in order, Γ not yet computed.
    fn new(inputs: &CutInputs, nodes: &[u32]) -> Self {
        let n = nodes.len() as u32;
        List {
            node: nodes.to_vec(),
            prev: (0..n).map(|i| if i == 0 { NONE } else { i - 1 }).collect(),
            next: (0..n)
                .map(|i| if i + 1 == n { NONE } else { i + 1 })
                .collect(),
            gamma: vec![0.0; nodes.len()],
            version: vec![0; nodes.len()],
            held: nodes.iter().map(|&id| Held::new(inputs, id)).collect(),
        }
    }

    /// The slots of N(slot), walking the list (Eq. 1, capped), into `out` (cleared first).
    /// `lum` gives a slot's intensity (luminance).
    fn nearby(&self, lum: &impl Fn(u32) -> f32, slot: u32, max_walk: usize, out: &mut Vec<u32>) {
        let bound = 2.0 * lum(slot);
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
            let passed = walk().map(lum);
            out.extend(walk().take(reach(bound, passed, max_walk)));
        }
    }

    /// Γ of `slot`: its intensity on the largest borrowed F over N(slot) and the probes;
    /// `near` is scratch for N(slot).
    fn gamma(&self, slot: u32, max_walk: usize, near: &mut Vec<u32>) -> f32 {
        let intensity = self.held[slot as usize].intensity;
        let mut g = 0.0f32;
        self.nearby(&|s| self.held[s as usize].lum, slot, max_walk, near);
        for &k in near.iter() {
            let probed = &self.held[k as usize];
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
    let mut heap: BinaryHeap<_> = tree
        .roots
        .iter()
        .filter(|&&r| !tree.node(r).is_leaf())
        .map(|&r| brightness(tree, r))
        .collect();
    let mut brightest = Brightest {
        tree,
        split: HashSet::new(),
        count: tree.roots.len(),
    };
    refine(&mut brightest, &mut heap, size);
    expand(tree, &tree.roots, &brightest.split, brightest.count).0
}

/// The cut `nodes` with every node of `split` replaced by its children, recursively, in tree
/// order (`size` nodes in all), and each node's range of the result, its family.
fn expand(
    tree: &LightTree,
    nodes: &[u32],
    split: &HashSet<u32>,
    size: usize,
) -> (Vec<u32>, Vec<(u32, u32)>) {
    let mut out = Vec::with_capacity(size);
    let mut families = Vec::with_capacity(nodes.len());
    let mut stack = Vec::new();
    for &id in nodes {
        let lo = out.len() as u32;
        stack.push(id);
        while let Some(id) = stack.pop() {
            if split.contains(&id) {
                let [a, b] = tree.node(id).children;
                stack.push(b);
                stack.push(a);
            } else {
                out.push(id);
            }
        }
        families.push((lo, out.len() as u32));
    }
    (out, families)
}

/// The slice cut's refinement: entries are list slots keyed by Γ, with the slot's version
/// when pushed (an entry whose slot changed since is stale).
struct ByGamma<'a> {
    inputs: &'a CutInputs<'a>,
    list: List,
    /// Σ_j Γ_j.
    sum: f64,
    /// Scratch for a slot's N(j).
    near: Vec<u32>,
}

impl ByGamma<'_> {
    /// Recompute Γ of `slot` and push it if it can be split.
    fn refresh(&mut self, heap: &mut BinaryHeap<Ranked<u32, u32>>, slot: u32) {
        let list = &mut self.list;
        let g = list.gamma(slot, self.inputs.max_walk, &mut self.near);
        self.sum += g as f64 - list.gamma[slot as usize] as f64;
        list.gamma[slot as usize] = g;
        list.version[slot as usize] += 1;
        if !list.held[slot as usize].leaf {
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
        list.held[s as usize] = Held::new(inputs, left);
        list.held.push(Held::new(inputs, right));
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

/// [choice] The cut `nodes` refined for the rows' own refinement (step 9, ε_row = `epsilon`):
/// every node that some probe row would split there, its Lightcuts bound at the probe above
/// ε_row × the probe's estimate (the unshadowed sum over `nodes`, so an upper bound of its
/// radiance and the bar a little high), is split, and so are its children by the same test,
/// the largest ratio of bound to bar first, up to the cut cap. Returns the cut, in tree order,
/// and its families: the column ranges that replace each of `nodes`.
///
/// A node that many rows of the slice split costs each of them a split (two node evaluations,
/// a shadow ray each) and is cheaper as columns, whose visibility is sampled and predicted:
/// on the many small lights at 128², 10k VPLs, α 0.01, ε_row 0.02, most of the rows' splits
/// were of nodes that 256 or more of the slice's rows split.
fn split_for_rows(
    inputs: &CutInputs,
    nodes: Vec<u32>,
    epsilon: f32,
) -> (Vec<u32>, Vec<(u32, u32)>) {
    let tree = inputs.tree;
    let d_min2 = inputs.d_min2;
    // Each probe with the bar of its refinement; a probe that nothing lights splits nothing.
    let probes: Vec<(Receiver, f32)> = inputs
        .probes
        .iter()
        .filter_map(|p| {
            let m = &inputs.scene.materials[p.material as usize];
            let point = ShadingPoint::new(p, m);
            let total: Vec3 = nodes
                .iter()
                .map(|&id| point.unshadowed(&tree.node(id).representative(inputs.vpls), d_min2))
                .sum();
            let bar = epsilon * luminance(total);
            (bar > 0.0).then(|| (Receiver::new(p, m), bar))
        })
        .collect();
    // The largest ratio of a node's bound to a probe's bar: above 1, some probe splits it.
    let ratio = |id: u32| {
        let node = tree.node(id);
        if node.is_leaf() {
            return 0.0;
        }
        probes
            .iter()
            .map(|(r, bar)| r.bound(node, d_min2) / bar)
            .fold(0.0f32, f32::max)
    };
    let mut heap: BinaryHeap<Ranked<Reverse<u32>, ()>> = BinaryHeap::new();
    let consider = |heap: &mut BinaryHeap<_>, id: u32| {
        let key = ratio(id);
        if key > 1.0 {
            heap.push(Ranked {
                key,
                id: Reverse(id),
                item: (),
            });
        }
    };
    for &id in &nodes {
        consider(&mut heap, id);
    }
    let mut split = HashSet::new();
    let mut size = nodes.len();
    while size < inputs.max_cut {
        let Some(top) = heap.pop() else { break };
        let id = top.id.0;
        split.insert(id);
        size += 1;
        for child in tree.node(id).children {
            consider(&mut heap, child);
        }
    }
    // Each node replaced by its descendants where split, in tree order.
    expand(tree, &nodes, &split, size)
}

/// The cut of a slice.
pub fn cut(inputs: &CutInputs) -> SliceCut {
    let tree = inputs.tree;
    let list = List::new(inputs, &initial_cut(tree, inputs.initial_cut));
    let mut by_gamma = ByGamma {
        inputs,
        list,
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
    let mut nodes: Vec<u32> = Vec::with_capacity(list.node.len());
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
    let families = match inputs.row_epsilon {
        Some(epsilon) => {
            let (split, families) = split_for_rows(inputs, nodes, epsilon);
            nodes = split;
            families
        }
        None => (0..nodes.len() as u32).map(|j| (j, j + 1)).collect(),
    };
    let lum: Vec<f32> = nodes.iter().map(|&n| tree.node(n).lum()).collect();
    let nearby = (0..nodes.len())
        .map(|j| {
            let (l, r) = nearby_reach(&lum, j, inputs.max_walk);
            ((j - l) as u32, (j + r) as u32)
        })
        .collect();
    SliceCut {
        nodes,
        nearby,
        families,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::light_tree::Builder;
    use crate::light_tree::bounds::tests::coloured_materials;
    use crate::light_tree::tests::box_vpls;
    use crate::rng::{Domain, Rng};
    use crate::scene::{CameraSettings, Mesh, PointLight, SceneBuilder};
    use crate::warp::sample_sphere;

    /// A scene that only carries the diffuse and glossy materials of the bounds' tests.
    fn two_materials() -> Scene {
        let camera = CameraSettings {
            position: Vec3::new(0.5, 0.5, 5.0),
            target: Vec3::splat(0.5),
            up: Vec3::Y,
            fov_y_deg: 30.0,
            width: 4,
            height: 4,
            emission_spp: 1,
        };
        SceneBuilder::new("two-materials", camera)
            .mesh(Mesh {
                source: "two-materials".into(),
                positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
                triangles: vec![[0, 1, 2], [0, 1, 3]],
                material_of: vec![0, 1],
                materials: coloured_materials().to_vec(),
            })
            .point_light(PointLight {
                position: Vec3::splat(0.5),
                intensity: Vec3::ONE,
            })
            .build()
            .unwrap()
    }

    /// Every node split for the probe rows is one a probe would split (bound above ε_row ×
    /// its unshadowed total over the cut), every node left is one none would (short of the
    /// cap), and each family is its node's lights, in tree order.
    #[test]
    fn the_cut_holds_the_splits_of_every_probe_row() {
        let vpls = box_vpls(600, 4);
        let tree = LightTree::build(&vpls, Builder::Agglomerative, 1.7, 0);
        let scene = two_materials();
        let mut r = Rng::new(3, Domain::Method, 0);
        let probes: Vec<GatherPoint> = (0..16)
            .map(|i| {
                let normal = sample_sphere(r.next_f32(), r.next_f32());
                GatherPoint {
                    position: Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 0.8 + 0.1,
                    normal,
                    wo: normal,
                    material: i % 2,
                    prim: 0,
                    pixel: 0,
                    weight: 1.0,
                    offset: 0.0,
                }
            })
            .collect();
        let inputs = |max_cut| CutInputs {
            scene: &scene,
            tree: &tree,
            vpls: &vpls,
            probes: &probes,
            d_min2: 0.01,
            alpha: 0.01,
            max_cut,
            max_walk: 8,
            initial_cut: 64,
            sub_depth: 2,
            row_epsilon: Some(0.2),
        };
        let nodes = initial_cut(&tree, 64);
        let epsilon = 0.2;
        let bars: Vec<f32> = probes
            .iter()
            .map(|p| {
                let point = ShadingPoint::new(p, &scene.materials[p.material as usize]);
                let total: Vec3 = nodes
                    .iter()
                    .map(|&id| point.unshadowed(&tree.node(id).representative(&vpls), 0.01))
                    .sum();
                epsilon * luminance(total)
            })
            .collect();
        let wanted = |id: u32| {
            let node = tree.node(id);
            !node.is_leaf()
                && probes.iter().zip(&bars).any(|(p, &bar)| {
                    let m = &scene.materials[p.material as usize];
                    bar > 0.0 && Receiver::new(p, m).bound(node, 0.01) > bar
                })
        };
        let lights = |id: u32| {
            let node = tree.node(id);
            &tree.order[node.first as usize..(node.first + node.count) as usize]
        };
        let (out, families) = split_for_rows(&inputs(4096), nodes.clone(), epsilon);
        assert!(
            out.len() > nodes.len() + 20,
            "{} of {}",
            out.len(),
            nodes.len()
        );
        assert_eq!(families.len(), nodes.len());
        let mut end = 0;
        for (&id, &(lo, hi)) in nodes.iter().zip(&families) {
            assert_eq!(lo, end);
            end = hi;
            let family = &out[lo as usize..hi as usize];
            let joined: Vec<u32> = family.iter().flat_map(|&c| lights(c).to_vec()).collect();
            assert_eq!(joined, lights(id), "node {id}");
            assert_eq!(family.len() > 1, wanted(id), "node {id}");
        }
        assert_eq!(end as usize, out.len());
        for &id in &out {
            assert!(!wanted(id), "node {id} is left whole");
        }
        // Every split node is wanted: each family is its node split down the wanted nodes.
        let split = families.iter().filter(|(lo, hi)| hi - lo > 1).count();
        assert!(
            split > 0 && split < nodes.len(),
            "{split} of {} split",
            nodes.len()
        );
        let mut stack: Vec<u32> = nodes.clone();
        let mut kept = Vec::new();
        while let Some(id) = stack.pop() {
            if wanted(id) {
                stack.extend(tree.node(id).children);
            } else {
                kept.push(id);
            }
        }
        kept.sort_unstable();
        let mut sorted = out.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, kept);
        // The cap holds, and the full cut takes the same columns.
        let (capped, _) = split_for_rows(&inputs(nodes.len() + 5), nodes.clone(), epsilon);
        assert_eq!(capped.len(), nodes.len() + 5);
        let whole = cut(&CutInputs {
            alpha: 1.0,
            ..inputs(4096)
        });
        assert_eq!(whole.nodes, out);
        assert_eq!(whole.families, families);
        let plain = cut(&CutInputs {
            alpha: 1.0,
            row_epsilon: None,
            ..inputs(4096)
        });
        assert_eq!(plain.nodes, nodes);
        assert!(plain.families.iter().all(|&(lo, hi)| hi == lo + 1));
    }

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
            held: Vec::new(),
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
            list.nearby(
                &|s| lum[list.node[s as usize] as usize],
                slot,
                max_walk,
                &mut out,
            );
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
