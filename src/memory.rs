//! Memory: the limit a render must fit in, and an estimate of what a render will need, made
//! before anything big is allocated.
//!
//! The estimate is a per-item model: bytes per gather point, per pixel, per VPL, per triangle
//! and the method's own buffers, from the sizes of the types involved and what each phase
//! holds at once. It is rough (allocator slack, rayon's per-thread buffers and the encoders'
//! internal buffers are not itemised) but meant to be honest, checked against the peak
//! resident memory (`VmHWM`) the stats JSON reports: the Cornell box at 2048² with one VPL
//! (estimate 640 MiB, peak 619 MiB), at 16² with 1M VPLs and Lightcuts (309 MiB, 312 MiB),
//! the dragons on each back end (Embree 276 MiB, 249 MiB; obvhs 568 MiB, 516 MiB). 8192² at
//! one sample is estimated at 10 GiB.
//!
//! The peak comes from one of two phases, plus what stays resident throughout:
//! - resident: the scene (positions, triangles) and the tracer (Embree's BVH or obvhs');
//! - gather phase: every primary ray and two copies of the gather points (per batch, then
//!   concatenated), plus the per-pixel emitted radiance;
//! - gather phase over, method phase: the gather points, the method's per-point outputs, the
//!   VPLs (twice while they are collected from their paths), the light tree, the method's own
//!   buffers (sampling-recovery: one reduced matrix per thread), and the per-pixel buffers of
//!   the film, the stats and the encoders.

use crate::accel::{Backend, Ray};
use crate::config::RenderSettings;
use crate::error::{Error, Result};
use crate::gather::GatherPoint;
use crate::light_tree::Node;
use crate::methods::MethodKind;
use crate::scene::Scene;
use crate::vpl::Vpl;

/// The limit when the machine's memory is unknown (8 GiB).
pub const FALLBACK_LIMIT: u64 = 8 << 30;

/// The share of physical memory the default limit allows (75 %: the rest is for the system
/// and whatever else runs).
pub const DEFAULT_SHARE: f64 = 0.75;

/// Bytes of tracer per triangle, from the peak memory of the dragon scene (1.7M triangles)
/// less its scene: Embree's BVH with its copy of the triangles (about 130), and obvhs' CWBVH
/// with the build's temporaries (about 290); rounded up.
pub fn tracer_bytes_per_triangle(backend: Backend) -> u64 {
    match backend {
        Backend::Embree => 144,
        Backend::Bvh => 320,
    }
}

/// Bytes per gather point in the gather phase: its primary ray and two copies of the point.
pub const fn gather_bytes_per_sample() -> u64 {
    (std::mem::size_of::<(u32, Ray)>() + 2 * std::mem::size_of::<GatherPoint>()) as u64
}

/// Bytes per gather point in the method phase: the point and the method's outputs for it
/// (radiance, shadow rays, cut size, slice label).
pub const fn method_bytes_per_sample() -> u64 {
    (std::mem::size_of::<GatherPoint>() + 12 + 4 + 4 + 4) as u64
}

/// Bytes per gather point of the methods that slice them: its 6-D key, its place in its slice's
/// list, and the slice's results for it (row, radiance, rays) before they are scattered back.
pub const fn sliced_bytes_per_sample() -> u64 {
    (std::mem::size_of::<crate::methods::slicing::RowKey>() + 4 + 4 + 12 + 4) as u64
}

/// Bytes per pixel of the film, the stats and the encoders: emitted radiance and image (RGB
/// f32), shadow rays and cut size per pixel (u64) and their f64 copies for the summaries, the
/// EXR's scan lines, the PNG's and heatmaps' 8-bit RGB.
pub const PIXEL_BYTES: u64 = 12 + 12 + 2 * 8 + 2 * 8 + 12 + 3 * 3;

/// Bytes per VPL: the set, its paths' copies while they are collected, the path bookkeeping.
pub const fn vpl_bytes() -> u64 {
    (2 * std::mem::size_of::<Vpl>() + 32) as u64
}

/// Bytes per VPL of the light tree: about two nodes, the leaf order, and the builder's child
/// links and sort keys.
pub const fn tree_bytes_per_vpl() -> u64 {
    (2 * std::mem::size_of::<Node>() + 4 + 2 * 8 + 16) as u64
}

/// Bytes per entry of a sampling-recovery slice matrix: U in RGB and luminance, the state of
/// V, the prediction and its confidence (f64), the traced mask, and the separation's two
/// factors and their previous iterate (f64).
pub const RECOVERY_BYTES_PER_ENTRY: u64 = 12 + 4 + 1 + 8 + 8 + 1 + 3 * 8;

/// Physical memory in bytes (`MemTotal` of `/proc/meminfo`), if the system says.
pub fn physical() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

