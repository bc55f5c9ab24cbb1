//! Step 3, the reduced lighting matrix of a slice: unshadowed values and what is known of
//! visibility (methods.md §2.3).
//!
//! Column-major: entry (i, j) — row i of the slice, column j of its cut — is at `j * rows + i`.

use glam::Vec3;

use crate::accel::Tracer;
use crate::color::luminance;
use crate::gather::GatherPoint;
use crate::shading::{ShadingPoint, ShadingRows, shadow_ray};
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

/// Up to 64 entries' states as `K` bit sets, eight entries at a time: `select` maps the eight
/// states as bytes (Zero 0b00, Unknown 0b01, Visible 0b10, Blocked 0b11) to `K` words with bit
/// 0 of each byte set or clear, and one multiplication gathers those eight bits.
#[inline]
pub(super) fn gather_bits<const K: usize>(
    entries: &[Entry],
    select: impl Fn(u64) -> [u64; K],
) -> [u64; K] {
    const GATHER: u64 = 0x0102_0408_1020_4080;
    let mut out = [0u64; K];
    for (c, eight) in entries.chunks(8).enumerate() {
        let mut bytes = [0u8; 8];
        for (b, &e) in bytes.iter_mut().zip(eight) {
            *b = e as u8;
        }
        for (o, x) in out.iter_mut().zip(select(u64::from_le_bytes(bytes))) {
            *o |= (x.wrapping_mul(GATHER) >> 56) << (8 * c);
        }
    }
    out
}

/// Bit 0 of every byte.
pub(super) const LOW: u64 = 0x0101_0101_0101_0101;

/// Bit k: entry k is unknown (up to 64 entries).
pub(super) fn unknown_bits(entries: &[Entry]) -> u64 {
    // Unknown is the one state 0b01.
    gather_bits(entries, |x| [x & !(x >> 1) & LOW])[0]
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
        let mut receivers = ShadingRows::new(
            points
                .iter()
                .map(|p| ShadingPoint::new(p, &scene.materials[p.material as usize]))
                .collect(),
        );
        // Column by column, each column's luminances and states while its U is in cache.
        let (mut u_rgb, mut u, mut state) = (
            Vec::with_capacity(m * n),
            Vec::with_capacity(m * n),
            Vec::with_capacity(m * n),
        );
        for c in &columns {
            let start = u_rgb.len();
            receivers.unshadowed_into(c, d_min2, &mut u_rgb);
            u.extend(u_rgb[start..].iter().map(|&c| luminance(c)));
            state.extend(u[start..].iter().map(|&v| match v > 0.0 {
                true => Entry::Unknown,
                false => Entry::Zero,
            }));
        }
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
        for (w, chunk) in self.column_states(j).chunks(64).enumerate() {
            let mut left = unknown_bits(chunk);
            while left != 0 {
                rows.push((w * 64) as u32 + left.trailing_zeros());
                left &= left - 1;
            }
        }
    }

    /// How many entries of column `j` are still unknown.
    pub fn unknown_count(&self, j: usize) -> usize {
        self.column_states(j)
            .chunks(64)
            .map(|chunk| unknown_bits(chunk).count_ones() as usize)
            .sum()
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

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::rng::{Domain, Rng};

    /// A tracer for matrices whose tests trace nothing: never asked.
    pub(in crate::methods::sampling_recovery) struct NoTracer;
    impl Tracer for NoTracer {
        fn backend(&self) -> crate::accel::Backend {
            crate::accel::Backend::Bvh
        }
        fn intersect(&self, _: &[crate::accel::Ray], _: &mut [crate::accel::Hit]) {
            unreachable!()
        }
        fn occluded(&self, _: &[crate::accel::Ray], _: &mut [bool]) {
            unreachable!()
        }
    }

    #[test]
    fn unknown_rows_from_bits_are_those_of_the_states() {
        let mut rng = Rng::new(6, Domain::Method, 0);
        let tracer = NoTracer;
        for m in [1, 7, 63, 64, 65, 130, 1000] {
            let mut matrix = Reduced::blank(m, 3, &tracer);
            for (j, density) in [0.0, 0.5, 0.97].into_iter().enumerate() {
                for i in 0..m {
                    let k = matrix.at(i, j);
                    matrix.state[k] = if rng.next_f32() < density {
                        Entry::Unknown
                    } else {
                        [Entry::Zero, Entry::Visible, Entry::Blocked][rng.below(3) as usize]
                    };
                }
                let want: Vec<u32> = (0..m as u32)
                    .filter(|&i| matrix.state[matrix.at(i as usize, j)] == Entry::Unknown)
                    .collect();
                let mut rows = vec![99];
                matrix.unknown_rows_into(j, &mut rows);
                assert_eq!(rows, want, "{m} rows, column {j}");
                assert_eq!(matrix.unknown_count(j), want.len(), "{m} rows, column {j}");
                assert_eq!(matrix.has_unknown(j), !want.is_empty());
            }
        }
    }
}
