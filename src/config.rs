//! Render settings, with their defaults, and their checks.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::accel::Backend;
use crate::error::{Error, Result};
use crate::light_tree::Builder;
use crate::methods::MethodKind;
use crate::scene::Scene;

/// Parameters of the light-cut methods (Lightcuts, Multidimensional Lightcuts).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CutParams {
    /// Refine until every cut node's error bound is at most ε × the estimate (default 0.02,
    /// the Lightcuts paper's 2 %).
    pub epsilon: f32,
    /// Most nodes (or gather × light pairs) in a cut (default 1000).
    pub max_cut: usize,
    /// How the light tree is built (default: agglomerative).
    pub tree: Builder,
}

impl Default for CutParams {
    fn default() -> Self {
        Self {
            epsilon: 0.02,
            max_cut: 1000,
            tree: Builder::default(),
        }
    }
}

/// Parameters of matrix sampling-and-recovery (Huo et al. 2015; methods.md §2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecoveryParams {
    /// α of the cut threshold Γ = α Σ Γ_j (supplement Eq. 2); default 0.0015 (the paper's 0.01
    /// leaves 3× Lightcuts' clustering error with our Γ; 0.04 and above gives blocky shadows).
    pub alpha: f32,
    /// Most gather points per slice (default 1024).
    pub slice_size: usize,
    /// Most columns of a slice's cut (default 4096).
    pub max_cut: usize,
    /// Probe rows per slice for Γ_j (default 16).
    pub probe_rows: usize,
    /// Nodes of the cut every slice starts from, the brightest split first (default 64).
    pub initial_cut: usize,
    /// Levels below a cut node whose representatives also stand for it when Γ_j borrows
    /// F_k (default 2: up to 7 representatives).
    pub sub_depth: usize,
    /// Most list positions N(j) reaches each way (default 8).
    pub max_walk: usize,
    /// ρ₀: share of each column traced at first, and added per adaptive round (default 0.08).
    pub sample_rate: f32,
    /// Fresh rows per column and round that validate the prediction (default 32).
    pub validation_batch: usize,
    /// Share of wrongly predicted validation rows above which a column gets more samples
    /// (default 0.03: one wrong row in 32 passes, two do not).
    pub validation_threshold: f32,
    /// Most adaptive rounds (default 4).
    pub max_rounds: usize,
    /// Most traced share of a column before it is declared failed (default 0.5).
    pub max_sample_rate: f32,
    /// Columns with at most this many non-zero entries are traced whole (default 8).
    pub exact_below: usize,
    /// Largest share of Σσ² the rank keeps (default 0.99); less where validation shows the
    /// predictions' noise is more than the rest.
    pub energy: f64,
    /// Largest rank (default 32).
    pub max_rank: usize,
    /// Most separation iterations (default 30).
    pub max_iterations: u32,
    /// Separation stops when XY changes by less than this (relative) between iterations
    /// (default 1e-2).
    pub tolerance: f64,
    /// Run the separation (default true); off, predicted entries are used as they are.
    pub separation: bool,
    /// Separate only slices whose expected wrong-prediction energy (validation error × U²
    /// of the untraced entries) exceeds this share of ‖D‖² (default 0.002).
    pub min_noise: f64,
}

impl Default for RecoveryParams {
    fn default() -> Self {
        Self {
            alpha: 0.0015,
            slice_size: 1024,
            max_cut: 4096,
            probe_rows: 16,
            initial_cut: 64,
            sub_depth: 2,
            max_walk: 8,
            sample_rate: 0.08,
            validation_batch: 32,
            validation_threshold: 0.03,
            max_rounds: 4,
            max_sample_rate: 0.5,
            exact_below: 8,
            energy: 0.99,
            max_rank: 32,
            max_iterations: 30,
            tolerance: 1e-2,
            separation: true,
            min_noise: 0.002,
        }
    }
}

