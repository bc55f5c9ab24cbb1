//! LightSlice: Ou, Pellacini, "LightSlice: Matrix Slice Sampling for the Many-Lights Problem",
//! ACM TOG 30(6), SIGGRAPH Asia 2011 (methods.md §3 and A.2, which follows the authors' code).
//!
//! The gather points are cut into about 300 slices by the 6-D kd-tree over position and
//! normal, and one random seed point per slice is computed fully (every VPL with its shadow
//! ray), giving a reduced matrix with one row per slice. The VPLs are clustered once globally
//! from all seed rows with MRCS's sampling clustering, and each slice refines those clusters
//! top-down on the seed rows of its 8 nearest slices until it has its budget of clusters. Every
//! gather point of a slice then evaluates one representative per local cluster, drawn ∝ the
//! VPL's norm over all seed rows and scaled to the cluster's norm, with one shadow ray each.
//!
//! Parameters ([`LightSliceParams`]): at most 300 slices (`--slices`), 600 clusters per slice
//! (`--slice-budget`), 30 % of that budget as global centres (180), 8 neighbour slices. The
//! slicing is [`slicing`](super::slicing), shared with sampling-recovery; the clustering is
//! [`column_clustering`](super::column_clustering), shared with MRCS.
//!
//! Rays: a seed row's shadow rays are *matrix rays*; they are spread evenly over the gather
//! points of the seed's slice (remainder to the first ones) and counted in their shadow rays,
//! so that rays per pixel include the reduced matrix (the paper's visibility samples per
//! pixel) and still sum to the total.
//!
//! Deviations from the paper and the authors' code:
//! - the slices are the smallest the kd-tree makes without exceeding `--slices` (the code's
//!   leaves hold fewer than #points / #seeds points, which makes more slices than seeds);
//! - RGB: a reduced column holds each seed row's R, G and B; the global clustering, the local
//!   costs and projections are over all of them, and a representative's RGB contribution is
//!   scaled by the one number Σ_C ‖ρ‖ / ‖ρ_rep‖, unbiased in every channel (the code clusters
//!   globally on the length of each entry's RGB, averages local costs over the channels and
//!   scales each channel by its own norm ratio, biased where a cluster's members differ in
//!   colour and undefined where the representative's channel is zero);
//! - the columns zero at every seed row form one global cluster, as in the code, but it is
//!   shaded through a representative drawn ∝ the VPL's luminous intensity (weight
//!   Σ I / I_rep) instead of being skipped: the code loses the light the seeds do not see;
//! - each slice draws one representative per cluster for all its gather points (the code
//!   draws one per sample index of a pixel, which differs only with several samples per
//!   pixel);
//! - the neighbour slices are found by comparing all slices' (box centre, s × mean normal),
//!   the slice itself included (the code's kd-tree lookup finds the same);
//! - with a budget at least the VPL count every VPL is its own cluster in every slice, and
//!   costs below 1e-9 of (Σ ‖ρ‖)² count as zero (rounding).

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;

use super::column_clustering::{
    self, Clustering, Columns, Split, representatives, sample_clusters, split_clusters,
};
use super::slicing::{self, RowKey};
use super::{Context, Diagnostics, Method, MethodKind, MethodOutput};
use crate::color::luminance;
use crate::config::LightSliceParams;
use crate::error::Result;
use crate::gather::GatherPoint;
use crate::rng::{Domain, Rng};
use crate::stats::Phase;
use crate::vpl::Vpl;

/// The method.
pub struct LightSlice {
    /// Its parameters.
    pub params: LightSliceParams,
}

/// What one slice reports.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SliceReport {
    /// Gather points.
    pub points: usize,
    /// The seed's pixel.
    pub seed_pixel: u32,
    /// Shadow rays of the seed row.
    pub seed_rays: u64,
    /// Clusters after the local refinement.
    pub clusters: usize,
}

struct SliceResult {
    radiance: Vec<Vec3>,
    rays: Vec<u32>,
    clusters: usize,
    refine_seconds: f64,
    shade_seconds: f64,
}

