//! The light tree: a binary tree over the VPLs, the column space of every clustering method.
//!
//! A node holds the total intensity of its VPLs (RGB), their bounding box and the bounding cone
//! of their normals, and a *representative* VPL, chosen among its children's representatives
//! with probability ∝ intensity (Walter et al. 2005). VPLs of different kinds (oriented, omni,
//! directional) live in separate trees, whose roots form the forest [`LightTree::roots`].
//!
//! Nodes are stored in depth-first pre-order and leaves in tree order, so a node's VPLs are
//! the contiguous range `order[first .. first + count]`, and the nodes of any cut, read left to
//! right, are neighbours in space — the ordering the main method's cut list relies on.
//!
//! Two builders, chosen by [`Builder`]:
//! - [`Builder::Agglomerative`]: bottom-up greedy merging of the pair with the smallest
//!   Lightcuts metric `I · (diag² + c² (1 − cos θ)²)`, with candidate neighbours from a
//!   Morton-ordered window (locally-ordered clustering, Walter et al. 2008; Meister & Bittner
//!   2018);
//! - [`Builder::TopDown`]: binned splits that minimise the children's summed metric.

mod agglomerative;
pub mod bounds;
pub mod cone;
mod top_down;

use glam::Vec3;

pub use cone::Cone;
use cone::ConeFrame;

use rayon::prelude::*;

use crate::color::luminance;
use crate::rng::{Domain, Rng};
use crate::vpl::{Vpl, VplKind};

/// Marks a missing child.
pub const NONE: u32 = u32::MAX;

/// A node of the light tree.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    /// Total intensity of the node's VPLs.
    pub intensity: Vec3,
    /// Bounding box of their positions (minimum corner).
    pub lo: Vec3,
    /// Bounding box of their positions (maximum corner).
    pub hi: Vec3,
    /// Bounding cone of their normals (oriented), directions to the light (directional), or
    /// the sphere (omni).
    pub cone: Cone,
    /// The cone's frame, for its bounds against many boxes.
    pub frame: ConeFrame,
    /// The kind of every VPL below.
    pub kind: VplKind,
    /// The representative VPL (index into the VPL array).
    pub rep: u32,
    /// Children, or `[NONE; 2]` for a leaf.
    pub children: [u32; 2],
    /// First leaf position in [`LightTree::order`].
    pub first: u32,
    /// Number of VPLs below.
    pub count: u32,
}

impl Node {
    /// Whether this is a single VPL.
    pub fn is_leaf(&self) -> bool {
        self.children[0] == NONE
    }

    /// Luminance of the total intensity.
    pub fn lum(&self) -> f32 {
        luminance(self.intensity)
    }

    /// Length of the bounding box's diagonal.
    pub fn diagonal(&self) -> f32 {
        (self.hi - self.lo).max(Vec3::ZERO).length()
    }

    /// The node's representative VPL (of `vpls`, the VPLs the tree was built over), carrying
    /// the node's total intensity: the one VPL that stands for the cluster in a cut.
    #[inline]
    pub fn representative(&self, vpls: &[Vpl]) -> Vpl {
        Vpl {
            intensity: self.intensity,
            ..vpls[self.rep as usize]
        }
    }
}

/// Which algorithm builds the tree.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Builder {
    /// Bottom-up greedy merging (the Lightcuts build).
    #[default]
    Agglomerative,
    /// Top-down binned splits.
    TopDown,
}

impl Builder {
    /// Every builder.
    pub const ALL: [Builder; 2] = [Builder::Agglomerative, Builder::TopDown];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Builder::Agglomerative => "agglomerative",
            Builder::TopDown => "top-down",
        }
    }

    /// What it is, for `--help`.
    pub fn help(self) -> &'static str {
        match self {
            Builder::Agglomerative => "bottom-up greedy merging on the Lightcuts metric",
            Builder::TopDown => "top-down binned splits",
        }
    }

    /// Other names it goes by (none).
    pub fn aliases(self) -> &'static [&'static str] {
        &[]
    }
}

crate::choice::named_choice!(Builder, "light tree builder");

/// The light tree (a forest: one tree per VPL kind present).
#[derive(Clone, Debug)]
pub struct LightTree {
    /// Nodes in depth-first pre-order.
    pub nodes: Vec<Node>,
    /// Roots, one per VPL kind present, in the order oriented, omni, directional.
    pub roots: Vec<u32>,
    /// VPL indices in tree order.
    pub order: Vec<u32>,
    /// The metric's orientation weight c (the scene's diagonal).
    pub c: f32,
}

