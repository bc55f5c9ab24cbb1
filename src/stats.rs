//! Render statistics: phase timings, rays per category, memory, per-pixel ray summaries.

use serde::Serialize;

/// Mean and quantiles of a per-pixel quantity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Mean.
    pub mean: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

impl Summary {
    /// Summarise `values` (an empty slice gives zeros).
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        Self {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            p50: q(0.5),
            p95: q(0.95),
            max: v[v.len() - 1],
        }
    }
}

/// A named step of a method and its wall-clock time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Phase {
    /// Name.
    pub name: &'static str,
    /// Seconds.
    pub seconds: f64,
}

impl Phase {
    /// The step `name`, which took `seconds`.
    pub fn new(name: &'static str, seconds: f64) -> Self {
        Self { name, seconds }
    }
}

/// Wall-clock seconds of the pipeline's stages, in order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Stages {
    /// Reading the scene files.
    pub load: f64,
    /// Building the tracer.
    pub accel_build: f64,
    /// Primary rays and gather points.
    pub gather_points: f64,
    /// Light paths and VPLs.
    pub vpls: f64,
    /// The light tree, for the methods that use one.
    pub light_tree: f64,
    /// The method itself (its own steps are [`RenderStats::method_phases`]).
    pub method: f64,
}

impl Stages {
    /// All of them.
    pub fn total(&self) -> f64 {
        self.load
            + self.accel_build
            + self.gather_points
            + self.vpls
            + self.light_tree
            + self.method
    }

    /// What the method costs on top of the gather points and VPLs that every method shares:
    /// its light tree and itself.
    pub fn method_and_tree(&self) -> f64 {
        self.light_tree + self.method
    }
}

/// Run `f`, adding its wall-clock seconds to `seconds`.
pub fn timed<T>(seconds: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = std::time::Instant::now();
    let out = f();
    *seconds += t.elapsed().as_secs_f64();
    out
}

/// Rays traced, per category.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RayCounts {
    /// Camera rays (the emitted light's own samples included).
    pub primary: u64,
    /// Rays between light-path vertices (VPL generation).
    pub vpl_path: u64,
    /// Shadow rays of the gather.
    pub shadow: u64,
    /// Of `shadow`, the rays that built reduced matrices (LightSlice's seed rows, MRCS's rows);
    /// 0 for the other methods.
    pub matrix: u64,
}

/// Rays per second, per category (rays of the category / seconds of its phase).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RayRates {
    /// Camera rays per second.
    pub primary: f64,
    /// Light-path rays per second.
    pub vpl_path: f64,
    /// Shadow rays per second of the gather phase (which also shades).
    pub shadow: f64,
}

/// Everything the stats JSON holds.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RenderStats {
    /// Scene file.
    pub scene: String,
    /// Method name.
    pub method: String,
    /// Back end name.
    pub backend: String,
    /// Worker threads.
    pub threads: usize,
    /// Seed.
    pub seed: u64,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Camera samples per pixel of the emitted light seen directly (the scene's
    /// `camera.emission_spp`; at most `spp` means the gather points' own).
    pub emission_spp: u32,
    /// Gather points (primary rays that hit something).
    pub gather_points: usize,
    /// Scene triangles.
    pub triangles: usize,
    /// VPLs.
    pub vpls: usize,
    /// VPLs on lights.
    pub emitter_vpls: usize,
    /// VPLs at bounces.
    pub indirect_vpls: usize,
    /// Light paths traced.
    pub vpl_paths: usize,
    /// Seconds of each stage of the pipeline.
    pub stages: Stages,
    /// The method's own steps, in order (their seconds add up to `stages.method`, less the
    /// method's bookkeeping).
    pub method_phases: Vec<Phase>,
    /// Total wall-clock seconds (of every stage).
    pub total_seconds: f64,
    /// Rays per category.
    pub rays: RayCounts,
    /// Rays per second per category.
    pub rays_per_second: RayRates,
    /// Shadow rays per pixel.
    pub shadow_rays_per_pixel: Summary,
    /// Cut size per pixel (gather × light pairs), for cut methods.
    pub cut_size_per_pixel: Option<Summary>,
    /// Peak resident memory (VmHWM), when the system reports it.
    pub peak_memory_bytes: Option<u64>,
    /// Pixels that were not finite and were written as black.
    pub nonfinite_pixels: usize,
    /// Warnings raised on the way.
    pub warnings: Vec<String>,
    /// What the method reports about its own work (over every tile rendered).
    pub diagnostics: crate::methods::Diagnostics,
    /// Side of the grid tiles in pixels.
    pub tile_size: u32,
    /// The grid tiles rendered, each as its own problem, in order.
    pub tiles: Vec<TileStats>,
}

/// What one grid tile cost and reported.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TileStats {
    /// Its index in the grid (row by row).
    pub index: usize,
    /// Its pixels.
    pub rect: crate::tiles::Rect,
    /// The seed of its method's streams.
    pub seed: u64,
    /// Its gather points.
    pub gather_points: usize,
    /// Seconds of its primary rays and gather points.
    pub gather_seconds: f64,
    /// Seconds of its method.
    pub method_seconds: f64,
    /// Its rays (no light-path rays: the VPLs are the frame's).
    pub rays: RayCounts,
    /// The method's steps on this tile.
    pub method_phases: Vec<Phase>,
    /// What the method reports about this tile.
    pub diagnostics: crate::methods::Diagnostics,
}

/// Peak resident set size of this process in bytes (Linux `VmHWM`), if available.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_quantiles() {
        let v: Vec<f64> = (1..=101).map(f64::from).collect();
        let s = Summary::of(&v);
        assert_eq!(s.mean, 51.0);
        assert_eq!(s.p50, 51.0);
        assert_eq!(s.p95, 96.0);
        assert_eq!(s.max, 101.0);
        assert_eq!(Summary::of(&[]), Summary::default());
    }

    #[test]
    fn peak_memory_is_reported_on_linux() {
        let m = peak_memory_bytes().unwrap();
        assert!(m > 1 << 20, "{m}");
    }
}
