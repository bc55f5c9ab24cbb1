//! Matrix sampling-and-recovery: Huo, Wang, Jin, Liu, Bao, "A Matrix Sampling-and-Recovery
//! Approach for Many-Lights Rendering", ACM TOG 34(6), SIGGRAPH Asia 2015.
//!
//! The gather points are sliced by a 6-D kd-tree; each slice picks its own light cut, whose
//! nodes are the columns of a reduced lighting matrix. Shadow rays are traced for a sparse
//! random subset of its entries (more where validation shows the prediction fails), the rest
//! are predicted from traced neighbours, and the matrix is recovered as a low-rank part plus a
//! sparse correction of the wrong predictions; pixels are shaded from the recovered matrix.
//!
//! Steps, one file each, as the paper splits them: [`slicing`] (§2.1, `methods/slicing.rs`,
//! shared with LightSlice), [`cut`] (§2.2, the supplement's Eqs. 1–2), [`matrix`] (§2.3,
//! unshadowed values), [`sampling`] (§2.4), [`prediction`] (§2.5), [`rank`] (§2.6),
//! [`separation`] (§2.7, supplement §2) with
//! [`recovery`] (which slices are separated, and whether the recovery or the prediction shades
//! them), [`shade`] (§2.8), and [`refine_rows`] (step 9, not in the paper); with several
//! gather points per pixel, [`merge`] first makes one row of a pixel's points on one surface
//! (not in the paper). [`SamplingRecovery::slice`] is the list of the steps.
//!
//! Parameters (with defaults, see [`RecoveryParams`]): α = 0.0015, slice size 1024, cut cap
//! 4096, 16 probe rows, initial cut 64, ρ₀ = 8 %, validation batches of 32 rows, threshold 3 %
//! of a batch's U, 4 rounds, slice error threshold 2 %, row error threshold 2 %, rank energy
//! ≤ 99 % up to 32, 30 separation iterations to a change of 1e-2, ε_row = 0.5 % with at most 1000
//! splits per row.
//!
//! Deviations from the paper (each file lists its own):
//! - [choice] with several gather points per pixel, a pixel's points on one surface are one row
//!   ([`merge`]), as Multidimensional Lightcuts shades them by one representative: on the Cornell
//!   box at 128², 8 spp, 10k VPLs, the defaults took 1.02 s for a relative MSE of 4.0e-7 against
//!   5.93 s for 8.6e-8 with a row per point (1169 entries per pixel against 8139; 0.055 % of the
//!   pixels more than 20 % off against none), and the cheap settings' frontier moved about 4× in
//!   time (α 0.01, ε_row 0.3: 4.4e-6 in 0.20 s against 2.3e-6 in 0.83 s). `--no-sample-merging` is
//!   its ablation switch. A row's points share its visibility, but a point whose largest columns'
//!   unshadowed values differ from the row's is shaded with its own ([`shade::members`]); each
//!   point traces rays to the row's 8 largest columns (with `--check-neighbours`, only those whose
//!   visibility changes among the neighbouring rows) and is shaded with its own visibility of those
//!   that it sees otherwise than the row. A point is rendered again as a row of its own, in slices
//!   of such points, where those differences carry more than [`APART_SHARE`] of the row's radiance,
//!   where its own unshadowed values of the row's largest columns differ from the row's by more
//!   than [`shade::APART_U`], or where it sees light the row cannot (columns whose VPL's plane
//!   passes between the row and its points, [`shade::HIDDEN_SHARE`]); of the columns near those
//!   planes every point takes its own U ([`shade::members`]). At 8 spp, 128², 10k VPLs, defaults,
//!   the merged rows had 7.5× and 8.5× the error of Lightcuts at ε 2 % on the two dragons and the
//!   many small lights (1.16e-5 and 2.83e-5 against 1.55e-6 and 3.32e-6), and a worst pixel 2.88
//!   off on the glossy floor; now 0.40× and 0.10× (6.22e-7, 3.40e-7) and 0.34, at more time where
//!   many points go apart (the thicket, 46,816 of the 107,113 points in rows of several: 51.5 s,
//!   17.1 s with none apart);
//! - the cut starts from 64 nodes, not the root, and F_k borrows from a node's representative
//!   and those of its descendants two levels down: with the representative alone, a coarse
//!   node whose representative does not light the probes is never split (the ceiling of the
//!   Cornell box stayed black); the N(j) walk is capped at 8 nodes each way;
//! - α defaults to 0.0015, with validation batches of 32 and a 3 % threshold (now of U): measured at 256²
//!   with 10k VPLs, α = 0.01 leaves a clustering error 3.4× Lightcuts' on the Cornell box
//!   (relative MSE 6.0e-6 against 1.75e-6 with every entry traced; 5.9e-7 at α = 0.003), and
//!   on the two-dragon scene α = 0.003 leaves 1.5e-6 of Lightcuts' 1.8e-6 to prediction error;
//!   the larger validation batches catch the columns whose predictions fail on the dragons;
//! - the prediction is a weighted vote; the SVD is randomised; the shrinkage threshold is
//!   1/(2β); the separation's multiplier grows only on untraced entries and its sphere is one
//!   per column (see [`separation`]);
//! - the separation runs only on slices whose validation shows noisy predictions, and is kept
//!   only where it predicts held-out traced entries better than the prediction does: on real
//!   slices, whose matrices are not exactly of low rank, the rank-r fit otherwise adds more
//!   truncation error than it removes wrong predictions (measured per slice against traced
//!   truth: it lowered the error only on the slices with several per cent of wrong predictions);
//! - the paper's corrector of wrong predictions is the separation; ours, on by default, is the
//!   shadow-boundary corrector ([`prediction::correct`]): an untraced entry whose traced
//!   neighbours disagree (or that has none) is traced, and so is every untraced entry of a row
//!   whose own traced entries its neighbours mispredict (> `row_error_threshold` of their U).
//!   Measured on the stress scenes and the Cornell box (128², 10k VPLs, seed 1): it brought the
//!   worst pixel from 8.3 to 0.74 (glossy), 4.4 to 0.54 (Cornell box), 2.2 to 0.98
//!   (corner-light), 1.9 to 0.38 (many-lights), at 0–20 % more rays (without it at equal or
//!   more rays, ρ₀ = 10 %, they stay 8.5, 4.2, 1.9, 1.8); the separation, tried
//!   where validation shows noisy predictions and kept only where it predicts held-out entries
//!   better, changed no pixel on any of them (without it, the same images), so the chart
//!   decides for the boundary corrector. `--no-boundary-tracing` is its ablation switch;
//! - so the separation is off by default (`--separation` runs it): at the scenes' own
//!   settings it took 30 % of the method's time on the Cornell box, 29 % on glossy and 55 % on
//!   corner-light (the others had no noisy slice) and was chosen on no slice;
//! - [choice] step 9, the per-row refinement ([`refine_rows`]): each row starts from the
//!   slice's cut with the matrix's estimates and splits, Lightcuts-style (the same bound, loop
//!   and node evaluation as `methods/lightcuts.rs`), its nodes whose bound exceeds ε_row of its
//!   radiance, and traces its guessed entries whose slice-cut node's guessed U is above that;
//!   the slice cut already holds the splits its probe rows would make ([`cut`]). With every
//!   entry traced the slice cut alone left worst pixels of 3.2 (thicket), 0.74 (glossy), 0.98
//!   (corner-light); at 128², 10k VPLs, seed 1 the step brings the worst pixels of all six
//!   stress scenes and the Cornell box within 2× Lightcuts' at ε = 2 % (README, "Artefacts per
//!   method and scene"), at 1.5–2.9× Lightcuts' rays; ε_row = 2 % leaves the glossy floor at
//!   0.22 and the Cornell box at 0.36. `--no-row-refinement` is its ablation switch (stats
//!   JSON);
//! - the flag: each column's validation batches (pooled over the rounds) estimate its error in
//!   luminance; a slice is flagged when the sum over its columns exceeds
//!   `slice_error_threshold` (2 %) of its radiance — the luminance-weighted mean relative error
//!   of its pixels, the image error's units. The repair traces its worst columns whole until
//!   the estimate is under the threshold; the report gives the estimate before and after and
//!   the repair's rays (`--no-repair`: ablation switch, in the stats JSON).