/// A tree as builders make it: children only, in any order.
pub(crate) struct RawTree {
    /// `children[i]` of raw node i; a leaf has `[NONE, vpl]`.
    pub children: Vec<[u32; 2]>,
    pub root: u32,
}

/// Nodes per subtree of `raw`, by raw id (found without recursion: trees may be deep).
fn subtree_sizes(raw: &RawTree) -> Vec<u32> {
    let mut sizes = vec![0u32; raw.children.len()];
    // Post-order: a node is sized when it comes off the stack the second time.
    let mut stack = vec![(raw.root, false)];
    while let Some((r, children_done)) = stack.pop() {
        let [a, b] = raw.children[r as usize];
        if a == NONE {
            sizes[r as usize] = 1;
        } else if children_done {
            sizes[r as usize] = 1 + sizes[a as usize] + sizes[b as usize];
        } else {
            stack.push((r, true));
            stack.push((b, false));
            stack.push((a, false));
        }
    }
    sizes
}

/// Both sides of a node need this many nodes for its subtrees to be laid out in parallel.
const PARALLEL_NODES: u32 = 4096;

/// What [`LightTree::append`] lays a raw tree out with.
struct Layout<'a> {
    raw: &'a RawTree,
    sizes: &'a [u32],
    vpls: &'a [Vpl],
    seed: u64,
}

impl Layout<'_> {
    /// Lay the subtree of raw node `r` out in pre-order into `nodes` (its slice, node id `id`
    /// first) and its leaves' VPLs into `order` (from leaf position `first`).
    fn fill(&self, r: u32, nodes: &mut [Node], order: &mut [u32], id: u32, first: u32) {
        let [a, b] = self.raw.children[r as usize];
        let (size_a, size_b) = if a == NONE {
            (0, 0)
        } else {
            (self.sizes[a as usize], self.sizes[b as usize])
        };
        if size_a < PARALLEL_NODES || size_b < PARALLEL_NODES {
            self.fill_serial(r, nodes, order, id, first);
            return;
        }
        let (head, rest) = nodes.split_at_mut(1);
        let (left, right) = rest.split_at_mut(size_a as usize);
        // A full binary tree of k nodes has (k + 1) / 2 leaves.
        let leaves_a = size_a.div_ceil(2);
        let (order_a, order_b) = order.split_at_mut(leaves_a as usize);
        let (id_a, id_b) = (id + 1, id + 1 + size_a);
        rayon::join(
            || self.fill(a, left, order_a, id_a, first),
            || self.fill(b, right, order_b, id_b, first + leaves_a),
        );
        head[0] = self.internal(id, [id_a, id_b], &left[0], &right[0]);
    }

    /// [`fill`](Self::fill) on one thread, without recursion: ids in pre-order from a stack,
    /// then the internal nodes from their children, last id first.
    fn fill_serial(&self, r: u32, nodes: &mut [Node], order: &mut [u32], id: u32, first: u32) {
        let mut next = 0usize;
        let mut leaves = 0usize;
        let mut stack = vec![(r, NONE, 0usize)];
        while let Some((r, parent, side)) = stack.pop() {
            let at = next;
            next += 1;
            if parent != NONE {
                nodes[parent as usize].children[side] = id + at as u32;
            }
            let [a, b] = self.raw.children[r as usize];
            if a == NONE {
                let v = &self.vpls[b as usize];
                let cone = leaf_cone(v);
                order[leaves] = b;
                nodes[at] = Node {
                    intensity: v.intensity,
                    lo: v.position,
                    hi: v.position,
                    cone,
                    frame: ConeFrame::new(&cone),
                    kind: v.kind,
                    rep: b,
                    children: [NONE; 2],
                    first: first + leaves as u32,
                    count: 1,
                };
                leaves += 1;
            } else {
                // Right pushed first so that the left child is visited (and numbered) first.
                stack.push((b, at as u32, 1));
                stack.push((a, at as u32, 0));
            }
        }
        // Children have larger ids than their parents: fill internal nodes in reverse.
        for at in (0..next).rev() {
            let [a, b] = nodes[at].children;
            if a == NONE {
                continue;
            }
            let (na, nb) = (nodes[(a - id) as usize], nodes[(b - id) as usize]);
            nodes[at] = self.internal(id + at as u32, [a, b], &na, &nb);
        }
    }

    /// Internal node `id` with children `children`, `na` and `nb`: their sums and the union of
    /// their bounds; its representative is `na`'s with probability I_a / (I_a + I_b)
    /// (luminance), from the stream keyed by its id.
    fn internal(&self, id: u32, children: [u32; 2], na: &Node, nb: &Node) -> Node {
        let cone = Cone::union(na.cone, nb.cone);
        let (la, lb) = (na.lum(), nb.lum());
        let mut rng = Rng::new(self.seed, Domain::LightTree, id as u64);
        let u = rng.next_f32() * (la + lb);
        Node {
            intensity: na.intensity + nb.intensity,
            lo: na.lo.min(nb.lo),
            hi: na.hi.max(nb.hi),
            cone,
            frame: ConeFrame::new(&cone),
            kind: na.kind,
            rep: if la + lb > 0.0 && u >= la {
                nb.rep
            } else {
                na.rep
            },
            children,
            first: na.first,
            count: na.count + nb.count,
        }
    }
}