/// The default limit: [`DEFAULT_SHARE`] of physical memory, or [`FALLBACK_LIMIT`].
pub fn default_limit() -> u64 {
    physical().map_or(FALLBACK_LIMIT, |m| (m as f64 * DEFAULT_SHARE) as u64)
}

/// Where the default limit comes from, for help texts.
pub const DEFAULT_LIMIT_HELP: &str =
    "75 % of physical memory (MemTotal of /proc/meminfo), or 8 GiB where that is unknown";

/// Parse a size: a number of bytes with an optional binary unit (`K`, `M`, `G`, `T`, also
/// written `KiB`, `MB`…; all powers of 1024), such as `512M`, `1.5G` or `17179869184`.
pub fn parse_size(s: &str) -> std::result::Result<u64, String> {
    let t = s.trim();
    let split = t.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let scale: u64 = match unit.to_ascii_lowercase().as_str() {
        "" | "b" => 1,
        "k" | "kb" | "kib" => 1 << 10,
        "m" | "mb" | "mib" => 1 << 20,
        "g" | "gb" | "gib" => 1 << 30,
        "t" | "tb" | "tib" => 1 << 40,
        _ => {
            return Err(format!(
                "unknown unit '{unit}' in '{s}' (expected K, M, G or T)"
            ));
        }
    };
    let value: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a size (for example 512M or 16G)"))?;
    let bytes = value * scale as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("'{s}' is not a size of at least one byte"));
    }
    Ok(bytes as u64)
}

/// `bytes` for people: `812 MiB`, `9.7 GiB`.
pub fn format_size(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= (1u64 << 30) as f64 {
        format!("{:.1} GiB", b / (1u64 << 30) as f64)
    } else if b >= (1u64 << 20) as f64 {
        format!("{:.0} MiB", b / (1u64 << 20) as f64)
    } else if b >= 1024.0 {
        format!("{:.0} KiB", b / 1024.0)
    } else {
        format!("{bytes} bytes")
    }
}

/// What a render will need, item by item.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Estimate {
    /// The scene's positions and triangles (resident).
    pub scene: u64,
    /// The tracer (resident).
    pub tracer: u64,
    /// The gather phase of a tile (the largest): primary rays, gather points twice, per-pixel
    /// emitted radiance.
    pub gather_phase: u64,
    /// Method phase: the gather points of a tile and the method's outputs for them.
    pub points: u64,
    /// Method phase: the per-pixel buffers of film, stats and encoders.
    pub per_pixel: u64,
    /// Method phase: the VPLs.
    pub vpls: u64,
    /// Method phase: the light tree.
    pub tree: u64,
    /// Method phase: the method's own buffers.
    pub method: u64,
    /// The estimated peak: resident + the larger phase.
    pub total: u64,
}

impl Estimate {
    /// The estimate for rendering `scene` with `settings` on `backend` (`None`: the tracer is
    /// not counted), with `threads` worker threads.
    pub fn of(
        scene: &Scene,
        settings: &RenderSettings,
        backend: Option<Backend>,
        threads: usize,
    ) -> Self {
        let pixels = scene.camera.width as u64 * scene.camera.height as u64;
        // The frame is rendered tile by tile: the gather points and the method's buffers are
        // those of one tile (the first is the largest), with its share of the budgets.
        let grid = crate::tiles::Grid::of(scene, settings);
        let first = grid.rect(0);
        let samples = first.area().saturating_mul(settings.spp as u64);
        let settings = &crate::tiles::settings_for(settings, &grid, first);
        let method = settings.method;
        let vpls = if method == MethodKind::Path {
            0
        } else {
            scene.vpl.count as u64
        };
        let mut e = Estimate {
            scene: (scene.positions.len() * 12 + scene.triangles.len() * 16) as u64,
            tracer: backend.map_or(0, |b| {
                scene.triangles.len() as u64 * tracer_bytes_per_triangle(b)
            }),
            gather_phase: samples.saturating_mul(gather_bytes_per_sample()) + pixels * 12,
            points: samples.saturating_mul(method_bytes_per_sample()),
            per_pixel: pixels * PIXEL_BYTES,
            vpls: vpls * vpl_bytes(),
            tree: if matches!(method, MethodKind::Brute | MethodKind::Path) {
                0
            } else {
                vpls * tree_bytes_per_vpl()
            },
            method: match method {
                MethodKind::SamplingRecovery => {
                    let r = &settings.recovery;
                    let rows = (r.slice_size as u64).min(samples.max(1));
                    let columns = (r.max_cut as u64).min(2 * vpls);
                    samples.saturating_mul(sliced_bytes_per_sample())
                        + threads as u64 * rows * columns * RECOVERY_BYTES_PER_ENTRY
                }
                // Lightcuts' and MDLC's per-thread heaps hold at most max_cut entries.
                MethodKind::Lightcuts | MethodKind::MdLightcuts => {
                    threads as u64 * settings.cuts.max_cut as u64 * 64
                }
                // The reduced matrix (rows × VPLs × RGB, f32) and per-VPL norms and clusters;
                // LightSlice keeps a row-major copy of its seed matrix while refining.
                MethodKind::Mrcs => {
                    let rows = (settings.mrcs.rows as u64).min(samples.max(1));
                    rows * vpls * 12 + vpls * 64
                }
                MethodKind::LightSlice => {
                    let rows = (settings.lightslice.slices as u64).min(samples.max(1));
                    samples.saturating_mul(sliced_bytes_per_sample())
                        + 2 * rows * vpls * 12
                        + vpls * 64
                }
                MethodKind::Brute => 0,
                // One wavefront per thread: path state and ray buffers, a shadow ray per light.
                MethodKind::Path => {
                    let lights = 1 + scene.point_lights.len() + scene.directional_lights.len();
                    threads as u64
                        * crate::methods::path_tracer::WAVEFRONT as u64
                        * (256 + 64 * lights as u64)
                }
            },
            total: 0,
        };
        e.total = (e.scene + e.tracer).saturating_add(e.gather_phase.max(e.method_phase()));
        e
    }

