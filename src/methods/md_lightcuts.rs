//! Multidimensional Lightcuts: Walter, Arbree, Bala, Greenberg, "Multidimensional lightcuts",
//! SIGGRAPH 2006.
//!
//! The gather points of a pixel (`--spp`, e.g. 4–16) form a small gather tree; the pixel's
//! value is a cut through the implicit product graph of gather tree × light tree. Starting from
//! (gather root, light root), the pair with the largest error bound is replaced by two pairs,
//! splitting whichever side has the larger extent, until every pair's bound is at most ε times
//! the pixel estimate or the cut holds `max_cut` pairs. A pair's estimate is the representative
//! gather point's view of the representative VPL, scaled by the gather node's strength and the
//! light node's intensity: one shadow ray per pair, none for the child pair that keeps its
//! parent's two representatives.
//!
//! Parameters: ε = 0.02 (`--epsilon`), cut cap 1000 (`--max-cut`), light tree builder
//! (`--light-tree`), gather points per pixel (`--spp`).
//!
//! Deviations from the paper: gather trees split positions at the median of the longest axis (the
//! paper builds them like light trees); a gather cluster bounds the Phong lobe with a cone of its
//! members' mirror directions and their least exponent ([`GatherCluster`]); the pixel estimate is
//! spread over the pixel's gather points in proportion to their weights, so that the film sees
//! per-point radiance like every other method.

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;

use super::lightcuts::CutReport;
use super::refine::{BoundedCut, Estimate, Ranked};
use super::{Context, Diagnostics, Method, MethodKind, MethodOutput};
use crate::config::CutParams;
use crate::error::Result;
use crate::gather::GatherPoint;
use crate::light_tree::bounds::{GatherCluster, Receiver};
use crate::light_tree::{LightTree, NONE};
use crate::rng::{Domain, Rng};
use crate::shading::{shadow_ray, unshadowed};
use crate::stats::Phase;
use crate::vpl::VplKind;

/// The Multidimensional Lightcuts gather.
pub struct MdLightcuts {
    /// ε, the cut cap and the tree builder.
    pub params: CutParams,
}

/// A node of a pixel's gather tree.
#[derive(Clone, Copy, Debug)]
struct GatherNode {
    bounds: GatherCluster,
    /// Sum of the members' weights.
    strength: f32,
    /// Representative gather point (index into the pixel's points).
    rep: u32,
    children: [u32; 2],
    /// Whether the members have more than one material.
    mixed: bool,
    /// The material of the members (of the representative, when mixed).
    material: u32,
}

impl GatherNode {
    fn is_leaf(&self) -> bool {
        self.children[0] == NONE
    }
    /// Size for the choice of side to split: `√(diag² + c² (1 − cos θ)²)`, the light tree's
    /// metric without intensity, so that a pixel straddling a corner splits its gather points
    /// by surface first; a node mixing materials is split before anything else.
    fn extent(&self, c: f32) -> f32 {
        if self.mixed {
            return f32::INFINITY;
        }
        let d2 = (self.bounds.hi - self.bounds.lo).length_squared();
        let a = c * (1.0 - self.bounds.cone.cos_half);
        (d2 + a * a).sqrt()
    }
}

/// Build the gather tree of `points` (one pixel's), root first.
fn gather_tree(ctx: &Context, points: &[GatherPoint], pixel: u32) -> Vec<GatherNode> {
    let mut nodes = Vec::with_capacity(2 * points.len());
    let mut idx: Vec<u32> = (0..points.len() as u32).collect();
    let mut rng = Rng::new(ctx.seed, Domain::Row, pixel as u64);
    build_gather(ctx, points, &mut idx, &mut nodes, &mut rng);
    nodes
}

fn build_gather(
    ctx: &Context,
    points: &[GatherPoint],
    idx: &mut [u32],
    nodes: &mut Vec<GatherNode>,
    rng: &mut Rng,
) -> u32 {
    let id = nodes.len() as u32;
    if idx.len() == 1 {
        let p = &points[idx[0] as usize];
        nodes.push(GatherNode {
            bounds: GatherCluster::point(p, &ctx.scene.materials[p.material as usize]),
            strength: p.weight,
            rep: idx[0],
            children: [NONE; 2],
            mixed: false,
            material: p.material,
        });
        return id;
    }
    let (lo, hi) = idx
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &i| {
            let p = points[i as usize].position;
            (lo.min(p), hi.max(p))
        });
    let axis = (hi - lo).max_position();
    idx.sort_unstable_by(|&a, &b| {
        points[a as usize].position[axis]
            .total_cmp(&points[b as usize].position[axis])
            .then(a.cmp(&b))
    });
    let mid = idx.len() / 2;
    let first = &points[idx[0] as usize];
    nodes.push(GatherNode {
        // A placeholder: the union of the children's, below.
        bounds: GatherCluster::point(first, &ctx.scene.materials[first.material as usize]),
        strength: 0.0,
        rep: NONE,
        children: [NONE; 2],
        mixed: false,
        material: 0,
    });
    let (left, right) = idx.split_at_mut(mid);
    let a = build_gather(ctx, points, left, nodes, rng);
    let b = build_gather(ctx, points, right, nodes, rng);
    let (na, nb) = (nodes[a as usize], nodes[b as usize]);
    let total = na.strength + nb.strength;
    let rep = if rng.next_f32() * total < na.strength {
        na.rep
    } else {
        nb.rep
    };
    nodes[id as usize] = GatherNode {
        // The children's boxes make up this node's (min and max are exact).
        bounds: GatherCluster::union(na.bounds, nb.bounds),
        strength: total,
        rep,
        children: [a, b],
        mixed: na.mixed || nb.mixed || na.material != nb.material,
        material: points[rep as usize].material,
    };
    id
}