/// The Lightcuts metric of a cluster: `I · (diag² + c² (1 − cos θ)²)`.
pub(crate) fn metric(lum: f32, diag2: f32, cone: &Cone, c: f32) -> f32 {
    let one_minus_cos = 1.0 - cone.cos_half;
    lum * (diag2 + c * c * one_minus_cos * one_minus_cos)
}

/// The cone of a single VPL.
pub(crate) fn leaf_cone(v: &Vpl) -> Cone {
    match v.kind {
        VplKind::Omni => Cone::SPHERE,
        _ => Cone::direction(v.normal),
    }
}

impl LightTree {
    /// Build the tree over `vpls` with `builder`; `c` weighs orientation against size (the
    /// Lightcuts paper uses the scene's diagonal) and `seed` keys the choice of representatives.
    pub fn build(vpls: &[Vpl], builder: Builder, c: f32, seed: u64) -> LightTree {
        let mut tree = LightTree {
            nodes: Vec::with_capacity(2 * vpls.len()),
            roots: Vec::new(),
            order: Vec::with_capacity(vpls.len()),
            c,
        };
        for kind in [VplKind::Oriented, VplKind::Omni, VplKind::Directional] {
            let members: Vec<u32> = (0..vpls.len() as u32)
                .filter(|&i| vpls[i as usize].kind == kind)
                .collect();
            if members.is_empty() {
                continue;
            }
            // Omni lights have no orientation to weigh; directional ones no position.
            let raw = match builder {
                Builder::Agglomerative => agglomerative::build(vpls, &members, c),
                Builder::TopDown => top_down::build(vpls, &members, c),
            };
            let root = tree.append(vpls, &raw, seed);
            tree.roots.push(root);
        }
        tree
    }

    /// Append a raw tree in depth-first pre-order, computing each node's sums, bounds and
    /// representative (keyed by `seed` and the node's id). Subtrees on both sides of a node
    /// with at least [`PARALLEL_NODES`] nodes each are laid out in parallel, into disjoint
    /// slices; each node is made from its children alone, so the result does not depend on
    /// the thread count.
    fn append(&mut self, vpls: &[Vpl], raw: &RawTree, seed: u64) -> u32 {
        let root = self.nodes.len() as u32;
        let first = self.order.len() as u32;
        let sizes = subtree_sizes(raw);
        let count = sizes[raw.root as usize] as usize;
        // Written in parallel: the pages are first touched by the threads that fill them.
        let blank = Node {
            intensity: Vec3::ZERO,
            lo: Vec3::INFINITY,
            hi: Vec3::NEG_INFINITY,
            cone: Cone::SPHERE,
            frame: ConeFrame::default(),
            kind: VplKind::Oriented,
            rep: NONE,
            children: [NONE; 2],
            first: 0,
            count: 0,
        };
        self.nodes
            .par_extend((0..count).into_par_iter().map(|_| blank));
        self.order
            .par_extend((0..count.div_ceil(2)).into_par_iter().map(|_| NONE));
        let at = Layout {
            raw,
            sizes: &sizes,
            vpls,
            seed,
        };
        at.fill(
            raw.root,
            &mut self.nodes[root as usize..],
            &mut self.order[first as usize..],
            root,
            first,
        );
        root
    }

    /// Number of VPLs.
    pub fn vpl_count(&self) -> usize {
        self.order.len()
    }

    /// The node `id`.
    #[inline]
    pub fn node(&self, id: u32) -> &Node {
        &self.nodes[id as usize]
    }