    /// The method phase's total.
    pub fn method_phase(&self) -> u64 {
        self.points + self.per_pixel + self.vpls + self.tree + self.method
    }

    /// An error when the estimate exceeds `limit`, itemised.
    pub fn check(&self, limit: u64) -> Result<()> {
        if self.total <= limit {
            return Ok(());
        }
        let list = |items: &[(&str, u64)]| {
            items
                .iter()
                .filter(|(_, b)| *b > 0)
                .map(|(n, b)| format!("{n} {}", format_size(*b)))
                .collect::<Vec<_>>()
                .join(", ")
        };
        Err(Error::Param(format!(
            "this render needs about {} ({}; then the larger of the gather phase, {} for primary \
             rays and gather points, and the method phase, {}: {}), more than the memory limit of \
             {}: lower --resolution, --spp or --vpls, or raise --max-memory",
            format_size(self.total),
            list(&[("scene", self.scene), ("tracer", self.tracer)]),
            format_size(self.gather_phase),
            format_size(self.method_phase()),
            list(&[
                ("gather points and outputs", self.points),
                ("per-pixel buffers", self.per_pixel),
                ("VPLs", self.vpls),
                ("light tree", self.tree),
                ("method buffers", self.method),
            ]),
            format_size(limit)
        )))
    }
}

/// `--resolution`'s help: what a pixel costs.
pub fn resolution_help() -> String {
    let per = gather_bytes_per_sample() + 12;
    format!(
        "Image size as WIDTHxHEIGHT [default: the scene file's camera.resolution]. Memory: \
         about {per} bytes per pixel and sample while gather points are made (1024x1024 ≈ {}, \
         8192x8192 ≈ {}); see --max-memory",
        format_size(per << 20),
        format_size(per << 26)
    )
}

/// `--spp`'s help: what a sample costs.
pub fn spp_help() -> String {
    format!(
        "Gather points per pixel, stratified; 1 samples the pixel centre. Memory: about {} \
         bytes per pixel and sample (1024x1024 at 16 spp ≈ {}); see --max-memory",
        gather_bytes_per_sample(),
        format_size(gather_bytes_per_sample() << 24)
    )
}

/// `--vpls`'s help: what a VPL costs.
pub fn vpls_help() -> String {
    let per = vpl_bytes() + tree_bytes_per_vpl();
    format!(
        "Number of VPLs [default: the scene file's vpl.count, else 10000]. Memory: about {per} \
         bytes per VPL with its light tree (1M VPLs ≈ {}); sampling-recovery adds up to \
         --slice-size × --slice-max-cut × {RECOVERY_BYTES_PER_ENTRY} bytes per thread; see \
         --max-memory",
        format_size(per * 1_000_000)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("1.5G"), Ok(3 << 29));
        assert_eq!(parse_size("2GiB"), Ok(2 << 30));
        assert_eq!(parse_size("17179869184"), Ok(16 << 30));
        assert_eq!(parse_size(" 64 kb "), Ok(64 << 10));
        for bad in ["", "G", "-1G", "nanG", "1Q", "0", "1e30T"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
        assert_eq!(format_size(3 << 29), "1.5 GiB");
        assert_eq!(format_size(812 << 20), "812 MiB");
    }

    #[test]
    fn default_limit_is_a_share_of_physical_memory() {
        let physical = physical().expect("Linux reports MemTotal");
        let limit = default_limit();
        assert!(
            limit < physical && limit > physical / 2,
            "{limit} of {physical}"
        );
    }
}
