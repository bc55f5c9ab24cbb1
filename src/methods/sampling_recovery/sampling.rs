//! Step 4, sparse sampling: shadow rays for a random fraction ρ₀ of every column, then
//! adaptive rounds for the columns whose prediction fails validation (methods.md §2.4).
//!
//! Each round draws, for every column still open, a fresh batch of untraced rows, decides them
//! from what is traced so far by the same rule as the final prediction ([`decide`]: with the
//! shadow-boundary corrector, an entry whose neighbours disagree would be traced, so it cannot
//! be wrong), then traces them. The mispredicted share of the batch's unshadowed luminance is
//! the column's validation error; the batches' mispredicted luminance per row, pooled over the
//! rounds, times the rows still untraced, is the column's estimated error, which the slice's
//! flag and repair add up (in the units of the image: see
//! [`SamplingReport::estimated_error`]). [choice] Pooled, not the last batch's: the rounds stop
//! when a batch looks good, so the last batch alone is biased low (on a test slice it said
//! 1.2 % where the image was 7.4 % off); earlier batches, predicted from fewer samples, err on
//! the safe side. A column within the
//! threshold is done; one above it gets another ρ₀ of its rows, until a cap on its traced share
//! or on the rounds.
//!
//! [choice] Initial samples are stratified along the kd order (one random row per stratum), so
//! that every stretch of the slice has a traced neighbour; columns with at most
//! `exact_below` non-zero entries are traced whole. [choice] The validation error is weighted
//! by U: counted in rows, it came in steps of 1/32 just above the 3 % threshold, so that one
//! wrong row of a dim entry kept a column open.

use super::matrix::{Entry, Reduced};
use super::prediction::{Decision, Predictor, RowNeighbours, decide};
use super::slicing::RowKey;
use crate::config::RecoveryParams;
use crate::rng::Rng;

/// How sampling went.
#[derive(Clone, Debug, Default)]
pub struct SamplingReport {
    /// Validation rounds run.
    pub rounds: u32,
    /// Columns whose validation error stayed above the threshold.
    pub failed: Vec<u32>,
    /// Largest final validation error over the columns.
    pub worst_error: f32,
    /// Each column's last validation error (0 where nothing was left to predict).
    pub column_error: Vec<f32>,
    /// Each column's estimated error (luminance) over its untraced entries: its validation
    /// batches' mispredicted U per row, pooled over the rounds, times the rows still untraced.
    pub column_estimate: Vec<f64>,
}

impl SamplingReport {
    /// The slice's estimated error over `radiance` (its pixels' summed luminance): Σ_j of the
    /// columns' estimates / Σ L. It bounds the luminance-weighted mean relative error of the
    /// slice's pixels, Σ_i |L̂_i − L_i| / Σ_i L_i, if every validation batch is representative
    /// of its column.
    pub fn estimated_error(&self, radiance: f64) -> f64 {
        let e: f64 = self.column_estimate.iter().sum();
        if radiance > 0.0 {
            e / radiance
        } else if e > 0.0 {
            f64::INFINITY
        } else {
            0.0
        }
    }
}

/// One random row from each of `k` equal strata of `rows`.
fn stratified(rows: &[u32], k: usize, rng: &mut Rng) -> Vec<u32> {
    let k = k.min(rows.len());
    (0..k)
        .map(|s| {
            let (a, b) = (s * rows.len() / k, (s + 1) * rows.len() / k);
            rows[a + rng.below((b - a) as u32) as usize]
        })
        .collect()
}