    /// Check the invariants: intensity is the sum of the children's, boxes and cones contain
    /// the children's, representatives come from the node's own VPLs, leaves are in tree order,
    /// and every VPL is in exactly one leaf. Returns the first violation.
    pub fn validate(&self, vpls: &[Vpl]) -> Result<(), String> {
        if self.order.len() != vpls.len() {
            return Err(format!(
                "{} leaves for {} VPLs",
                self.order.len(),
                vpls.len()
            ));
        }
        let mut seen = vec![false; vpls.len()];
        for &v in &self.order {
            if std::mem::replace(&mut seen[v as usize], true) {
                return Err(format!("VPL {v} is in two leaves"));
            }
        }
        let mut next_leaf = 0u32;
        for (id, n) in self.nodes.iter().enumerate() {
            if n.frame != ConeFrame::new(&n.cone) {
                return Err(format!("node {id}: its cone's frame is not its cone's"));
            }
            let in_range =
                |v: u32| self.order[n.first as usize..(n.first + n.count) as usize].contains(&v);
            if !in_range(n.rep) {
                return Err(format!(
                    "node {id}: representative {} is not among its VPLs",
                    n.rep
                ));
            }
            if n.is_leaf() {
                if n.first != next_leaf || n.count != 1 {
                    return Err(format!("leaf {id} is out of tree order"));
                }
                next_leaf += 1;
                let v = &vpls[self.order[n.first as usize] as usize];
                if n.intensity != v.intensity || n.lo != v.position || n.kind != v.kind {
                    return Err(format!("leaf {id} does not match its VPL"));
                }
                continue;
            }
            let [a, b] = n.children;
            if a as usize <= id || b as usize <= id {
                return Err(format!(
                    "node {id}: children {a}, {b} are not after it (pre-order)"
                ));
            }
            let (na, nb) = (self.node(a), self.node(b));
            let sum = na.intensity + nb.intensity;
            if (n.intensity - sum).abs().max_element() > 1e-5 * sum.max_element().max(1e-30) {
                return Err(format!(
                    "node {id}: intensity {} is not the children's sum {sum}",
                    n.intensity
                ));
            }
            if na.first != n.first
                || nb.first != na.first + na.count
                || n.count != na.count + nb.count
            {
                return Err(format!(
                    "node {id}: children's leaf ranges do not tile its own"
                ));
            }
            for c in [na, nb] {
                if c.kind != n.kind {
                    return Err(format!("node {id}: children of another kind"));
                }
                if c.lo.cmplt(n.lo).any() || c.hi.cmpgt(n.hi).any() {
                    return Err(format!("node {id}: box does not contain a child's"));
                }
                if !n.cone.contains(&c.cone, 1e-3) {
                    return Err(format!(
                        "node {id}: cone {:?} does not contain a child's {:?}",
                        n.cone, c.cone
                    ));
                }
            }
        }
        let covered: u32 = self.roots.iter().map(|&r| self.node(r).count).sum();
        if covered as usize != vpls.len() {
            return Err(format!("roots cover {covered} of {} VPLs", vpls.len()));
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::rng::{Domain, Rng};

    /// VPLs on the six faces of a unit box with inward normals, plus a few point lights and
    /// directional lights.
    pub(crate) fn box_vpls(n: usize, seed: u64) -> Vec<Vpl> {
        let mut r = Rng::new(seed, Domain::Method, 7);
        (0..n)
            .map(|i| {
                if i % 97 == 96 {
                    let d = crate::warp::sample_sphere(r.next_f32(), r.next_f32());
                    return Vpl {
                        position: Vec3::ZERO,
                        normal: Vec3::new(d.x, d.y.abs() + 0.5, d.z).normalize(),
                        intensity: Vec3::splat(r.next_f32() + 0.1),
                        kind: VplKind::Directional,
                        offset: 0.0,
                    };
                }
                if i % 50 == 49 {
                    return Vpl {
                        position: Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()),
                        normal: Vec3::Z,
                        intensity: Vec3::splat(r.next_f32() + 0.1),
                        kind: VplKind::Omni,
                        offset: 0.0,
                    };
                }
                let face = r.below(6);
                let (u, v) = (r.next_f32(), r.next_f32());
                let axis = (face % 3) as usize;
                let side = (face / 3) as f32;
                let mut p = [u, v, u];
                p[axis] = side;
                p[(axis + 1) % 3] = u;
                p[(axis + 2) % 3] = v;
                let mut n = [0.0; 3];
                n[axis] = 1.0 - 2.0 * side;
                Vpl {
                    position: Vec3::from(p),
                    normal: Vec3::from(n),
                    intensity: Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) + 0.01,
                    kind: VplKind::Oriented,
                    offset: 0.0,
                }
            })
            .collect()
    }