/// For every slice, the `k` slices nearest to it (itself first) by the 6-D distance between
/// slice centres: the centre of the box of its points and its mean normal, scaled by `scale`.
pub fn nearest_slices(
    slices: &[Vec<u32>],
    keys: &[RowKey],
    scale: f32,
    k: usize,
) -> Vec<Vec<usize>> {
    let centres: Vec<RowKey> = slices
        .iter()
        .map(|rows| {
            let (mut lo, mut hi, mut sn) = (Vec3::INFINITY, Vec3::NEG_INFINITY, Vec3::ZERO);
            for &i in rows {
                let key = &keys[i as usize];
                lo = lo.min(key.p);
                hi = hi.max(key.p);
                sn += key.sn;
            }
            RowKey {
                p: 0.5 * (lo + hi),
                sn: sn.normalize_or_zero() * scale,
            }
        })
        .collect();
    centres
        .par_iter()
        .enumerate()
        .map(|(s, c)| {
            let mut by_distance: Vec<(f32, usize)> = centres
                .iter()
                .enumerate()
                .map(|(t, o)| (if t == s { -1.0 } else { c.distance2(o) }, t))
                .collect();
            let k = k.min(by_distance.len());
            if k < by_distance.len() {
                by_distance
                    .select_nth_unstable_by(k, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                by_distance.truncate(k);
            }
            by_distance.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            by_distance.into_iter().map(|(_, t)| t).collect()
        })
        .collect()
}

/// What LightSlice reports.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// The parameters.
    pub params: LightSliceParams,
    /// Slices.
    pub slices: usize,
    /// Gather points of the largest slice.
    pub largest_slice: usize,
    /// Shadow rays of the seed rows.
    pub matrix_rays: u64,
    /// Clusters of the global clustering.
    pub global_clusters: usize,
    /// Mean clusters per slice after the local refinement.
    pub mean_clusters: f64,
    /// Every slice.
    pub per_slice: Vec<SliceReport>,
}

impl Method for LightSlice {
    fn kind(&self) -> MethodKind {
        MethodKind::LightSlice
    }