/// Sample the slice's matrix; returns the report and a predictor over every entry traced.
pub fn sample<'a>(
    matrix: &mut Reduced,
    keys: &'a [RowKey],
    neighbours: &'a RowNeighbours,
    nearby: &'a [(u32, u32)],
    params: &RecoveryParams,
    rng: &mut Rng,
) -> (SamplingReport, Predictor<'a>) {
    let n = matrix.n;
    let nonzero: Vec<usize> = (0..n).map(|j| matrix.nonzero(j)).collect();
    // Initial samples.
    let mut entries = Vec::new();
    for (j, &nz) in nonzero.iter().enumerate() {
        let rows = matrix.unknown_rows(j);
        let picked = if nz <= params.exact_below {
            rows
        } else {
            let k = ((params.sample_rate as f64 * nz as f64).ceil() as usize).max(2);
            stratified(&rows, k, rng)
        };
        entries.extend(picked.into_iter().map(|i| (i, j as u32)));
    }
    matrix.trace(&entries);
    // One predictor for every round, taking in each round's traces.
    let mut predictor = Predictor::new(matrix, keys, neighbours, nearby);

    let mut report = SamplingReport::default();
    let mut open: Vec<usize> = (0..n).filter(|&j| matrix.has_unknown(j)).collect();
    let mut errors = vec![0.0f32; n];
    let mut estimate = vec![0.0f64; n];
    // Per column, over every round: mispredicted U and validated rows.
    let mut pooled = vec![(0.0f64, 0u32); n];
    let mut rows = Vec::new();
    while !open.is_empty() && (report.rounds as usize) < params.max_rounds {
        report.rounds += 1;
        // Decide a fresh batch per open column from what is traced, then trace it.
        let mut batch = Vec::new();
        let mut guesses = Vec::new();
        for &j in &open {
            matrix.unknown_rows_into(j, &mut rows);
            rng.choose_into_front(&mut rows, params.validation_batch);
            rows.truncate(params.validation_batch);
            for &i in &rows {
                let vote = predictor.vote_of(i as usize, j);
                guesses.push(decide(vote, params.boundary_tracing));
                batch.push((i, j as u32));
            }
        }
        matrix.trace(&batch);
        predictor.traced(matrix, &batch);
        // Per column: mispredicted U, all U, rows of the batch.
        let mut wrong = vec![(0.0f64, 0.0f64, 0u32); n];
        for (&(i, j), &guess) in batch.iter().zip(&guesses) {
            let k = matrix.at(i as usize, j as usize);
            let seen = if matrix.state[k] == Entry::Visible {
                Decision::Visible
            } else {
                Decision::Blocked
            };
            let u = matrix.u[k] as f64;
            let w = &mut wrong[j as usize];
            if guess != Decision::Trace && guess != seen {
                w.0 += u;
            }
            w.1 += u;
            w.2 += 1;
        }
        let mut more = Vec::new();
        let mut still_open = Vec::new();
        for &j in &open {
            let (bad, all, rows_in_batch) = wrong[j];
            let unknown = matrix.unknown_count(j);
            errors[j] = if all > 0.0 { (bad / all) as f32 } else { 0.0 };
            let p = &mut pooled[j];
            p.0 += bad;
            p.1 += rows_in_batch;
            estimate[j] = if p.1 > 0 {
                p.0 / p.1 as f64 * unknown as f64
            } else {
                0.0
            };
            if errors[j] <= params.validation_threshold {
                continue;
            }
            let traced = nonzero[j] - unknown;
            let capped = traced as f32 >= params.max_sample_rate * nonzero[j] as f32;
            if capped || report.rounds as usize == params.max_rounds {
                report.failed.push(j as u32);
                continue;
            }
            let k = ((params.sample_rate as f64 * nonzero[j] as f64).ceil() as usize).max(1);
            matrix.unknown_rows_into(j, &mut rows);
            more.extend(stratified(&rows, k, rng).into_iter().map(|i| (i, j as u32)));
            still_open.push(j);
        }
        matrix.trace(&more);
        predictor.traced(matrix, &more);
        open = still_open
            .into_iter()
            .filter(|&j| matrix.has_unknown(j))
            .collect();
    }
    report.worst_error = errors.iter().copied().fold(0.0, f32::max);
    report.column_error = errors;
    report.column_estimate = estimate;
    (report, predictor)
}