    #[test]
    fn both_builders_give_valid_trees() {
        let vpls = box_vpls(3000, 1);
        for builder in [Builder::Agglomerative, Builder::TopDown] {
            let t = LightTree::build(&vpls, builder, 3f32.sqrt(), 9);
            t.validate(&vpls)
                .unwrap_or_else(|e| panic!("{builder:?}: {e}"));
            assert_eq!(t.roots.len(), 3);
            assert_eq!(t.nodes.len(), 2 * vpls.len() - 3);
            let total: Vec3 = vpls.iter().map(|v| v.intensity).sum();
            let roots: Vec3 = t.roots.iter().map(|&r| t.node(r).intensity).sum();
            assert!((total - roots).length() < 1e-3 * total.length());
        }
    }

    #[test]
    fn validate_catches_broken_trees() {
        let vpls = box_vpls(200, 2);
        let t = LightTree::build(&vpls, Builder::TopDown, 1.7, 1);
        let mut bad = t.clone();
        let i = bad.nodes.iter().position(|n| !n.is_leaf()).unwrap();
        bad.nodes[i].intensity *= 1.5;
        assert!(bad.validate(&vpls).unwrap_err().contains("intensity"));
        let mut bad = t.clone();
        bad.nodes[0].hi -= 0.5;
        assert!(bad.validate(&vpls).unwrap_err().contains("box"));
        let mut bad = t.clone();
        bad.order.swap(0, 1);
        assert!(bad.validate(&vpls).is_err());
    }

    #[test]
    fn representatives_are_drawn_by_intensity() {
        // Two VPLs, one nine times brighter: over many seeds the bright one represents the
        // root about 90 % of the time.
        let mut vpls = box_vpls(2, 3);
        for v in &mut vpls {
            v.kind = VplKind::Oriented;
        }
        vpls[0].intensity = Vec3::splat(9.0);
        vpls[1].intensity = Vec3::splat(1.0);
        let bright = (0..2000)
            .filter(|&s| {
                let t = LightTree::build(&vpls, Builder::TopDown, 1.0, s);
                t.node(t.roots[0]).rep == 0
            })
            .count();
        assert!((bright as f32 / 2000.0 - 0.9).abs() < 0.025, "{bright}");
    }

    #[test]
    fn builds_are_deterministic_across_threads() {
        let vpls = box_vpls(5000, 4);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        for builder in [Builder::Agglomerative, Builder::TopDown] {
            let a = one.install(|| LightTree::build(&vpls, builder, 1.7, 3));
            let b = LightTree::build(&vpls, builder, 1.7, 3);
            assert_eq!(a.nodes, b.nodes, "{builder:?}");
            assert_eq!(a.order, b.order);
        }
    }

    /// The layout by subtrees in parallel is the one-thread layout, node for node, on a tree
    /// big enough that the root's subtrees are laid out in parallel.
    #[test]
    fn the_parallel_layout_is_the_serial_one() {
        let vpls: Vec<Vpl> = box_vpls(30_000, 9)
            .into_iter()
            .filter(|v| v.kind == VplKind::Oriented)
            .collect();
        let members: Vec<u32> = (0..vpls.len() as u32).collect();
        let raw = agglomerative::build(&vpls, &members, 1.7);
        let sizes = subtree_sizes(&raw);
        let [a, b] = raw.children[raw.root as usize];
        assert!(
            sizes[a as usize] >= PARALLEL_NODES && sizes[b as usize] >= PARALLEL_NODES,
            "the root's subtrees have {} and {} nodes",
            sizes[a as usize],
            sizes[b as usize]
        );
        let mut parallel = LightTree {
            nodes: Vec::new(),
            roots: Vec::new(),
            order: Vec::new(),
            c: 1.7,
        };
        let root = parallel.append(&vpls, &raw, 5);
        parallel.roots.push(root);
        parallel.validate(&vpls).unwrap();
        let mut nodes = parallel.nodes.clone();
        let mut order = parallel.order.clone();
        nodes.fill(parallel.nodes[1]);
        order.fill(NONE);
        let layout = Layout {
            raw: &raw,
            sizes: &sizes,
            vpls: &vpls,
            seed: 5,
        };
        layout.fill_serial(raw.root, &mut nodes, &mut order, 0, 0);
        assert_eq!(nodes, parallel.nodes);
        assert_eq!(order, parallel.order);
    }
}