impl RecoveryParams {
    /// Check ranges.
    pub fn check(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Param(m));
        if !(self.alpha > 0.0 && self.alpha < 1.0) {
            return bad(format!("--alpha must be in (0, 1), got {}", self.alpha));
        }
        if self.slice_size == 0 || self.slice_size > 65_536 {
            return bad(format!(
                "--slice-size must be in 1..=65536, got {}",
                self.slice_size
            ));
        }
        if self.max_cut == 0 || self.max_cut > 65_536 {
            return bad(format!(
                "--slice-max-cut must be in 1..=65536, got {}",
                self.max_cut
            ));
        }
        if self.probe_rows == 0 {
            return bad("--probe-rows must be at least 1".into());
        }
        if !(self.sample_rate > 0.0 && self.sample_rate <= 1.0) {
            return bad(format!(
                "--sample-rate must be in (0, 1], got {}",
                self.sample_rate
            ));
        }
        if !(self.validation_threshold >= 0.0 && self.validation_threshold <= 1.0) {
            return bad(format!(
                "--validation-threshold must be in [0, 1], got {}",
                self.validation_threshold
            ));
        }
        if !(self.max_sample_rate > 0.0 && self.max_sample_rate <= 1.0) {
            return bad(format!(
                "--max-sample-rate must be in (0, 1], got {}",
                self.max_sample_rate
            ));
        }
        if !(self.energy > 0.0 && self.energy <= 1.0) {
            return bad(format!("--energy must be in (0, 1], got {}", self.energy));
        }
        if self.max_rank == 0 {
            return bad("--max-rank must be at least 1".into());
        }
        if self.tolerance.is_nan() || self.tolerance <= 0.0 {
            return bad(format!(
                "--tolerance must be positive, got {}",
                self.tolerance
            ));
        }
        Ok(())
    }
}

/// Parameters of LightSlice (Ou & Pellacini 2011; methods.md A.2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightSliceParams {
    /// Most slices of gather points, each with one seed row traced fully (`--slices`, default
    /// 300, the authors' seed count): the slices are the smallest the kd-tree makes without
    /// exceeding this many.
    pub slices: usize,
    /// Most clusters of VPLs per slice after the local refinement (`--slice-budget`, default
    /// 600, the authors' budget).
    pub slice_budget: usize,
    /// Share of the budget drawn as centres by the global clustering (default 0.3).
    pub global_share: f32,
    /// Slices whose seed rows refine a slice's clusters, the slice itself included (default 8).
    pub neighbour_slices: usize,
}

impl Default for LightSliceParams {
    fn default() -> Self {
        Self {
            slices: 300,
            slice_budget: 600,
            global_share: 0.3,
            neighbour_slices: 8,
        }
    }
}

impl LightSliceParams {
    /// Check ranges.
    pub fn check(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Param(m));
        if self.slices == 0 || self.slices > 10_000 {
            return bad(format!(
                "--slices must be in 1..=10000, got {}",
                self.slices
            ));
        }
        if self.slice_budget == 0 || self.slice_budget > 1_000_000 {
            return bad(format!(
                "--slice-budget must be in 1..=1000000, got {}",
                self.slice_budget
            ));
        }
        if !(self.global_share > 0.0 && self.global_share <= 1.0) {
            return bad(format!(
                "LightSlice's global share must be in (0, 1], got {}",
                self.global_share
            ));
        }
        if self.neighbour_slices == 0 || self.neighbour_slices > 64 {
            return bad(format!(
                "LightSlice's neighbour slices must be in 1..=64, got {}",
                self.neighbour_slices
            ));
        }
        Ok(())
    }
}

/// Parameters of Matrix Row-Column Sampling (Hašan et al. 2007; methods.md A.1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MrcsParams {
    /// Rows (gather points, stratified over the image) traced fully (`--rows`, default 300).
    pub rows: usize,
    /// Clusters of VPLs, each shaded through one representative (`--clusters`, default 600).
    pub clusters: usize,
    /// Share of the clusters drawn as centres by the sampling-based clustering, before the
    /// top-down splitting makes the rest (default 0.5, the paper's c/2).
    pub sampled_share: f32,
}

