//! Step 3, the reduced lighting matrix of a slice: unshadowed values and what is known of
//! visibility (methods.md §2.3).
//!
//! Column-major: entry (i, j) — row i of the slice, column j of its cut — is at `j * rows + i`.

use glam::Vec3;

use crate::accel::Tracer;
use crate::color::luminance;
use crate::gather::GatherPoint;
use crate::shading::{shadow_ray, unshadowed};
use crate::vpl::Vpl;

/// What is known of an entry's visibility: one byte, the traced states 0b10 and 0b11 (the
/// prediction reads eight at a time).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Entry {
    /// `U_ij = 0`: nothing to know.
    Zero = 0,
    /// Not traced.
    Unknown = 1,
    /// Traced: visible.
    Visible = 2,
    /// Traced: blocked.
    Blocked = 3,
}

impl Entry {
    /// Whether a shadow ray has decided this entry.
    pub fn is_sampled(self) -> bool {
        matches!(self, Entry::Visible | Entry::Blocked)
    }
}

/// A slice's reduced matrix.
pub struct Reduced<'a> {
    /// The slice's gather points, in kd order.
    pub points: Vec<GatherPoint>,
    /// The column VPLs: each cut node's representative with the node's intensity.
    pub columns: Vec<Vpl>,
    /// Rows.
    pub m: usize,
    /// Columns.
    pub n: usize,
    /// `U_ij`, RGB.
    pub u_rgb: Vec<Vec3>,
    /// `U_ij`, luminance.
    pub u: Vec<f32>,
    /// What is known of `V_ij`.
    pub state: Vec<Entry>,
    /// Shadow rays traced per row.
    pub rays: Vec<u32>,
    tracer: &'a dyn Tracer,
}

impl<'a> Reduced<'a> {
    /// The matrix of `points` × the cut `nodes`, with every `U_ij` evaluated and nothing traced.
    pub fn new(
        points: Vec<GatherPoint>,
        nodes: &[u32],
        tree: &crate::light_tree::LightTree,
        vpls: &[Vpl],
        scene: &crate::scene::Scene,
        tracer: &'a dyn Tracer,
        d_min2: f32,
    ) -> Self {
        let (m, n) = (points.len(), nodes.len());
        let columns: Vec<Vpl> = nodes
            .iter()
            .map(|&id| tree.node(id).representative(vpls))
            .collect();
        let mut u_rgb = Vec::with_capacity(m * n);
        for c in &columns {
            for p in &points {
                u_rgb.push(unshadowed(
                    p,
                    &scene.materials[p.material as usize],
                    c,
                    d_min2,
                ));
            }
        }
        let u: Vec<f32> = u_rgb.iter().map(|&c| luminance(c)).collect();
        let state = u
            .iter()
            .map(|&v| if v > 0.0 { Entry::Unknown } else { Entry::Zero })
            .collect();
        Self {
            points,
            columns,
            m,
            n,
            u_rgb,
            u,
            state,
            rays: vec![0; m],
            tracer,
        }
    }

    /// An `m` × `n` matrix with no gather points or columns, every U 1 and every entry
    /// unknown: for tests of what is done with the states.
    #[cfg(test)]
    pub fn blank(m: usize, n: usize, tracer: &'a dyn Tracer) -> Self {
        Self {
            points: Vec::new(),
            columns: Vec::new(),
            m,
            n,
            u_rgb: vec![Vec3::ONE; m * n],
            u: vec![1.0; m * n],
            state: vec![Entry::Unknown; m * n],
            rays: vec![0; m],
            tracer,
        }
    }

    /// Index of entry (i, j).
    #[inline]
    pub fn at(&self, i: usize, j: usize) -> usize {
        j * self.m + i
    }

    /// Trace the entries `(i, j)` (all unknown), in batches, recording their visibility.
    pub fn trace(&mut self, entries: &[(u32, u32)]) {
        const BATCH: usize = 256;
        let mut rays = Vec::with_capacity(BATCH);
        let mut blocked = vec![false; BATCH];
        for chunk in entries.chunks(BATCH) {
            rays.clear();
            rays.extend(
                chunk
                    .iter()
                    .map(|&(i, j)| shadow_ray(&self.points[i as usize], &self.columns[j as usize])),
            );
            let out = &mut blocked[..chunk.len()];
            self.tracer.occluded(&rays, out);
            for (&(i, j), &b) in chunk.iter().zip(out.iter()) {
                let k = self.at(i as usize, j as usize);
                debug_assert_eq!(self.state[k], Entry::Unknown);
                self.state[k] = if b { Entry::Blocked } else { Entry::Visible };
                self.rays[i as usize] += 1;
            }
        }
    }

    /// The states of column `j`'s entries, row by row.
    pub fn column_states(&self, j: usize) -> &[Entry] {
        &self.state[j * self.m..(j + 1) * self.m]
    }

    /// Entries of column `j` that are still unknown.
    pub fn unknown_rows(&self, j: usize) -> Vec<u32> {
        let mut rows = Vec::new();
        self.unknown_rows_into(j, &mut rows);
        rows
    }

    /// [`Reduced::unknown_rows`] into `rows` (cleared first).
    pub fn unknown_rows_into(&self, j: usize, rows: &mut Vec<u32>) {
        rows.clear();
        rows.extend(
            self.column_states(j)
                .iter()
                .enumerate()
                .filter(|&(_, &e)| e == Entry::Unknown)
                .map(|(i, _)| i as u32),
        );
    }

    /// How many entries of column `j` are still unknown.
    pub fn unknown_count(&self, j: usize) -> usize {
        self.column_states(j)
            .iter()
            .filter(|&&e| e == Entry::Unknown)
            .count()
    }

    /// Whether column `j` has an entry still unknown.
    pub fn has_unknown(&self, j: usize) -> bool {
        self.column_states(j).contains(&Entry::Unknown)
    }

    /// Number of non-zero entries of column `j`.
    pub fn nonzero(&self, j: usize) -> usize {
        self.column_states(j)
            .iter()
            .filter(|&&e| e != Entry::Zero)
            .count()
    }
}
