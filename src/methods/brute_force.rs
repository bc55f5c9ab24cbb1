//! Brute force: every gather point × every VPL, each with a shadow ray.
//!
//! The ground truth of every other method (methods.md §0): the same VPLs, gather points and
//! shading, with nothing estimated. Shadow rays are traced in batches per gather point, only for
//! entries with a non-zero unshadowed value, and sums are kept in f64 in VPL order, so the
//! answer is the same at any thread count.
//!
//! Parameters: none. Deviations from the paper: none (there is no paper).

use std::time::Instant;

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use super::{Context, Diagnostics, Method, MethodKind, MethodOutput};
use crate::accel::Ray;
use crate::error::Result;
use crate::shading;
use crate::stats::Phase;

/// The brute-force gather.
pub struct BruteForce;

/// Shadow rays per batch.
const BATCH: usize = 256;

/// Per-thread scratch buffers.
#[derive(Default)]
struct Scratch {
    rays: Vec<Ray>,
    values: Vec<Vec3>,
    occluded: Vec<bool>,
}

impl Method for BruteForce {
    fn kind(&self) -> MethodKind {
        MethodKind::Brute
    }

    fn render(&self, ctx: &Context) -> Result<MethodOutput> {
        let start = Instant::now();
        let points = &ctx.gather.points;
        let bar = ctx.progress.bar(points.len() as u64, "brute force");
        const ROWS: usize = 64;
        let rows: Vec<(Vec3, u32)> = points
            .par_chunks(ROWS)
            .flat_map_iter(|chunk| {
                let mut s = Scratch::default();
                let out: Vec<(Vec3, u32)> = chunk.iter().map(|gp| row(ctx, gp, &mut s)).collect();
                bar.inc(chunk.len() as u64);
                out
            })
            .collect();
        bar.finish_and_clear();
        let (radiance, shadow_rays) = rows.into_iter().unzip();
        Ok(MethodOutput {
            radiance,
            shadow_rays,
            matrix_rays: 0,
            cut_size: Vec::new(),
            point_labels: Vec::new(),
            flagged_labels: Vec::new(),
            phases: vec![Phase::new("gather", start.elapsed().as_secs_f64())],
            diagnostics: Diagnostics::None,
        })
    }
}

/// One row of the lighting matrix, summed: radiance at `gp` and the shadow rays it took.
fn row(ctx: &Context, gp: &crate::gather::GatherPoint, s: &mut Scratch) -> (Vec3, u32) {
    let m = &ctx.scene.materials[gp.material as usize];
    let mut sum = DVec3::ZERO;
    let mut traced = 0u32;
    let mut entries = shading::row(gp, m, ctx.vpls, ctx.shading.d_min2).peekable();
    while entries.peek().is_some() {
        s.rays.clear();
        s.values.clear();
        for (u, ray) in entries.by_ref().take(BATCH) {
            s.rays.push(ray);
            s.values.push(u);
        }
        s.occluded.clear();
        s.occluded.resize(s.rays.len(), false);
        ctx.tracer.occluded(&s.rays, &mut s.occluded);
        traced += s.rays.len() as u32;
        for (u, &blocked) in s.values.iter().zip(&s.occluded) {
            if !blocked {
                sum += u.as_dvec3();
            }
        }
    }
    (sum.as_vec3(), traced)
}