    fn render(&self, ctx: &Context) -> Result<MethodOutput> {
        let p = &self.params;
        let points = &ctx.gather.points;
        let count = ctx.vpls.len();

        // Step 1: slices, by the 6-D kd-tree.
        let clock = Instant::now();
        let scale = slicing::normal_scale(points);
        let keys = slicing::keys(points, scale);
        let slices = slicing::slices_at_most(&keys, p.slices);
        let slicing_seconds = clock.elapsed().as_secs_f64();

        // Step 2: one random seed row per slice, traced fully (every VPL, with visibility).
        let clock = Instant::now();
        let seeds: Vec<u32> = slices
            .iter()
            .enumerate()
            .map(|(s, rows)| {
                let mut rng = Rng::new(ctx.seed, Domain::Slice, 2 * s as u64);
                rows[rng.below(rows.len() as u32) as usize]
            })
            .collect();
        let seed_points: Vec<GatherPoint> = seeds.iter().map(|&i| points[i as usize]).collect();
        let (columns, seed_rays) = Columns::trace(ctx, &seed_points);
        let seed_seconds = clock.elapsed().as_secs_f64();

        // Steps 3–4: the slices' neighbours; the global clustering, 30 % of the budget.
        let clock = Instant::now();
        let neighbours = nearest_slices(&slices, &keys, scale, p.neighbour_slices);
        let norms = columns.norms();
        let everyone = p.slice_budget >= count;
        let global = if everyone {
            Clustering::singletons(count)
        } else {
            let samples = ((p.slice_budget as f64 * p.global_share as f64).round() as usize).max(1);
            sample_clusters(
                &columns,
                &norms,
                samples,
                &mut Rng::new(ctx.seed, Domain::Method, 0),
            )
        };
        // The local refinements take 8 rows of every column: row by row is the layout for it.
        let seed_matrix = columns.to_row_major();
        drop(columns);
        let fallback: Vec<f64> = ctx
            .vpls
            .iter()
            .map(|v| luminance(v.intensity).max(0.0) as f64)
            .collect();
        let global_seconds = clock.elapsed().as_secs_f64();

        // Steps 5–6 per slice: local refinement, then shading through the representatives.
        let clock = Instant::now();
        let bar = ctx.progress.bar(slices.len() as u64, "slices");
        let results: Vec<SliceResult> = slices
            .par_iter()
            .enumerate()
            .map(|(s, rows)| {
                let t = Instant::now();
                let mut rng = Rng::new(ctx.seed, Domain::Slice, 2 * s as u64 + 1);
                let clustering = if everyone {
                    global.clone()
                } else {
                    let local = seed_matrix.restrict(&neighbours[s]);
                    let local_norms = local.norms();
                    let mut c = global.clone();
                    split_clusters(
                        &local,
                        &local_norms,
                        &mut c,
                        p.slice_budget,
                        Split::LargestPair,
                        &mut rng,
                    );
                    c
                };
                let reps = representatives(&clustering, &norms, &fallback, &mut rng);
                let weighted: Vec<(Vpl, f32)> = reps
                    .iter()
                    .map(|r| (ctx.vpls[r.vpl as usize], r.weight))
                    .collect();
                let refine_seconds = t.elapsed().as_secs_f64();
                let t = Instant::now();
                let (radiance, rays) = column_clustering::shade(ctx, rows, &weighted);
                bar.inc(1);
                SliceResult {
                    radiance,
                    rays,
                    clusters: clustering.len(),
                    refine_seconds,
                    shade_seconds: t.elapsed().as_secs_f64(),
                }
            })
            .collect();
        bar.finish_and_clear();
        let wall = clock.elapsed().as_secs_f64();

        let mut out = MethodOutput {
            radiance: vec![Vec3::ZERO; points.len()],
            shadow_rays: vec![0; points.len()],
            cut_size: vec![0; points.len()],
            point_labels: vec![0; points.len()],
            ..Default::default()
        };
        let mut reports = Vec::with_capacity(slices.len());
        let (mut refine, mut shade) = (0.0, 0.0);
        for (s, (rows, r)) in slices.iter().zip(results).enumerate() {
            // The seed row's rays, spread over the slice's gather points.
            let shares = column_clustering::spread(seed_rays[s], rows.len());
            for (((&row, l), rays), share) in rows.iter().zip(r.radiance).zip(r.rays).zip(shares) {
                let i = row as usize;
                out.radiance[i] = l;
                out.shadow_rays[i] = rays.saturating_add(share);
                out.cut_size[i] = r.clusters as u32;
                out.point_labels[i] = s as u32;
            }
            refine += r.refine_seconds;
            shade += r.shade_seconds;
            reports.push(SliceReport {
                points: rows.len(),
                seed_pixel: points[seeds[s] as usize].pixel,
                seed_rays: seed_rays[s],
                clusters: r.clusters,
            });
        }
        out.matrix_rays = seed_rays.iter().sum();
        // Slices run in parallel: share their wall time out by the steps' thread-seconds.
        let busy = (refine + shade).max(1e-12);
        out.phases = vec![
            Phase::new("slicing", slicing_seconds),
            Phase::new("seed rows", seed_seconds),
            Phase::new("global clustering", global_seconds),
            Phase::new("local clustering", wall * refine / busy),
            Phase::new("shading", wall * shade / busy),
        ];
        let n = reports.len().max(1) as f64;
        out.diagnostics = Diagnostics::LightSlice(Report {
            params: *p,
            slices: reports.len(),
            largest_slice: reports.iter().map(|r| r.points).max().unwrap_or(0),
            matrix_rays: out.matrix_rays,
            global_clusters: global.len(),
            mean_clusters: reports.iter().map(|r| r.clusters as f64).sum::<f64>() / n,
            per_slice: reports,
        });
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_slices_start_with_themselves_and_are_nearest() {
        // Slices of one point each on a line: the neighbours of slice s are the slices
        // nearest along it.
        let keys: Vec<RowKey> = (0..20)
            .map(|i| RowKey {
                p: Vec3::new(i as f32, 0.0, 0.0),
                sn: Vec3::Y,
            })
            .collect();
        let slices: Vec<Vec<u32>> = (0..20).map(|i| vec![i]).collect();
        let n = nearest_slices(&slices, &keys, 1.0, 3);
        assert_eq!(n[0], vec![0, 1, 2]);
        assert_eq!(n[10], vec![10, 9, 11]);
        assert_eq!(n[19], vec![19, 18, 17]);
        let all = nearest_slices(&slices[..2], &keys, 1.0, 8);
        assert_eq!(all, vec![vec![0, 1], vec![1, 0]]);
    }
}
