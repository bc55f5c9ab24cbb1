//! The recovery choice: whether a slice is separated at all, and whether the separation's
//! recovered matrix or the prediction shades it, decided on held-out traced entries.
//!
//! [choice] Only slices whose predictions are measurably noisy are separated: where the
//! expected energy of wrong predictions (each column's validation error times its untraced
//! entries' U²) is below `min_noise` of the slice's energy, there is nothing sparse to find, and
//! the low-rank fit could only add its truncation error. A noisy slice holds out a tenth of each
//! column's traced entries: they are predicted and recovered like untraced ones, and the
//! recovery shades the slice only where it predicts them better than the prediction does.

use super::matrix::{Entry, Reduced};
use super::prediction::Guesses;
use super::separation::Separated;
use crate::rng::Rng;

/// The expected energy of wrong predictions in a slice, against its whole energy.
#[derive(Clone, Copy, Debug)]
pub struct Noise {
    /// Σ_j (validation error of column j) · Σ_{i untraced} U_ij².
    pub expected: f64,
    /// Σ U_ij² over the slice.
    pub total: f64,
}

impl Noise {
    /// The noise of `matrix`, given each column's validation error.
    pub fn of(matrix: &Reduced, column_error: &[f32]) -> Self {
        let column = |j: usize| -> f64 {
            let e = column_error.get(j).copied().unwrap_or(0.0) as f64;
            let u2: f64 = (0..matrix.m)
                .filter(|&i| matrix.state[matrix.at(i, j)] == Entry::Unknown)
                .map(|i| (matrix.u[matrix.at(i, j)] as f64).powi(2))
                .sum();
            e * u2
        };
        Self {
            expected: (0..matrix.n).map(column).sum(),
            total: matrix.u.iter().map(|&u| (u as f64).powi(2)).sum(),
        }
    }

    /// Whether the slice is worth separating: its expected noise is above `min_noise` of its
    /// energy.
    pub fn is_noisy(&self, min_noise: f64) -> bool {
        self.total > 0.0 && self.expected / self.total > min_noise
    }

    /// The share of `d`'s energy the rank keeps: what is not the predictions' expected noise,
    /// between ½ and `at_most`.
    pub fn energy_to_keep(&self, d_norm2: f64, at_most: f64) -> f64 {
        if d_norm2 > 0.0 {
            (1.0 - self.expected / d_norm2).clamp(0.5, at_most)
        } else {
            at_most
        }
    }
}

/// Traced entries set aside as a test set.
pub struct HeldOut {
    entries: Vec<(usize, Entry)>,
}

/// Which matrix shades the slice, and the held-out errors that chose it.
#[derive(Clone, Copy, Debug, Default)]
pub struct Choice {
    /// Whether the recovered matrix shades the slice.
    pub use_recovery: bool,
    /// Traced entries held out.
    pub held_out: usize,
    /// Error (Frobenius, luminance) of the prediction on them.
    pub prediction_error: f64,
    /// Error of the recovery on them (0 without a separation).
    pub recovery_error: f64,
}

impl HeldOut {
    /// Hold out a tenth of each column's traced entries of `matrix` (none unless `noisy`):
    /// they become unknown until [`HeldOut::restore`].
    pub fn take(matrix: &mut Reduced, noisy: bool, rng: &mut Rng) -> Self {
        let mut entries = Vec::new();
        for j in (0..matrix.n).filter(|_| noisy) {
            let mut traced: Vec<usize> = (0..matrix.m)
                .filter(|&i| matrix.state[matrix.at(i, j)].is_sampled())
                .collect();
            rng.shuffle(&mut traced);
            for &i in traced.iter().take(traced.len() / 10) {
                let k = matrix.at(i, j);
                entries.push((k, matrix.state[k]));
                matrix.state[k] = Entry::Unknown;
            }
        }
        Self { entries }
    }

    /// Put the held-out entries' traced states back.
    pub fn restore(&self, matrix: &mut Reduced) {
        for &(k, e) in &self.entries {
            matrix.state[k] = e;
        }
    }

    /// Compare the predictions `guesses` and the recovery `separated` on the held-out
    /// entries; the recovery wins only if it converged and errs less.
    pub fn choose(
        &self,
        matrix: &Reduced,
        guesses: &Guesses,
        separated: Option<&Separated>,
    ) -> Choice {
        let (mut prediction, mut recovery) = (0.0, 0.0);
        for &(k, e) in &self.entries {
            let truth = if e == Entry::Visible {
                matrix.u[k] as f64
            } else {
                0.0
            };
            let predicted = if guesses.visible(k) {
                matrix.u[k] as f64
            } else {
                0.0
            };
            prediction += (predicted - truth).powi(2);
            if let Some(s) = separated {
                recovery += (recovered(s, matrix, k) - truth).powi(2);
            }
        }
        Choice {
            use_recovery: separated.is_some_and(|s| !s.report.failed) && recovery < prediction,
            held_out: self.entries.len(),
            prediction_error: prediction.sqrt(),
            recovery_error: recovery.sqrt(),
        }
    }
}

/// The recovered entry `k`: the low-rank part, clamped to `[0, U]` (methods.md §2.8).
pub fn recovered(s: &Separated, matrix: &Reduced, k: usize) -> f64 {
    s.low_rank[k].clamp(0.0, matrix.u[k] as f64)
}