impl Default for MrcsParams {
    fn default() -> Self {
        Self {
            rows: 300,
            clusters: 600,
            sampled_share: 0.5,
        }
    }
}

impl MrcsParams {
    /// Check ranges.
    pub fn check(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Param(m));
        if self.rows == 0 || self.rows > 10_000 {
            return bad(format!("--rows must be in 1..=10000, got {}", self.rows));
        }
        if self.clusters == 0 || self.clusters > 1_000_000 {
            return bad(format!(
                "--clusters must be in 1..=1000000, got {}",
                self.clusters
            ));
        }
        if !(self.sampled_share > 0.0 && self.sampled_share <= 1.0) {
            return bad(format!(
                "MRCS's sampled share must be in (0, 1], got {}",
                self.sampled_share
            ));
        }
        Ok(())
    }
}

/// Settings of a render that do not come from the scene file.
#[derive(Clone, Debug)]
pub struct RenderSettings {
    /// The gathering method (default: brute force).
    pub method: MethodKind,
    /// Gather points per pixel (default 1, the pixel centre).
    pub spp: u32,
    /// Show progress bars.
    pub progress: bool,
    /// Parameters of the cut methods.
    pub cuts: CutParams,
    /// Parameters of matrix sampling-and-recovery.
    pub recovery: RecoveryParams,
    /// Most bytes the render may need by [`crate::memory::Estimate`] (default:
    /// [`crate::memory::default_limit`], 75 % of physical memory).
    pub max_memory: u64,
    /// Parameters of LightSlice.
    pub lightslice: LightSliceParams,
    /// Parameters of Matrix Row-Column Sampling.
    pub mrcs: MrcsParams,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            method: MethodKind::Brute,
            spp: 1,
            progress: false,
            cuts: CutParams::default(),
            recovery: RecoveryParams::default(),
            max_memory: crate::memory::default_limit(),
            lightslice: LightSliceParams::default(),
            mrcs: MrcsParams::default(),
        }
    }
}

impl RenderSettings {
    /// Check ranges.
    pub fn check(&self) -> Result<()> {
        if self.spp == 0 || self.spp > 1024 {
            return Err(Error::Param(format!(
                "--spp must be in 1..=1024, got {}",
                self.spp
            )));
        }
        let c = &self.cuts;
        if !(c.epsilon > 0.0 && c.epsilon <= 1.0) {
            return Err(Error::Param(format!(
                "--epsilon must be in (0, 1], got {}",
                c.epsilon
            )));
        }
        self.recovery.check()?;
        self.lightslice.check()?;
        self.mrcs.check()?;
        if c.max_cut == 0 || c.max_cut > 1_000_000 {
            return Err(Error::Param(format!(
                "--max-cut must be in 1..=1000000, got {}",
                c.max_cut
            )));
        }
        Ok(())
    }
}

/// Changes to the scene file's settings, from the command line.
#[derive(Clone, Debug, Default)]
pub struct SceneOverrides {
    /// Replace the seed.
    pub seed: Option<u64>,
    /// Replace the resolution (width, height).
    pub resolution: Option<(u32, u32)>,
    /// Replace the VPL count.
    pub vpls: Option<usize>,
    /// Replace the light paths' maximum depth.
    pub max_depth: Option<u32>,
}

impl SceneOverrides {
    /// Apply to `scene`, checking each value.
    pub fn apply(&self, scene: &mut Scene) -> Result<()> {
        if let Some(seed) = self.seed {
            scene.seed = seed;
        }
        if let Some((w, h)) = self.resolution {
            if w == 0 || h == 0 || w > 16384 || h > 16384 {
                return Err(Error::Param(format!(
                    "--resolution must be between 1x1 and 16384x16384, got {w}x{h}"
                )));
            }
            scene.camera.width = w;
            scene.camera.height = h;
        }
        if let Some(n) = self.vpls {
            if n == 0 || n > 50_000_000 {
                return Err(Error::Param(format!(
                    "--vpls must be in 1..=50000000, got {n}"
                )));
            }
            scene.vpl.count = n;
        }
        if let Some(d) = self.max_depth {
            if d == 0 || d > crate::scene::MAX_DEPTH {
                return Err(Error::Param(format!(
                    "--max-depth must be in 1..=64, got {d}"
                )));
            }
            scene.vpl.max_depth = d;
        }
        Ok(())
    }
}

