//! Matrix Row-Column Sampling: Hašan, Pellacini, Bala, "Matrix Row-Column Sampling for the
//! Many-Light Problem", ACM TOG 26(3), SIGGRAPH 2007 (methods.md §3 and A.1).
//!
//! A few hundred rows of the lighting matrix, gather points stratified over the image, are
//! computed fully (every VPL with its shadow ray), which gives every VPL a short reduced
//! column. The columns are clustered to minimise the MRCS cost, half the clusters by sampling
//! centres and the rest by splitting the costliest clusters top-down. Every gather point then
//! evaluates one representative per cluster, drawn ∝ its reduced column's norm and scaled to
//! the cluster's norm, with one shadow ray each.
//!
//! Parameters ([`MrcsParams`]): r = 300 rows (`--rows`), c = 600 clusters (`--clusters`), of
//! which c/2 sampled (`sampled_share` 0.5). The clustering is
//! [`column_clustering`](super::column_clustering), shared with LightSlice.
//!
//! Rays: the rows' shadow rays are the *matrix rays*; they are spread evenly over all gather
//! points of the image (remainder to the first ones) and counted in their shadow rays, so that
//! rays per pixel include the cost of the reduced matrix and still sum to the total.
//!
//! Deviations from the paper:
//! - the rows are gather points (the rows every method shades), not new camera rays: the
//!   gather points in the Morton order of their pixels are cut into r runs of equal length and
//!   one point is drawn uniformly from each, which stratifies them over the image where it
//!   sees the scene [choice];
//! - rows and columns are ray traced on the CPU, not rendered with shadow maps on the GPU;
//! - RGB: a reduced column holds each row's R, G and B (3r values); norms, costs and distances
//!   are over all of them, and the representative's RGB contribution is scaled by the one
//!   number Σ_C ‖ρ‖ / ‖ρ_rep‖, which keeps every channel unbiased (see `column_clustering`);
//! - the c/2 centres are c/2 draws with replacement, so a little fewer distinct centres (a
//!   column drawn twice weighs double); the splitting makes up the rest [choice];
//! - the top-down split projects the normalised columns onto a Gaussian random direction and
//!   cuts where the two halves' costs sum to the least, over every cut along it [choice: the
//!   paper's "best" split point];
//! - columns that are zero at every row (light the rows do not see) form one cluster of their
//!   own, whose representative is drawn ∝ the VPL's luminous intensity with weight
//!   Σ I / I_rep: drawn ∝ a zero norm they would never be, and their light would be lost;
//! - with c at least the VPL count every VPL is its own cluster (the splitting stops at
//!   clusters of zero cost, such as parallel columns, before that), and costs below 1e-9 of
//!   (Σ ‖ρ‖)² count as zero (rounding).

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;

use super::column_clustering::{
    self, Clustering, Columns, Split, representatives, sample_clusters, split_clusters,
};
use super::{Context, Diagnostics, Method, MethodKind, MethodOutput};
use crate::color::luminance;
use crate::config::MrcsParams;
use crate::error::Result;
use crate::gather::GatherPoint;
use crate::rng::{Domain, Rng};
use crate::stats::Phase;
use crate::vpl::Vpl;

/// The method.
pub struct Mrcs {
    /// Its parameters.
    pub params: MrcsParams,
}

/// Interleave the bits of `x` and `y`.
fn morton(x: u32, y: u32) -> u64 {
    fn spread(v: u32) -> u64 {
        let mut v = v as u64;
        v = (v | (v << 16)) & 0x0000_ffff_0000_ffff;
        v = (v | (v << 8)) & 0x00ff_00ff_00ff_00ff;
        v = (v | (v << 4)) & 0x0f0f_0f0f_0f0f_0f0f;
        v = (v | (v << 2)) & 0x3333_3333_3333_3333;
        v = (v | (v << 1)) & 0x5555_5555_5555_5555;
        v
    }
    spread(x) | (spread(y) << 1)
}

/// `rows` gather points (all of them if there are fewer), stratified over the image: the
/// points in the Morton order of their pixels, cut into runs of equal length, one drawn
/// uniformly from each run. Returns indices of gather points, in run order.
pub fn stratified_rows(points: &[GatherPoint], width: u32, rows: usize, rng: &mut Rng) -> Vec<u32> {
    let width = width.max(1);
    let mut order: Vec<(u64, u32)> = points
        .iter()
        .enumerate()
        .map(|(i, gp)| (morton(gp.pixel % width, gp.pixel / width), i as u32))
        .collect();
    order.sort_unstable();
    let (n, r) = (order.len(), rows.min(order.len()));
    (0..r)
        .map(|t| {
            let (a, b) = (t * n / r, (t + 1) * n / r);
            order[a + rng.below((b - a) as u32) as usize].1
        })
        .collect()
}

/// What MRCS reports.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Report {
    /// The parameters.
    pub params: MrcsParams,
    /// Rows traced fully.
    pub rows: usize,
    /// The rows' pixels.
    pub row_pixels: Vec<u32>,
    /// Shadow rays of the rows.
    pub matrix_rays: u64,
    /// Clusters.
    pub clusters: usize,
    /// Clusters made by the sampling-based clustering (the rest by splitting).
    pub sampled_clusters: usize,
    /// VPLs zero at every traced row.
    pub zero_columns: usize,
    /// VPLs in the largest cluster.
    pub largest_cluster: usize,
}

impl Method for Mrcs {
    fn kind(&self) -> MethodKind {
        MethodKind::Mrcs
    }