pub mod cut;
pub mod matrix;
pub mod merge;
pub mod prediction;
pub mod rank;
pub mod recovery;
pub mod refine_rows;
pub mod sampling;
pub mod separation;
pub mod shade;

use std::time::Instant;

use glam::{DVec3, Vec3};
use serde::Serialize;

use self::matrix::{Entry, Reduced};
use super::{Context, Diagnostics, Method, MethodKind, MethodOutput, slicing};
use crate::color::luminance;
use crate::config::RecoveryParams;
use crate::error::Result;
use crate::gather::GatherPoint;
use crate::rng::{Domain, Rng};
use crate::shading::ShadingPoint;
use crate::stats::Phase;

/// The method.
pub struct SamplingRecovery {
    /// Its parameters.
    pub params: RecoveryParams,
}

/// What one slice reports.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SliceReport {
    /// Gather points.
    pub rows: usize,
    /// Columns (cut nodes).
    pub cut: usize,
    /// Traced share of the non-zero entries.
    pub sampled_fraction: f64,
    /// Adaptive sampling rounds.
    pub rounds: u32,
    /// Estimated rank.
    pub rank: usize,
    /// Separation iterations.
    pub iterations: u32,
    /// Final separation residual.
    pub residual: f64,
    /// Largest validation error left (mispredicted share of a batch's U).
    pub validation_error: f32,
    /// The slice's estimated error from its validation batches: Σ |wrong prediction| / Σ L
    /// over its pixels (luminance), the units of `slice_error_threshold`.
    pub estimated_error: f64,
    /// The same estimate after the repair (equal to it without one).
    pub estimated_error_after_repair: f64,
    /// Whether the estimated error exceeded `slice_error_threshold` (then it was repaired,
    /// unless `--no-repair`).
    pub failed: bool,
    /// Columns traced whole in the repair.
    pub repaired_columns: usize,
    /// Shadow rays the repair traced.
    pub repair_rays: u64,
    /// Shadow rays the shadow-boundary corrector traced.
    pub boundary_rays: u64,
    /// Whether the recovered matrix shaded the slice (else the predicted one did).
    pub recovery_used: bool,
    /// Rows whose own cut the row refinement split (step 9).
    pub refined_rows: usize,
    /// Rows whose refinement stopped at `row_max_splits`.
    pub capped_rows: usize,
    /// Shadow rays the row refinement traced for split nodes.
    pub refine_rays: u64,
    /// Shadow rays the row refinement traced to check guessed entries with a large U.
    pub verify_rays: u64,
    /// Traced entries held out to choose between them.
    pub held_out: usize,
    /// Error (Frobenius, luminance) of the prediction on the held-out entries.
    pub held_out_error_prediction: f64,
    /// Error of the recovery on the held-out entries.
    pub held_out_error_recovery: f64,
    /// Gather points of this slice's merged rows checked against their row's visibility
    /// (every member but the row's own point).
    pub member_points: usize,
    /// Of those, points whose rays to their row's largest columns differed from the row's
    /// visibility and were shaded with their own there.
    pub corrected_points: usize,
    /// Of those, points rendered again as rows of their own: their unshadowed values differ
    /// from the row's by more than [`shade::APART_U`], or their visibility's differences
    /// carried more than [`APART_SHARE`] of the row's radiance.
    pub apart_points: usize,
    /// Points given their own unshadowed values over the row's columns
    /// ([`shade::Member::Own`]; a few of them may still go apart after their checks); the
    /// others that are not apart take the row's radiance.
    pub own_u_points: usize,
}

