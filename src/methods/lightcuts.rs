//! Lightcuts: Walter, Fernandez, Arbree, Bala, Donikian, Greenberg, "Lightcuts: a scalable
//! approach to illumination", SIGGRAPH 2005.
//!
//! Each gather point picks its own cut through the light tree: starting from the roots, it
//! replaces the cut node with the largest error bound by its two children until every node's
//! bound is at most ε times the current estimate of the total, or the cut holds `max_cut`
//! nodes. A node's estimate is its representative VPL's contribution, with visibility, scaled
//! to the node's total intensity; one shadow ray per cut node, and none for the child that
//! shares its parent's representative (the paper's reuse).
//!
//! Parameters: ε = 0.02 (`--epsilon`), cut cap 1000 (`--max-cut`), light tree builder
//! (`--light-tree`, default agglomerative).
//!
//! Deviations from the paper: one light tree per VPL kind, the cut starting at their roots (the
//! paper also keeps separate trees); the bounds of glossy receivers bound the Phong lobe by the
//! box of directions; no perceptual (Weber) threshold beyond the relative ε; directional lights
//! are clustered by direction only.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::Instant;

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use super::{Context, Method, MethodOutput};
use crate::config::CutParams;
use crate::error::Result;
use crate::gather::GatherPoint;
use crate::light_tree::bounds::Receiver;
use crate::light_tree::{LightTree, Node};
use crate::scene::Material;
use crate::shading::{luminance, shadow_ray, unshadowed};
use crate::vpl::Vpl;

/// The Lightcuts gather.
pub struct Lightcuts {
    /// ε, the cut cap and the tree builder.
    pub params: CutParams,
}

/// A node of a cut, ordered by its error bound (largest first), ties by node id.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CutEntry {
    /// Upper bound of the node's error (luminance); 0 for a leaf.
    pub bound: f32,
    /// The node.
    pub node: u32,
    /// Its estimated contribution (with the representative's visibility).
    pub estimate: Vec3,
    /// Whether the representative is visible (so a child with the same one need not trace).
    pub visible: bool,
}

impl PartialEq for CutEntry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for CutEntry {}
impl PartialOrd for CutEntry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for CutEntry {
    fn cmp(&self, other: &Self) -> Ordering {
        self.bound
            .total_cmp(&other.bound)
            .then(other.node.cmp(&self.node))
    }
}

/// A node's representative, carrying the node's total intensity.
#[inline]
pub(crate) fn representative(vpls: &[Vpl], node: &Node) -> Vpl {
    Vpl {
        intensity: node.intensity,
        ..vpls[node.rep as usize]
    }
}

/// The result of one gather point's cut.
pub(crate) struct PointCut {
    pub radiance: Vec3,
    pub rays: u32,
    pub size: u32,
}

/// One gather point with what its cut needs.
struct CutPoint<'a> {
    ctx: &'a Context<'a>,
    tree: &'a LightTree,
    gp: &'a GatherPoint,
    m: &'a Material,
    receiver: Receiver,
}

impl CutPoint<'_> {
    /// Node `id`'s estimate and error bound, tracing a shadow ray unless the parent's
    /// visibility of the same representative (`inherited`: representative, visible) applies.
    fn evaluate(&self, id: u32, inherited: Option<(u32, bool)>, rays: &mut u32) -> CutEntry {
        let ctx = self.ctx;
        let node = self.tree.node(id);
        let rep = representative(ctx.vpls, node);
        let u = unshadowed(self.gp, self.m, &rep, ctx.shading.d_min2);
        let visible = if u.max_element() <= 0.0 {
            false
        } else if let Some((_, v)) = inherited.filter(|&(vpl, _)| vpl == node.rep) {
            v
        } else {
            *rays += 1;
            let mut blocked = [false];
            let ray = shadow_ray(self.gp, &rep);
            ctx.tracer.occluded(&[ray], &mut blocked);
            !blocked[0]
        };
        let bound = if node.is_leaf() {
            0.0
        } else {
            self.receiver.bound(node, ctx.shading.d_min2)
        };
        CutEntry {
            bound,
            node: id,
            estimate: if visible { u } else { Vec3::ZERO },
            visible,
        }
    }
}

/// The lightcut of one gather point.
pub(crate) fn cut_point(
    ctx: &Context,
    tree: &LightTree,
    params: &CutParams,
    gp: &GatherPoint,
    heap: &mut BinaryHeap<CutEntry>,
) -> PointCut {
    let m = &ctx.scene.materials[gp.material as usize];
    let point = CutPoint {
        ctx,
        tree,
        gp,
        m,
        receiver: Receiver::new(gp, m),
    };
    let mut rays = 0;
    heap.clear();
    let mut total = DVec3::ZERO;
    for &root in &tree.roots {
        let e = point.evaluate(root, None, &mut rays);
        total += e.estimate.as_dvec3();
        heap.push(e);
    }
    // Refine the node with the largest bound until all are within ε of the estimate.
    while heap.len() < params.max_cut {
        let Some(top) = heap.peek().copied() else {
            break;
        };
        if top.bound <= params.epsilon * luminance(total.as_vec3()) || top.bound <= 0.0 {
            break;
        }
        heap.pop();
        total -= top.estimate.as_dvec3();
        let node = tree.node(top.node);
        let parent_rep = Some((node.rep, top.visible));
        for child in node.children {
            let e = point.evaluate(child, parent_rep, &mut rays);
            total += e.estimate.as_dvec3();
            heap.push(e);
        }
    }
    // Sum the final cut afresh (the running total only steered refinement), in node order so
    // that the result does not depend on the heap's layout.
    let mut entries: Vec<&CutEntry> = heap.iter().collect();
    entries.sort_unstable_by_key(|e| e.node);
    let radiance: DVec3 = entries.iter().map(|e| e.estimate.as_dvec3()).sum();
    PointCut {
        radiance: radiance.as_vec3(),
        rays,
        size: heap.len() as u32,
    }
}

impl Method for Lightcuts {
    fn name(&self) -> &'static str {
        "lightcuts"
    }

    fn needs_tree(&self) -> bool {
        true
    }

    fn render(&self, ctx: &Context) -> Result<MethodOutput> {
        let tree = ctx.tree()?;
        let start = Instant::now();
        let points = &ctx.gather.points;
        let bar = ctx.progress.bar(points.len() as u64, "lightcuts");
        let cuts: Vec<PointCut> = points
            .par_chunks(64)
            .flat_map_iter(|chunk| {
                let mut heap = BinaryHeap::new();
                let out: Vec<PointCut> = chunk
                    .iter()
                    .map(|gp| cut_point(ctx, tree, &self.params, gp, &mut heap))
                    .collect();
                bar.inc(chunk.len() as u64);
                out
            })
            .collect();
        bar.finish_and_clear();
        let mut out = MethodOutput {
            phases: vec![("cuts".into(), start.elapsed().as_secs_f64())],
            diagnostics: serde_json::json!({
                "epsilon": self.params.epsilon,
                "max_cut": self.params.max_cut,
                "light_tree": self.params.tree,
                "capped_cuts": cuts.iter().filter(|c| c.size as usize >= self.params.max_cut).count(),
            }),
            ..Default::default()
        };
        for c in cuts {
            out.radiance.push(c.radiance);
            out.shadow_rays.push(c.rays);
            out.cut_size.push(c.size);
        }
        Ok(out)
    }
}