/// Everything `manylights render` needs.
#[derive(Clone, Debug)]
pub struct RenderConfig {
    /// The scene file.
    pub scene: PathBuf,
    /// Back end.
    pub backend: Backend,
    /// Worker threads; `None` = one per core.
    pub threads: Option<usize>,
    /// Method and sampling.
    pub settings: RenderSettings,
    /// Changes to the scene's settings.
    pub overrides: SceneOverrides,
    /// The linear EXR to write.
    pub out: PathBuf,
    /// The tonemapped PNG to write, if any.
    pub png: Option<PathBuf>,
    /// The stats JSON to write, if any.
    pub stats: Option<PathBuf>,
    /// The shadow-rays-per-pixel heatmap PNG to write, if any.
    pub heatmap: Option<PathBuf>,
    /// PNG exposure in stops.
    pub exposure: f32,
    /// The slice debug PNG to write, if any (sampling-recovery).
    pub debug_slices: Option<PathBuf>,
}

/// The largest exposure magnitude, in stops: f32's exponent range (2⁻¹²⁶ … 2¹²⁸), beyond
/// which every pixel is either black or saturated.
pub const MAX_EXPOSURE: f32 = 128.0;

impl RenderConfig {
    /// The cut-size heatmap beside the shadow-ray heatmap `heatmap`: `<stem>-cut.png`.
    pub fn cut_heatmap(heatmap: &Path) -> PathBuf {
        let stem = heatmap.file_stem().unwrap_or_default().to_string_lossy();
        heatmap.with_file_name(format!("{stem}-cut.png"))
    }

    /// Every file the render may write, each with the flag that names it. The cut-size
    /// heatmap is listed whatever the method, so that no other output may take its name.
    pub fn outputs(&self) -> Vec<(&'static str, &Path)> {
        let mut out = vec![("--out", self.out.as_path())];
        if let Some(p) = &self.png {
            out.push(("--png", p));
        }
        if let Some(p) = &self.stats {
            out.push(("--stats", p));
        }
        if let Some(p) = &self.heatmap {
            out.push(("--heatmap", p));
        }
        if let Some(p) = &self.debug_slices {
            out.push(("--debug-slices", p));
        }
        out
    }

    /// Check the settings and every output path, before any work.
    pub fn check(&self) -> Result<()> {
        self.settings.check()?;
        check_threads(self.threads)?;
        if !(self.exposure.is_finite() && self.exposure.abs() <= MAX_EXPOSURE) {
            return Err(Error::Param(format!(
                "--exposure must be a finite number of stops in [-{MAX_EXPOSURE}, {MAX_EXPOSURE}], got {}",
                self.exposure
            )));
        }
        if self.debug_slices.is_some() && !self.settings.method.has_slices() {
            return Err(Error::Param(format!(
                "--debug-slices shows the slices of sampling-recovery or lightslice, but the \
                 method is {}: choose one of those or drop --debug-slices",
                self.settings.method
            )));
        }
        let cut = self.heatmap.as_deref().map(Self::cut_heatmap);
        let mut outputs = self.outputs();
        if let Some(c) = &cut {
            outputs.push(("the cut-size heatmap (beside --heatmap)", c));
        }
        crate::output::prepare(&outputs)
    }
}

/// Check a thread count.
pub fn check_threads(threads: Option<usize>) -> Result<()> {
    match threads {
        Some(0) => Err(Error::Param("--threads must be at least 1".into())),
        Some(n) if n > 1024 => Err(Error::Param(format!("--threads {n} is more than 1024"))),
        _ => Ok(()),
    }
}

/// A rayon pool with `threads` workers (all cores when `None`).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    check_threads(threads)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| Error::Param(format!("cannot start {threads:?} threads: {e}")))
}