/// What the method reports: its parameters, summaries over the slices, and every slice.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// The parameters.
    pub params: RecoveryParams,
    /// Slices.
    pub slices: usize,
    /// Slices flagged as failed (and repaired, unless `--no-repair`).
    pub failed_slices: usize,
    /// Shadow rays of the repairs, over all slices.
    pub repair_rays: u64,
    /// Shadow rays of the shadow-boundary corrector, over all slices.
    pub boundary_rays: u64,
    /// Shadow rays of the row refinement's splits, over all slices.
    pub refine_rays: u64,
    /// Shadow rays of the row refinement's checks of guessed entries, over all slices.
    pub verify_rays: u64,
    /// Rows whose cut the row refinement split, over all slices.
    pub refined_rows: usize,
    /// Rows whose refinement stopped at the split cap.
    pub capped_rows: usize,
    /// Mean columns per slice.
    pub mean_cut: f64,
    /// Mean traced share of the non-zero entries.
    pub mean_sampled_fraction: f64,
    /// Mean estimated rank.
    pub mean_rank: f64,
    /// Mean separation iterations.
    pub mean_iterations: f64,
    /// Slices shaded from the recovered matrix.
    pub recovered_slices: usize,
    /// Gather points of merged rows checked against their row's visibility, over all slices.
    pub member_points: usize,
    /// Of those, points shaded with their own visibility of their row's largest columns.
    pub corrected_points: usize,
    /// Of those, points rendered again as rows of their own.
    pub apart_points: usize,
    /// Of those, points given their own unshadowed values over the row's columns.
    pub own_u_points: usize,
    /// Every slice.
    pub per_slice: Vec<SliceReport>,
}

impl Report {
    /// The report of the slices `per_slice` made with `params` (also the frame's report over
    /// its tiles' slices).
    pub(crate) fn new(params: RecoveryParams, per_slice: Vec<SliceReport>) -> Self {
        let n = per_slice.len().max(1) as f64;
        let mean = |f: fn(&SliceReport) -> f64| per_slice.iter().map(f).sum::<f64>() / n;
        Self {
            params,
            slices: per_slice.len(),
            failed_slices: per_slice.iter().filter(|r| r.failed).count(),
            repair_rays: per_slice.iter().map(|r| r.repair_rays).sum(),
            boundary_rays: per_slice.iter().map(|r| r.boundary_rays).sum(),
            refine_rays: per_slice.iter().map(|r| r.refine_rays).sum(),
            verify_rays: per_slice.iter().map(|r| r.verify_rays).sum(),
            refined_rows: per_slice.iter().map(|r| r.refined_rows).sum(),
            capped_rows: per_slice.iter().map(|r| r.capped_rows).sum(),
            mean_cut: mean(|r| r.cut as f64),
            mean_sampled_fraction: mean(|r| r.sampled_fraction),
            mean_rank: mean(|r| r.rank as f64),
            mean_iterations: mean(|r| r.iterations as f64),
            recovered_slices: per_slice.iter().filter(|r| r.recovery_used).count(),
            member_points: per_slice.iter().map(|r| r.member_points).sum(),
            corrected_points: per_slice.iter().map(|r| r.corrected_points).sum(),
            apart_points: per_slice.iter().map(|r| r.apart_points).sum(),
            own_u_points: per_slice.iter().map(|r| r.own_u_points).sum(),
            per_slice,
        }
    }
}

/// Per-slice seconds of each step (summed over slices, so thread-seconds).
#[derive(Clone, Copy, Debug, Default)]
struct StepTimes([f64; 8]);

/// The steps' names in the stats. "rays" is the shadow rays of the matrix: the sampling rounds
/// (with their votes and validation), the repair's columns and the corrector's entries;
/// "prediction" the corrector's decisions and the fill, the per-entry work without its rays.
/// The row refinement's rays are its own.
const STEPS: [&str; 8] = [
    "cut",
    "unshadowed",
    "rays",
    "prediction",
    "svd",
    "separation",
    "shading",
    "row refinement",
];

struct SliceResult {
    rows: Vec<u32>,
    radiance: Vec<Vec3>,
    /// The radiance of the gather points of this slice's merged rows, by point index.
    members: Vec<(u32, Vec3)>,
    /// Gather points of this slice's merged rows that see one of their row's largest columns
    /// otherwise than the row: rendered again as rows of their own.
    apart: Vec<u32>,
    rays: Vec<u32>,
    report: SliceReport,
    times: StepTimes,
}