    fn render(&self, ctx: &Context) -> Result<MethodOutput> {
        let p = &self.params;
        let points = &ctx.gather.points;
        let count = ctx.vpls.len();
        let clock = Instant::now();

        // Step 1: r stratified rows, traced fully (every VPL, with visibility).
        let rows = stratified_rows(
            points,
            ctx.scene.camera.width,
            p.rows,
            &mut Rng::new(ctx.seed, Domain::Method, 0),
        );
        let row_points: Vec<GatherPoint> = rows.iter().map(|&i| points[i as usize]).collect();
        let (columns, row_rays) = Columns::trace(ctx, &row_points);
        let rows_seconds = clock.elapsed().as_secs_f64();

        // Step 2: c clusters of the reduced columns, c/2 by sampling, the rest by splitting.
        let clock = Instant::now();
        let norms = columns.norms();
        let mut rng = Rng::new(ctx.seed, Domain::Method, 1);
        let (clustering, sampled) = if p.clusters >= count {
            (Clustering::singletons(count), count)
        } else {
            let samples = ((p.clusters as f64 * p.sampled_share as f64).round() as usize).max(1);
            let mut c = sample_clusters(&columns, &norms, samples, &mut rng);
            let sampled = c.len();
            split_clusters(
                &columns,
                &norms,
                &mut c,
                p.clusters,
                Split::RandomLine,
                &mut rng,
            );
            (c, sampled)
        };
        drop(columns);

        // Step 3: a representative per cluster, ∝ its reduced column's norm.
        let fallback: Vec<f64> = ctx
            .vpls
            .iter()
            .map(|v| luminance(v.intensity).max(0.0) as f64)
            .collect();
        let reps = representatives(
            &clustering,
            &norms,
            &fallback,
            &mut Rng::new(ctx.seed, Domain::Method, 2),
        );
        let weighted: Vec<(Vpl, f32)> = reps
            .iter()
            .map(|r| (ctx.vpls[r.vpl as usize], r.weight))
            .collect();
        let clustering_seconds = clock.elapsed().as_secs_f64();

        // Step 4: every gather point × every representative, one shadow ray each.
        let clock = Instant::now();
        const POINTS: usize = 64;
        let bar = ctx.progress.bar(points.len() as u64, "mrcs");
        let all: Vec<u32> = (0..points.len() as u32).collect();
        let shaded: Vec<(Vec<Vec3>, Vec<u32>)> = all
            .par_chunks(POINTS)
            .map(|chunk| {
                let r = column_clustering::shade(ctx, chunk, &weighted);
                bar.inc(chunk.len() as u64);
                r
            })
            .collect();
        bar.finish_and_clear();
        let mut radiance = Vec::with_capacity(points.len());
        let mut shadow_rays = Vec::with_capacity(points.len());
        for (l, r) in shaded {
            radiance.extend(l);
            shadow_rays.extend(r);
        }
        let shading_seconds = clock.elapsed().as_secs_f64();

        // The rows' rays, spread over every gather point.
        let matrix_rays: u64 = row_rays.iter().sum();
        for (r, share) in shadow_rays
            .iter_mut()
            .zip(column_clustering::spread(matrix_rays, points.len()))
        {
            *r = r.saturating_add(share);
        }
        let sizes: Vec<usize> = (0..clustering.len())
            .map(|c| clustering.members(c).len())
            .collect();
        let zero_columns = norms.iter().filter(|&&n| n <= 0.0).count();
        Ok(MethodOutput {
            radiance,
            shadow_rays,
            matrix_rays,
            cut_size: vec![clustering.len() as u32; points.len()],
            phases: vec![
                Phase::new("rows", rows_seconds),
                Phase::new("clustering", clustering_seconds),
                Phase::new("shading", shading_seconds),
            ],
            diagnostics: Diagnostics::Mrcs(Report {
                params: *p,
                rows: rows.len(),
                row_pixels: rows.iter().map(|&i| points[i as usize].pixel).collect(),
                matrix_rays,
                clusters: clustering.len(),
                sampled_clusters: sampled,
                zero_columns,
                largest_cluster: sizes.iter().max().copied().unwrap_or(0),
            }),
            ..Default::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_interleaves() {
        assert_eq!(morton(0, 0), 0);
        assert_eq!(morton(1, 0), 1);
        assert_eq!(morton(0, 1), 2);
        assert_eq!(morton(3, 3), 15);
        assert_eq!(morton(0xffff, 0), 0x5555_5555);
    }

    #[test]
    fn rows_are_distinct_and_one_per_quadrant_run() {
        // A 64 × 64 image with a gather point per pixel: 16 rows are one per 16 × 16 block
        // (a Morton run of 256 pixels is such a block).
        let points: Vec<GatherPoint> = (0..64 * 64)
            .map(|pixel| GatherPoint {
                position: Vec3::ZERO,
                normal: Vec3::Z,
                wo: Vec3::Z,
                material: 0,
                prim: 0,
                pixel,
                weight: 1.0,
                offset: 0.0,
            })
            .collect();
        let rows = stratified_rows(&points, 64, 16, &mut Rng::new(0, Domain::Method, 0));
        let mut blocks: Vec<u32> = rows
            .iter()
            .map(|&i| (i % 64) / 16 + 4 * ((i / 64) / 16))
            .collect();
        blocks.sort_unstable();
        assert_eq!(blocks, (0..16).collect::<Vec<_>>());
        // More rows than points: every point once.
        let mut all = stratified_rows(&points[..10], 64, 300, &mut Rng::new(0, Domain::Method, 0));
        all.sort_unstable();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
    }
}