struct PixelCut {
    value: Vec3,
    rays: u32,
    size: u32,
}

/// A pair of the product cut: (light node, gather node), its bound and estimate.
type Pair = Ranked<(u32, u32), Estimate>;

/// The product cut of one pixel's gather points.
fn cut_pixel(
    ctx: &Context,
    tree: &LightTree,
    params: &CutParams,
    points: &[GatherPoint],
) -> PixelCut {
    let gnodes = gather_tree(ctx, points, points[0].pixel);
    let mut rays = 0u32;
    let d_min2 = ctx.shading.d_min2;
    // Estimate and bound of (gather node g, light node l), reusing the parent's visibility when
    // both representatives are unchanged. A pair's id is (light node, gather node).
    let mut evaluate = |g: u32, l: u32, inherited: Option<(u32, u32, bool)>| -> Pair {
        let gn = &gnodes[g as usize];
        let ln = tree.node(l);
        let gp = &points[gn.rep as usize];
        let m = &ctx.scene.materials[gp.material as usize];
        let rep = ln.representative(ctx.vpls);
        let u = unshadowed(gp, m, &rep, d_min2) * gn.strength;
        let visible = if u.max_element() <= 0.0 {
            false
        } else if let Some((_, _, v)) =
            inherited.filter(|&(gr, lr, _)| gr == gn.rep && lr == ln.rep)
        {
            v
        } else {
            rays += 1;
            let mut blocked = [false];
            ctx.tracer.occluded(&[shadow_ray(gp, &rep)], &mut blocked);
            !blocked[0]
        };
        let bound = if gn.is_leaf() && ln.is_leaf() {
            0.0
        } else if gn.is_leaf() {
            gn.strength * Receiver::new(gp, m).bound(ln, d_min2)
        } else {
            gn.strength * gn.bounds.bound(ln, d_min2)
        };
        Ranked {
            key: bound,
            id: (l, g),
            item: Estimate {
                value: if visible { u } else { Vec3::ZERO },
                visible,
            },
        }
    };
    let mut cut = BoundedCut::new(params.epsilon);
    for &root in &tree.roots {
        cut.push(evaluate(0, root, None));
    }
    cut.refine(params.max_cut, |top| {
        let (l, g) = top.id;
        let gn = gnodes[g as usize];
        let ln = *tree.node(l);
        // Split the side with the larger extent, positional and angular (omni lights have no
        // orientation, directional ones no position).
        let angular = |cos_half: f32| tree.c * (1.0 - cos_half);
        let light_extent = match ln.kind {
            VplKind::Directional => angular(ln.cone.cos_half),
            VplKind::Omni => ln.diagonal(),
            VplKind::Oriented => ln.diagonal().hypot(angular(ln.cone.cos_half)),
        };
        let split_gather = !gn.is_leaf() && (ln.is_leaf() || gn.extent(tree.c) > light_extent);
        let inherited = Some((gn.rep, ln.rep, top.item.visible));
        if split_gather {
            gn.children.map(|child| evaluate(child, l, inherited))
        } else {
            ln.children.map(|child| evaluate(g, child, inherited))
        }
    });
    PixelCut {
        value: cut.sum_in_order(|&(l, g)| (g, l)),
        rays,
        size: cut.len() as u32,
    }
}

impl Method for MdLightcuts {
    fn kind(&self) -> MethodKind {
        MethodKind::MdLightcuts
    }

    fn needs_tree(&self) -> bool {
        true
    }

    fn render(&self, ctx: &Context) -> Result<MethodOutput> {
        let tree = ctx.tree()?;
        let start = Instant::now();
        let points = &ctx.gather.points;
        // The gather points of a pixel are contiguous: split them into per-pixel runs.
        let mut runs = Vec::new();
        let mut begin = 0;
        for i in 1..=points.len() {
            if i == points.len() || points[i].pixel != points[begin].pixel {
                runs.push(begin..i);
                begin = i;
            }
        }
        let bar = ctx.progress.bar(runs.len() as u64, "md-lightcuts");
        let cuts: Vec<PixelCut> = runs
            .par_iter()
            .map(|r| {
                let c = cut_pixel(ctx, tree, &self.params, &points[r.clone()]);
                bar.inc(1);
                c
            })
            .collect();
        bar.finish_and_clear();
        let mut out = MethodOutput {
            radiance: vec![Vec3::ZERO; points.len()],
            shadow_rays: vec![0; points.len()],
            matrix_rays: 0,
            cut_size: vec![0; points.len()],
            point_labels: Vec::new(),
            flagged_labels: Vec::new(),
            phases: vec![Phase::new("cuts", start.elapsed().as_secs_f64())],
            diagnostics: Diagnostics::Cuts(CutReport::new(
                &self.params,
                cuts.iter().map(|c| c.size),
            )),
        };
        for (r, c) in runs.iter().zip(cuts) {
            // The pixel's value, spread over its points in proportion to their weights.
            let weight: f32 = points[r.clone()].iter().map(|p| p.weight).sum();
            for i in r.clone() {
                out.radiance[i] = c.value / weight;
            }
            out.shadow_rays[r.start] = c.rays;
            out.cut_size[r.start] = c.size;
        }
        Ok(out)
    }
}