impl Method for SamplingRecovery {
    fn kind(&self) -> MethodKind {
        MethodKind::SamplingRecovery
    }

    fn needs_tree(&self) -> bool {
        true
    }

    fn render(&self, ctx: &Context) -> Result<MethodOutput> {
        // Rows that stand for several of a pixel's gather points ([`merge`]).
        let merged = self
            .params
            .sample_merging
            .then(|| merge::merge(ctx.gather))
            .flatten();
        let Some(merged) = merged else {
            return Ok(self.render_rows(ctx, None)?.out);
        };
        let rows = Context {
            gather: &merged.gather,
            ..*ctx
        };
        let members = Members {
            merged: &merged,
            points: &ctx.gather.points,
        };
        let r = self.render_rows(&rows, Some(&members))?;
        Ok(expand(r.out, &merged, &r.own, &r.own_rays))
    }
}

/// A merged row's point traces shadow rays to the row's [`shade::PROBE_COLUMNS`] largest
/// columns; where they differ from the row's visibility it is shaded with its own there, and
/// where those differences (its own U where it sees otherwise) sum to more than this share of
/// the row's radiance, it is rendered again as a row of its own.
pub const APART_SHARE: f64 = 0.01;

/// How many of a merged row's points check the row's largest columns first
/// ([`merge::spread`]); its other points check them only where one of these sees a column
/// otherwise than the row. At 8 spp (128², 10k VPLs, α 0.02, ρ₀ 0.02, ε_row 0.3 and 0.1),
/// against checking from every point: 37–40 % fewer shadow rays on the Cornell box, 11–45 %
/// fewer on the stress scenes, for a relative MSE within 2 % (the most: the slats, 3.51e-7 for
/// 3.45e-7, whose thin shadows may pass between the points checked first); 2 first points
/// gave the slats 3.73e-7 and a worst pixel of 0.47 for 0.30.
pub const CHECKED_FIRST: usize = 3;

/// Rows gathered at a time for [`shade::members`] ([`shade::RowBlock`]).
const ROW_BLOCK: usize = 64;

/// What [`SamplingRecovery::render_rows`] gives: the rows' output, and for merged rows the
/// points shaded on their own.
struct RowsOutput {
    out: MethodOutput,
    /// The radiance of each gather point shaded on its own, by the point's index.
    own: Vec<(u32, Vec3)>,
    /// The shadow rays of the points rendered as rows of their own, by the point's index.
    own_rays: Vec<(u32, u32)>,
}

/// The gather points behind merged rows, for shading each at its own place
/// ([`shade::members`]).
struct Members<'a> {
    merged: &'a merge::Merged,
    /// The image's gather points, which `merged` indexes.
    points: &'a [GatherPoint],
}

/// The output per gather point of a render of merged rows: each point has its own radiance
/// where `own` gives it (a point of a row of several, by index), else its row's; the rays and
/// the cut are counted on the row's representative.
fn expand(
    out: MethodOutput,
    merged: &merge::Merged,
    own: &[(u32, Vec3)],
    own_rays: &[(u32, u32)],
) -> MethodOutput {
    let n = merged.row_of.len();
    let mut shadow_rays = vec![0; n];
    let mut cut_size = vec![0; n];
    for (r, &i) in merged.rep.iter().enumerate() {
        shadow_rays[i as usize] = out.shadow_rays[r];
        cut_size[i as usize] = out.cut_size[r];
    }
    let mut radiance: Vec<Vec3> = merged
        .row_of
        .iter()
        .map(|&r| out.radiance[r as usize])
        .collect();
    for &(i, r) in own {
        radiance[i as usize] = r;
    }
    for &(i, rays) in own_rays {
        shadow_rays[i as usize] += rays;
    }
    MethodOutput {
        radiance,
        shadow_rays,
        cut_size,
        point_labels: merged
            .row_of
            .iter()
            .map(|&r| out.point_labels[r as usize])
            .collect(),
        ..out
    }
}

