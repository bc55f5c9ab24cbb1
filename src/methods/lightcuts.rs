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

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;

use super::refine::{BoundedCut, Estimate, Ranked};
use super::{Context, Diagnostics, Method, MethodKind, MethodOutput};
use crate::config::CutParams;
use crate::error::Result;
use crate::gather::GatherPoint;
use crate::light_tree::LightTree;
use crate::light_tree::bounds::{Receiver, Staged};
use crate::shading::{ShadingPoint, shadow_ray};
use crate::stats::Phase;

/// The Lightcuts gather.
pub struct Lightcuts {
    /// ε, the cut cap and the tree builder.
    pub params: CutParams,
}

/// The result of one gather point's cut.
pub(crate) struct PointCut {
    pub radiance: Vec3,
    pub rays: u32,
    pub size: u32,
}

/// One gather point with what its cut needs: the evaluation of a light-tree node at it, shared
/// by Lightcuts and sampling-recovery's per-row refinement.
pub(crate) struct CutPoint<'a> {
    ctx: &'a Context<'a>,
    tree: &'a LightTree,
    gp: &'a GatherPoint,
    shading: ShadingPoint,
    receiver: Receiver,
}

impl<'a> CutPoint<'a> {
    /// The point `gp` with its material and bounds.
    pub(crate) fn new(ctx: &'a Context<'a>, tree: &'a LightTree, gp: &'a GatherPoint) -> Self {
        let m = &ctx.scene.materials[gp.material as usize];
        Self {
            ctx,
            tree,
            gp,
            shading: ShadingPoint::new(gp, m),
            receiver: Receiver::new(gp, m),
        }
    }

    /// Node `id`'s error bound: the most any of its lights can contribute unshadowed (0 for a
    /// leaf, which cannot be split).
    pub(crate) fn bound(&self, id: u32) -> f32 {
        let node = self.tree.node(id);
        if node.is_leaf() {
            0.0
        } else {
            self.receiver.bound(node, self.ctx.shading.d_min2)
        }
    }

    /// [`bound`](Self::bound) where it is above `bar`, else an upper bound of it not above
    /// `bar` found with fewer of the angles ([`Receiver::bound_against`]).
    pub(crate) fn bound_against(&self, id: u32, bar: f32) -> Staged {
        let node = self.tree.node(id);
        if node.is_leaf() {
            Staged::Exact(0.0)
        } else {
            self.receiver
                .bound_against(node, self.ctx.shading.d_min2, bar)
        }
    }

    /// Node `id`'s estimate and error bound, tracing a shadow ray unless the parent's
    /// visibility of the same representative (`inherited`: representative, visible) applies.
    pub(crate) fn evaluate(
        &self,
        id: u32,
        inherited: Option<(u32, bool)>,
        rays: &mut u32,
    ) -> Ranked<u32, Estimate> {
        let ctx = self.ctx;
        let node = self.tree.node(id);
        let rep = node.representative(ctx.vpls);
        let u = self.shading.unshadowed(&rep, ctx.shading.d_min2);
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
        Ranked {
            key: self.bound(id),
            id,
            item: Estimate {
                value: if visible { u } else { Vec3::ZERO },
                visible,
            },
        }
    }

    /// The two children of the cut node `top`, evaluated; the one sharing its representative
    /// reuses its visibility when `inherit` (the parent's visibility was traced, not guessed).
    pub(crate) fn split(
        &self,
        top: &Ranked<u32, Estimate>,
        inherit: bool,
        rays: &mut u32,
    ) -> [Ranked<u32, Estimate>; 2] {
        let node = self.tree.node(top.id);
        let parent_rep = inherit.then_some((node.rep, top.item.visible));
        node.children
            .map(|child| self.evaluate(child, parent_rep, rays))
    }
}

/// The lightcut of one gather point, in `cut` (emptied first).
pub(crate) fn cut_point(
    ctx: &Context,
    tree: &LightTree,
    params: &CutParams,
    gp: &GatherPoint,
    cut: &mut BoundedCut<u32>,
) -> PointCut {
    let point = CutPoint::new(ctx, tree, gp);
    let mut rays = 0;
    cut.clear();
    for &root in &tree.roots {
        cut.push(point.evaluate(root, None, &mut rays));
    }
    // Refine the node with the largest bound until all are within ε of the estimate.
    cut.refine(params.max_cut, |top| point.split(top, true, &mut rays));
    PointCut {
        radiance: cut.sum_in_order(|&node| node),
        rays,
        size: cut.len() as u32,
    }
}

/// What a cut method reports: its parameters and how many cuts hit the cap.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CutReport {
    /// ε.
    pub epsilon: f32,
    /// The cut cap.
    pub max_cut: usize,
    /// The light tree's builder.
    pub light_tree: crate::light_tree::Builder,
    /// Cuts that reached the cap before every bound was within ε.
    pub capped_cuts: usize,
}

impl CutReport {
    /// The report of cuts of `sizes` made with `params`.
    pub fn new(params: &CutParams, sizes: impl Iterator<Item = u32>) -> Self {
        Self {
            epsilon: params.epsilon,
            max_cut: params.max_cut,
            light_tree: params.tree,
            capped_cuts: sizes.filter(|&s| s as usize >= params.max_cut).count(),
        }
    }
}

impl Method for Lightcuts {
    fn kind(&self) -> MethodKind {
        MethodKind::Lightcuts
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
                let mut cut = BoundedCut::new(self.params.epsilon);
                let out: Vec<PointCut> = chunk
                    .iter()
                    .map(|gp| cut_point(ctx, tree, &self.params, gp, &mut cut))
                    .collect();
                bar.inc(chunk.len() as u64);
                out
            })
            .collect();
        bar.finish_and_clear();
        let mut out = MethodOutput {
            phases: vec![Phase::new("cuts", start.elapsed().as_secs_f64())],
            diagnostics: Diagnostics::Cuts(CutReport::new(
                &self.params,
                cuts.iter().map(|c| c.size),
            )),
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