impl SamplingRecovery {
    /// Steps 1–9 for the rows of `ctx.gather`; with `members` (the rows are merged), also the
    /// radiance of each gather point of a row of several that is shaded on its own, by the
    /// point's index, and the shadow rays of those rendered as rows of their own.
    fn render_rows(&self, ctx: &Context, members: Option<&Members>) -> Result<RowsOutput> {
        let tree = ctx.tree()?;
        let start = Instant::now();
        let points = &ctx.gather.points;
        // Step 1: slices.
        let scale = slicing::normal_scale(points);
        let keys = slicing::keys(points, scale);
        let slices = slicing::slices(&keys, self.params.slice_size);
        let slicing_seconds = start.elapsed().as_secs_f64();

        let bar = ctx.progress.bar(slices.len() as u64, "slices");
        let results: Vec<SliceResult> = slicing::map_largest_first(&slices, |s, rows| {
            let r = self.slice(ctx, tree, &keys, rows, s as u64, members);
            bar.inc(1);
            r
        });
        bar.finish_and_clear();
        let wall = start.elapsed().as_secs_f64() - slicing_seconds;

        let mut out = MethodOutput {
            radiance: vec![Vec3::ZERO; points.len()],
            shadow_rays: vec![0; points.len()],
            cut_size: vec![0; points.len()],
            point_labels: vec![0; points.len()],
            ..Default::default()
        };
        let mut times = StepTimes::default();
        let mut reports = Vec::with_capacity(results.len());
        let mut own = Vec::new();
        let mut apart = Vec::new();
        for (s, r) in results.into_iter().enumerate() {
            own.extend_from_slice(&r.members);
            apart.extend_from_slice(&r.apart);
            for (k, &row) in r.rows.iter().enumerate() {
                out.radiance[row as usize] = r.radiance[k];
                out.shadow_rays[row as usize] = r.rays[k];
                out.cut_size[row as usize] = r.report.cut as u32;
                out.point_labels[row as usize] = s as u32;
            }
            if r.report.failed {
                out.flagged_labels.push(s as u32);
            }
            for (t, x) in times.0.iter_mut().zip(r.times.0) {
                *t += x;
            }
            reports.push(r.report);
        }
        // Slices run in parallel: share the wall time out by each step's thread-seconds.
        let busy: f64 = times.0.iter().sum::<f64>().max(1e-12);
        out.phases.push(Phase::new("slicing", slicing_seconds));
        for (name, t) in STEPS.iter().zip(times.0) {
            out.phases.push(Phase::new(name, wall * t / busy));
        }
        // The points that see one of their row's largest columns otherwise than the row:
        // rows of their own, in slices of their own (their slices join the report).
        let mut own_rays = Vec::new();
        if let Some(m) = members.filter(|_| !apart.is_empty()) {
            apart.sort_unstable();
            apart.dedup();
            let sub = crate::gather::GatherPoints {
                points: apart.iter().map(|&q| m.points[q as usize]).collect(),
                emitted: Vec::new(),
                primary_rays: 0,
                spp: ctx.gather.spp,
            };
            let again = self
                .render_rows(
                    &Context {
                        gather: &sub,
                        ..*ctx
                    },
                    None,
                )?
                .out;
            own.retain(|(q, _)| apart.binary_search(q).is_err());
            own.extend(apart.iter().copied().zip(again.radiance.iter().copied()));
            own_rays.extend(apart.iter().copied().zip(again.shadow_rays.iter().copied()));
            for (p, q) in out.phases.iter_mut().zip(&again.phases) {
                p.seconds += q.seconds;
            }
            if let Diagnostics::SamplingRecovery(r) = again.diagnostics {
                reports.extend(r.per_slice);
            }
        }
        out.diagnostics =
            Diagnostics::SamplingRecovery(Box::new(Report::new(self.params, reports)));
        Ok(RowsOutput { out, own, own_rays })
    }

    /// Steps 2–9 for one slice.
    fn slice(
        &self,
        ctx: &Context,
        tree: &crate::light_tree::LightTree,
        all_keys: &[slicing::RowKey],
        rows: &[u32],
        s: u64,
        members: Option<&Members>,
    ) -> SliceResult {
        let p = &self.params;
        let mut times = StepTimes::default();
        let mut clock = Instant::now();
        let mut lap = |times: &mut StepTimes, step: usize| {
            times.0[step] += clock.elapsed().as_secs_f64();
            clock = Instant::now();
        };
        let mut rng = Rng::new(ctx.seed, Domain::Slice, s);
        let points: Vec<_> = rows
            .iter()
            .map(|&i| ctx.gather.points[i as usize])
            .collect();
        let keys: Vec<_> = rows.iter().map(|&i| all_keys[i as usize]).collect();

        // Step 2: the cut, from a few probe rows.
        let mut probe_idx: Vec<usize> = (0..points.len()).collect();
        rng.shuffle(&mut probe_idx);
        probe_idx.truncate(p.probe_rows);
        probe_idx.sort_unstable();
        let probes: Vec<_> = probe_idx.iter().map(|&i| points[i]).collect();
        let cut = cut::cut(&cut::CutInputs {
            scene: ctx.scene,
            tree,
            vpls: ctx.vpls,
            probes: &probes,
            d_min2: ctx.shading.d_min2,
            alpha: p.alpha,
            max_cut: p.max_cut,
            max_walk: p.max_walk,
            initial_cut: p.initial_cut,
            sub_depth: p.sub_depth,
            row_epsilon: p.row_refinement.then_some(p.row_epsilon),
        });
        lap(&mut times, 0);

        // Step 3: unshadowed values.
        let mut matrix = Reduced::new(
            points,
            &cut.nodes,
            tree,
            ctx.vpls,
            ctx.scene,
            ctx.tracer,
            ctx.shading.d_min2,
        );
        let n = matrix.n;
        lap(&mut times, 1);

        // Step 4: sparse sampling with adaptive rounds, which estimate each column's error.
        let neighbours = prediction::RowNeighbours::new(&keys);
        let (sampling, mut predictor) =
            sampling::sample(&mut matrix, &keys, &neighbours, &cut.nearby, p, &mut rng);
        // The flag: the slice's estimated error over its radiance above the threshold; the
        // repair traces its worst columns whole until the estimate is under it.
        let radiance_estimate = estimated_radiance(&matrix);
        let estimated_error = sampling.estimated_error(radiance_estimate);
        let flagged = estimated_error > p.slice_error_threshold;
        let rays_before_repair: u64 = matrix.rays.iter().map(|&r| r as u64).sum();
        let repaired = if flagged && p.repair {
            repair_columns(
                &sampling.column_estimate,
                p.slice_error_threshold * radiance_estimate,
            )
        } else {
            Vec::new()
        };
        let repair_entries = trace_columns(&mut matrix, &repaired);
        predictor.traced(&matrix, &repair_entries);
        let repair_rays = matrix.rays.iter().map(|&r| r as u64).sum::<u64>() - rays_before_repair;
        let mut left: f64 = sampling.column_estimate.iter().sum();
        for &j in &repaired {
            left -= sampling.column_estimate[j as usize];
        }
        let estimated_error_after = if radiance_estimate > 0.0 {
            left / radiance_estimate
        } else {
            estimated_error
        };
        lap(&mut times, 2);

        // Step 5a: the shadow-boundary corrector traces the entries whose neighbours disagree
        // (their rays are timed with the sampling's).
        let (votes, boundary) = prediction::correct(
            &matrix,
            &predictor,
            p.boundary_tracing,
            p.row_error_threshold,
        );
        drop(predictor);
        lap(&mut times, 3);
        matrix.trace(&boundary);
        let boundary_rays = boundary.len() as u64;
        lap(&mut times, 2);

        // Only noisy slices are separated (their noise is measured only with the separation
        // on); they hold out traced entries to test it on.
        let noise = p
            .separation
            .then(|| recovery::Noise::of(&matrix, &sampling.column_error))
            .filter(|noise| noise.is_noisy(p.min_noise));
        let noisy = noise.is_some();
        let held = recovery::HeldOut::take(&mut matrix, noisy, &mut rng);

        // Step 5b: prediction of the rest (D, Q).
        let filled = {
            // Only entries held out after the votes need a predictor over what is left.
            let predictor = std::cell::OnceCell::new();
            let vote = |i: usize, j: usize| {
                predictor
                    .get_or_init(|| {
                        prediction::Predictor::new(&matrix, &keys, &neighbours, &cut.nearby)
                    })
                    .vote(i, j)
            };
            prediction::fill(&matrix, vote, votes, noisy)
        };
        held.restore(&mut matrix);
        lap(&mut times, 3);

        // Step 6: rank, keeping the energy that is not the predictions' expected noise.
        let rank = match &noise {
            Some(noise) => {
                let energy = noise.energy_to_keep(filled.d.norm_squared(), p.energy);
                rank::estimate(&filled.d, energy, p.max_rank, &mut rng)
            }
            None => rank::RankEstimate::none(n),
        };
        lap(&mut times, 4);

        // Step 7: separation, kept only if it predicts the held-out entries better.
        let separated = noisy.then(|| {
            separation::separate(
                &filled.d,
                &filled.q,
                &filled.traced,
                rank.y0.clone(),
                p.max_iterations,
                p.tolerance,
            )
        });
        let report = separated.as_ref().map(|s| s.report).unwrap_or_default();
        let choice = held.choose(&matrix, &filled.guesses, separated.as_ref());
        lap(&mut times, 5);

        // Step 8: shading from the recovered matrix (or the predicted one, when it won).
        let recovered = separated.as_ref().filter(|_| choice.use_recovery);
        let mut radiance = shade::shade(&matrix, &filled.guesses, recovered);
        lap(&mut times, 6);

        // Step 9: each row refines its own cut where its bounds are large.
        let refined = if p.row_refinement {
            refine_rows::refine_rows(
                ctx,
                tree,
                &cut.nodes,
                &cut.families,
                &mut matrix,
                &filled.guesses,
                recovered,
                p.row_epsilon,
                p.row_max_splits,
                &mut radiance,
            )
        } else {
            refine_rows::RowRefinement::default()
        };
        lap(&mut times, 7);

        // The gather points of merged rows, each shaded at its own place with its row's
        // visibility (timed with the shading).
        let mut own = Vec::new();
        let mut apart: Vec<u32> = Vec::new();
        let (mut member_points, mut corrected_points, mut own_u_points) = (0, 0, 0);
        if let Some(m) = members {
            // Every point of a row of several other than the row's own: its index, its row
            // in the slice and its radiance so far (its own U with the row's V̂, or the
            // row's radiance).
            let mut shaded: Vec<(u32, u32, Vec3)> = Vec::new();
            // The rays they trace to their row's largest columns: (a place in `shaded`, the
            // column). First from [`CHECKED_FIRST`] points of each row spread over it; from
            // its other points (`later`) only where one of those sees a column otherwise
            // than the row. A point's own U of a column is found only where its visibility
            // differs from the row's.
            let mut checks: Vec<(u32, u32)> = Vec::new();
            let mut later: Vec<u32> = Vec::new();
            // Per merged row: its row in the slice, its largest columns, and its points in
            // `later`.
            let mut groups: Vec<(usize, Vec<u32>, std::ops::Range<usize>)> = Vec::new();
            let mut positions = Vec::new();
            let mut receivers = Vec::new();
            let mut values = Vec::new();
            let mut others: Vec<u32> = Vec::new();
            let merged_row = |k: usize| m.merged.members_of(rows[k] as usize).len() >= 2;
            // A row's points whose differences cancel take its radiance ([`shade::members`]):
            // each within the accuracy asked of the row refinement, at least
            // [`shade::CANCEL_WITHIN`].
            let cancel_within = if p.row_refinement {
                shade::CANCEL_WITHIN.max(p.row_epsilon)
            } else {
                shade::CANCEL_WITHIN
            };
            // The merged rows' lit entries and largest columns, a block of rows at a time.
            let mut block = shade::RowBlock::default();
            for (k, &row) in rows.iter().enumerate() {
                if k % ROW_BLOCK == 0 {
                    let end = (k + ROW_BLOCK).min(rows.len());
                    block.fill(&matrix, &filled.guesses, recovered, k..end, merged_row);
                }
                let of = m.merged.members_of(row as usize);
                if of.len() < 2 {
                    continue;
                }
                // The member that is the row's point (where the row is not a centroid) has
                // the row's radiance.
                let at = &matrix.points[k];
                others.clear();
                others.extend(of.iter().copied().filter(|&q| {
                    let gp = &m.points[q as usize];
                    gp.position != at.position || gp.wo != at.wo
                }));
                receivers.clear();
                receivers.extend(others.iter().map(|&q| {
                    let gp = &m.points[q as usize];
                    ShadingPoint::new(gp, &ctx.scene.materials[gp.material as usize])
                }));
                values.clear();
                let own_sum = block.own(k);
                shade::members(
                    &matrix,
                    k,
                    block.lit(k),
                    own_sum,
                    radiance[k],
                    &receivers,
                    ctx.shading.d_min2,
                    cancel_within,
                    &mut values,
                );
                let mut top = block.largest(k);
                // `--check-neighbours` (`p.check_neighbours`, off by default): the points check
                // only those of the largest columns whose visibility differs between the row and
                // one of its this many nearest rows in the slice (about the ring of pixels around
                // it at 8: [`prediction::RowNeighbours`]); where a column is seen alike over the
                // neighbourhood, a point inside the pixel is taken to see it alike too. A row with
                // fewer neighbours checks them all. At 8 spp (128², 10k VPLs, α 0.02, ρ₀ 0.02,
                // ε_row 0.3), one render each, 8 against every largest column: 48 % fewer shadow
                // rays on the Cornell box (0.847 M → 0.437 M) for a relative MSE 1.0 % higher,
                // 1.076× faster (interleaved, 7 rounds); 17–54 % fewer on six other scenes for a
                // relative MSE from 0.3 % lower (corner light) to 1.6 % higher (many small lights),
                // the two dragons 1.035× faster, the glossy floor 0.988× (its rays are cheap); 7 %
                // fewer on the thicket; the dragons' worst pixel 0.60 → 0.67. 16 neighbours saved
                // about as many rays for a relative MSE 0.4–0.8 % higher than checking every column
                // on the Cornell box, the slats and the dragons (8: 0.75–1.3 %) and took 7 % longer
                // on the Cornell box. Not the default, since the finer the setting the worse the
                // trade: in the spp8 suite's run with 8 on every rung (`89f0e5f`), at the defaults
                // 3–11 % fewer rays for a relative MSE up to 9 % higher (the Cornell box 2.38e-7 →
                // 2.60e-7) and 77 % higher on the many small lights (4.4e-7 → 7.8e-7; at α 0.006,
                // ε_row 0.02, 28 %). Requiring the row's own entry traced, or 2–3 traced
                // neighbours, still gave 7.8e-7 there and saved 5 % of the rays.
                let nearest = neighbours.of(k);
                let around = p.check_neighbours;
                if around > 0 && nearest.len() >= around {
                    let seen = |i: usize, j: u32| {
                        let e = matrix.at(i, j as usize);
                        shade::visibility(&matrix, &filled.guesses, recovered, e)
                    };
                    top.retain(|&j| {
                        let v = seen(k, j);
                        nearest[..around]
                            .iter()
                            .any(|&(r, _)| seen(r as usize, j) != v)
                    });
                }
                let first = shaded.len();
                for (&q, v) in others.iter().zip(&values) {
                    let v = match *v {
                        shade::Member::Row => radiance[k],
                        shade::Member::Own(v) => {
                            own_u_points += 1;
                            v
                        }
                        shade::Member::Apart => {
                            member_points += 1;
                            apart.push(q);
                            continue;
                        }
                    };
                    shaded.push((q, k as u32, v));
                }
                positions.clear();
                positions.extend(
                    shaded[first..]
                        .iter()
                        .map(|&(q, _, _)| m.points[q as usize].position),
                );
                let chosen = merge::spread(&positions, at.position, CHECKED_FIRST);
                let waiting = later.len();
                for (at, &now) in (first as u32..).zip(&chosen) {
                    if now {
                        checks.extend(top.iter().map(|&j| (at, j)));
                    } else {
                        later.push(at);
                    }
                }
                groups.push((k, top, waiting..later.len()));
            }
            lap(&mut times, 6);
            // Each point's visibility of its row's largest columns: where it differs from
            // the row's, the point is shaded with its own; a point whose differences carry
            // more than [`APART_SHARE`] of its row's radiance is rendered as a row of its own.
            let mut differs = vec![(DVec3::ZERO, 0.0f64); shaded.len()];
            // Per row of the slice, whether a check has seen a column otherwise than the row.
            let mut disagree = vec![false; matrix.m];
            let mut blocked = Vec::new();
            let mut rays = Vec::new();
            for pass in 0..2 {
                if pass == 1 {
                    checks.clear();
                    for (k, top, waiting) in &groups {
                        if disagree[*k] {
                            for &at in &later[waiting.clone()] {
                                checks.extend(top.iter().map(|&j| (at, j)));
                            }
                        }
                    }
                }
                for chunk in checks.chunks(256) {
                    rays.clear();
                    rays.extend(chunk.iter().map(|&(at, j)| {
                        let q = shaded[at as usize].0;
                        crate::shading::shadow_ray(
                            &m.points[q as usize],
                            &matrix.columns[j as usize],
                        )
                    }));
                    blocked.clear();
                    blocked.resize(chunk.len(), false);
                    ctx.tracer.occluded(&rays, &mut blocked);
                    for (&(at, j), &b) in chunk.iter().zip(&blocked) {
                        let (q, k, _) = shaded[at as usize];
                        matrix.rays[k as usize] += 1;
                        let e = matrix.at(k as usize, j as usize);
                        let v = shade::visibility(&matrix, &filled.guesses, recovered, e);
                        let seen = if b { 0.0 } else { 1.0 };
                        if seen != v {
                            disagree[k as usize] = true;
                            let gp = &m.points[q as usize];
                            let receiver =
                                ShadingPoint::new(gp, &ctx.scene.materials[gp.material as usize]);
                            let u = receiver
                                .unshadowed(&matrix.columns[j as usize], ctx.shading.d_min2);
                            let d = &mut differs[at as usize];
                            d.0 += u.as_dvec3() * (seen - v);
                            d.1 += luminance(u) as f64 * (seen - v).abs();
                        }
                    }
                }
            }
            for (&(q, k, r), &(delta, share)) in shaded.iter().zip(&differs) {
                let row = radiance[k as usize];
                member_points += 1;
                corrected_points += usize::from(share > 0.0);
                if share > APART_SHARE * luminance(row) as f64 {
                    apart.push(q);
                } else if share > 0.0 {
                    own.push((q, (r.as_dvec3() + delta).max(DVec3::ZERO).as_vec3()));
                } else if r != row {
                    own.push((q, r));
                }
            }
            lap(&mut times, 2);
        }

        let nonzero = matrix.state.iter().filter(|&&e| e != Entry::Zero).count();
        let traced_count = matrix.state.iter().filter(|e| e.is_sampled()).count();
        let apart_points = apart.len();
        SliceResult {
            rows: rows.to_vec(),
            radiance,
            members: own,
            apart,
            rays: matrix.rays.clone(),
            report: SliceReport {
                rows: matrix.m,
                cut: n,
                sampled_fraction: traced_count as f64 / nonzero.max(1) as f64,
                rounds: sampling.rounds,
                rank: rank.rank,
                iterations: report.iterations,
                residual: report.residual,
                validation_error: sampling.worst_error,
                estimated_error,
                estimated_error_after_repair: estimated_error_after,
                failed: flagged,
                repaired_columns: repaired.len(),
                repair_rays,
                boundary_rays,
                refined_rows: refined.refined_rows,
                capped_rows: refined.capped_rows,
                refine_rays: refined.rays,
                verify_rays: refined.verify_rays,
                recovery_used: choice.use_recovery,
                held_out: choice.held_out,
                held_out_error_prediction: choice.prediction_error,
                held_out_error_recovery: choice.recovery_error,
                member_points,
                corrected_points,
                apart_points,
                own_u_points,
            },
            times,
        }
    }
}

/// The slice's radiance (luminance, summed over rows) as far as it is known before the
/// prediction: traced entries exact, untraced ones by the column's traced visible share.
fn estimated_radiance(matrix: &Reduced) -> f64 {
    let mut total = 0.0;
    for j in 0..matrix.n {
        let (mut traced_u, mut visible_u, mut unknown_u) = (0.0f64, 0.0f64, 0.0f64);
        let at = matrix.at(0, j);
        let (u, state) = (&matrix.u[at..][..matrix.m], &matrix.state[at..][..matrix.m]);
        // Selects, not branches on the states (a mixed column mispredicts them): adding 0 to a
        // sum of U ≥ 0 leaves it as it was, so the sums are those of the branches.
        for (&u, &e) in u.iter().zip(state) {
            let u = u as f64;
            unknown_u += if e == Entry::Unknown { u } else { 0.0 };
            traced_u += if e.is_sampled() { u } else { 0.0 };
            visible_u += if e == Entry::Visible { u } else { 0.0 };
        }
        let share = if traced_u > 0.0 {
            visible_u / traced_u
        } else {
            1.0
        };
        total += visible_u + share * unknown_u;
    }
    total
}

/// The repair: the columns with the largest estimated errors, worst first, until what is left
/// is at most `budget`.
fn repair_columns(column_estimate: &[f64], budget: f64) -> Vec<u32> {
    let mut order: Vec<u32> = (0..column_estimate.len() as u32)
        .filter(|&j| column_estimate[j as usize] > 0.0)
        .collect();
    order.sort_by(|&a, &b| {
        column_estimate[b as usize]
            .total_cmp(&column_estimate[a as usize])
            .then(a.cmp(&b))
    });
    let mut left: f64 = column_estimate.iter().sum();
    let mut picked = Vec::new();
    for j in order {
        if left <= budget {
            break;
        }
        left -= column_estimate[j as usize];
        picked.push(j);
    }
    picked
}

/// Trace every untraced entry of `columns`; returns them.
fn trace_columns(matrix: &mut Reduced, columns: &[u32]) -> Vec<(u32, u32)> {
    let entries: Vec<(u32, u32)> = columns
        .iter()
        .flat_map(|&j| {
            matrix
                .unknown_rows(j as usize)
                .into_iter()
                .map(move |i| (i, j))
        })
        .collect();
    matrix.trace(&entries);
    entries
}
