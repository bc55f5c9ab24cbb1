//! `run(config)`: load → accel → gather → VPLs (for methods that use them) → method → film →
//! output.

use crate::accel::{self, Backend, Tracer};
use crate::config::{RenderConfig, RenderSettings, thread_pool};
use crate::error::Result;
use crate::film::Image;
use crate::gather;
use crate::light_tree::LightTree;
use crate::memory::Estimate;
use crate::methods::{Context, Diagnostics, Method, MethodKind, MethodOutput};
use crate::output;
use crate::progress::Progress;
use crate::scene::{self, Scene};
use crate::shading::Shading;
use crate::stats::{
    self, Phase, RayCounts, RayRates, RenderStats, Stages, Summary, TileStats, timed,
};
use crate::tiles::{self, Grid};
use crate::vpl;

/// Most gather points (pixels × samples per pixel) in one render.
pub const MAX_SAMPLES: u64 = 1 << 26;

/// A finished render.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The image (non-finite pixels already replaced and counted in the stats).
    pub image: Image,
    /// Statistics.
    pub stats: RenderStats,
    /// Shadow rays per pixel.
    pub shadow_rays_per_pixel: Vec<u64>,
    /// Cut size per pixel (gather × light pairs), for cut methods.
    pub cut_size_per_pixel: Option<Vec<u64>>,
    /// For methods that group gather points (slices): each pixel's group (of its first gather
    /// point; `u32::MAX` for none) and the groups flagged as failed.
    pub groups: Option<(Vec<u32>, Vec<u32>)>,
}

/// Render `scene` with `tracer`: the VPLs and the light tree, then every grid tile of the
/// frame ([`crate::tiles`]) as its own problem: its gather points, the method, the film.
pub fn render_scene(
    scene: &Scene,
    tracer: &dyn Tracer,
    settings: &RenderSettings,
) -> Result<Rendered> {
    let grid = Grid::of(scene, settings);
    render_tiles(scene, tracer, settings, &grid.all())
}

/// Render the grid tiles `tiles` of `scene`'s frame (the rest of the image stays black): what
/// [`render_scene`] does for every tile, and `render --tile I/N` for a share of them. A tile's
/// pixels are the same whichever other tiles are rendered with it.
pub fn render_tiles(
    scene: &Scene,
    tracer: &dyn Tracer,
    settings: &RenderSettings,
    tiles: &[usize],
) -> Result<Rendered> {
    check_before_work(scene, Some(tracer.backend()), settings)?;
    // d_min (probed with a few camera rays) decides whether the scene's numbers can give a
    // finite image: check that before the work.
    let shading = Shading::new(scene, tracer);
    scene.check_radiance(shading.clamp_distance())?;
    let progress = Progress::new(settings.progress);
    let method = settings.method.instance(settings);
    let grid = Grid::of(scene, settings);
    let mut stages = Stages::default();

    let vpls = timed(&mut stages.vpls, || match method.needs_vpls() {
        true => generate_vpls(scene, tracer, &progress),
        false => vpl::VplSet::default(),
    });
    let tree = timed(&mut stages.light_tree, || {
        let c = vpl::extent(&vpls.vpls);
        method
            .needs_tree()
            .then(|| LightTree::build(&vpls.vpls, settings.cuts.tree, c, scene.seed))
    });
    let mut film = Film::new(scene.camera.width, scene.camera.height);
    let mut frame = Frame::default();
    for &index in tiles {
        let rect = grid.rect(index);
        let mut tile = TileStats {
            index,
            rect,
            seed: tiles::tile_seed(scene.seed, index),
            ..TileStats::default()
        };
        // Each tile on its own: its gather points, its share of the frame's budgets, its seed.
        let gather = timed(&mut tile.gather_seconds, || {
            gather::generate_in(scene, tracer, settings.spp, scene.seed, rect)
        });
        let tile_settings = tiles::settings_for(settings, &grid, rect);
        let ctx = Context {
            scene,
            tracer,
            gather: &gather,
            vpls: &vpls.vpls,
            tree: tree.as_ref(),
            shading,
            seed: tile.seed,
            progress: &progress,
        };
        let tile_method = tile_settings.method.instance(&tile_settings);
        let out = timed(&mut tile.method_seconds, || tile_method.render(&ctx))?;
        stages.gather_points += tile.gather_seconds;
        stages.method += tile.method_seconds;
        film.add(rect, &gather, &out);
        tile.gather_points = gather.points.len();
        tile.rays = RayCounts {
            primary: gather.primary_rays,
            vpl_path: 0,
            shadow: out.shadow_rays.iter().map(|&r| r as u64).sum(),
            matrix: out.matrix_rays,
        };
        tile.method_phases = out.phases;
        tile.diagnostics = out.diagnostics;
        frame.add(&tile);
        frame.tiles.push(tile);
    }
    film.finish();
    let warnings = warnings(
        scene,
        settings,
        &frame,
        &vpls,
        &shading,
        method.as_ref(),
        &film,
    );
    let stats = RenderStats::of(
        scene, tracer, settings, frame, &vpls, stages, &film, warnings,
    );
    Ok(Rendered {
        image: film.image,
        stats,
        shadow_rays_per_pixel: film.shadow_rays,
        cut_size_per_pixel: film.cut_size,
        groups: film.groups,
    })
}

/// The VPLs, with a progress bar.
fn generate_vpls(scene: &Scene, tracer: &dyn Tracer, progress: &Progress) -> vpl::VplSet {
    let bar = progress.bar(scene.vpl.count as u64, "VPLs");
    let vpls = vpl::generate_with_progress(scene, tracer, &scene.vpl, scene.seed, &|n| {
        bar.set_position(n as u64)
    });
    bar.finish_and_clear();
    vpls
}

/// The tiles' figures added up.
#[derive(Default)]
struct Frame {
    /// Gather points of every tile.
    gather_points: usize,
    /// Rays of every tile.
    rays: RayCounts,
    /// The method's steps, summed by name in the order first seen.
    phases: Vec<Phase>,
    /// Every tile.
    tiles: Vec<TileStats>,
}

impl Frame {
    fn add(&mut self, tile: &TileStats) {
        self.gather_points += tile.gather_points;
        self.rays.primary += tile.rays.primary;
        self.rays.shadow += tile.rays.shadow;
        self.rays.matrix += tile.rays.matrix;
        for p in &tile.method_phases {
            match self.phases.iter_mut().find(|q| q.name == p.name) {
                Some(q) => q.seconds += p.seconds,
                None => self.phases.push(p.clone()),
            }
        }
    }
}

/// What a method's per-gather-point output becomes per pixel.
struct Film {
    /// The image, non-finite pixels written black.
    image: Image,
    /// Non-finite pixels, and the first of them.
    nonfinite: (usize, Option<(u32, u32)>),
    /// Shadow rays per pixel.
    shadow_rays: Vec<u64>,
    /// Cut size per pixel, for cut methods.
    cut_size: Option<Vec<u64>>,
    /// Each pixel's slice (of its first gather point) and the flagged slices, numbered on
    /// from tile to tile.
    groups: Option<(Vec<u32>, Vec<u32>)>,
    /// The next tile's first slice number.
    next_group: u32,
}

impl Film {
    fn new(w: u32, h: u32) -> Self {
        Self {
            image: Image::new(w, h),
            nonfinite: (0, None),
            shadow_rays: vec![0; w as usize * h as usize],
            cut_size: None,
            groups: None,
            next_group: 0,
        }
    }

    /// Develop tile `rect`: its pixels' emitted light plus the weighted radiance of their
    /// gather points, summed in order.
    fn add(&mut self, rect: tiles::Rect, gather: &gather::GatherPoints, out: &MethodOutput) {
        let n = self.shadow_rays.len();
        for p in rect.pixels(self.image.width) {
            self.image.pixels[p as usize] = gather.emitted[p as usize];
        }
        for (gp, l) in gather.points.iter().zip(&out.radiance) {
            self.image.pixels[gp.pixel as usize] += *l * gp.weight;
        }
        for (gp, &c) in gather.points.iter().zip(&out.shadow_rays) {
            self.shadow_rays[gp.pixel as usize] += c as u64;
        }
        if !out.cut_size.is_empty() {
            let cut = self.cut_size.get_or_insert_with(|| vec![0; n]);
            for (gp, &c) in gather.points.iter().zip(&out.cut_size) {
                cut[gp.pixel as usize] += c as u64;
            }
        }
        if !out.point_labels.is_empty() {
            let base = self.next_group;
            let (per_pixel, flagged) = self
                .groups
                .get_or_insert_with(|| (vec![u32::MAX; n], Vec::new()));
            for (gp, &label) in gather.points.iter().zip(&out.point_labels).rev() {
                per_pixel[gp.pixel as usize] = base + label;
            }
            flagged.extend(out.flagged_labels.iter().map(|l| base + l));
            let top = out.point_labels.iter().max().map_or(0, |m| m + 1);
            self.next_group = base + top;
        }
    }

    /// Write non-finite pixels black, counting them.
    fn finish(&mut self) {
        self.nonfinite = self.image.sanitize();
    }
}

/// Everything worth telling the user about a render, the scene's own warnings first.
fn warnings(
    scene: &Scene,
    settings: &RenderSettings,
    frame: &Frame,
    vpls: &vpl::VplSet,
    shading: &Shading,
    method: &dyn Method,
    film: &Film,
) -> Vec<String> {
    let mut warnings = scene.warnings.clone();
    if settings.method == MethodKind::MdLightcuts && settings.spp == 1 {
        warnings.push(
            "md-lightcuts at 1 spp: each pixel's gather tree is a single point, so the method \
             is Lightcuts with extra work; use --spp 4 or more (or --method lightcuts)"
                .into(),
        );
    }
    if frame.gather_points == 0 {
        warnings.push("no primary ray hit the scene: the image is black (check the camera)".into());
    }
    warnings.extend(vpls.warnings.iter().cloned());
    if method.needs_vpls() {
        // d_min clamps VPL contributions only.
        warnings.extend(shading.warning());
    }
    if let (n, Some((x, y))) = film.nonfinite {
        warnings.push(format!(
            "{n} pixel(s) were not finite and are written black (first at x = {x}, y = {y})"
        ));
    }
    if frame.gather_points > 0 && film.image.pixels.iter().all(|p| *p == glam::Vec3::ZERO) {
        warnings.push(scene.black_image_warning());
    }
    warnings
}

impl RenderStats {
    /// The stats of a render of `scene` on `tracer` with `settings`.
    #[allow(clippy::too_many_arguments)]
    fn of(
        scene: &Scene,
        tracer: &dyn Tracer,
        settings: &RenderSettings,
        frame: Frame,
        vpls: &vpl::VplSet,
        stages: Stages,
        film: &Film,
        warnings: Vec<String>,
    ) -> Self {
        let shadow: u64 = film.shadow_rays.iter().sum();
        let rate = |n: u64, s: f64| if s > 0.0 { n as f64 / s } else { 0.0 };
        let summary = |v: &[u64]| Summary::of(&v.iter().map(|&c| c as f64).collect::<Vec<_>>());
        RenderStats {
            scene: scene.source.display().to_string(),
            method: settings.method.name().into(),
            backend: tracer.backend().name().into(),
            threads: rayon::current_num_threads(),
            seed: scene.seed,
            width: scene.camera.width,
            height: scene.camera.height,
            spp: settings.spp,
            emission_spp: scene.camera.emission_spp,
            gather_points: frame.gather_points,
            triangles: scene.triangles.len(),
            vpls: vpls.vpls.len(),
            emitter_vpls: vpls.emitter_count,
            indirect_vpls: vpls.indirect_count,
            vpl_paths: vpls.paths,
            total_seconds: stages.total(),
            rays_per_second: RayRates {
                primary: rate(frame.rays.primary, stages.gather_points),
                vpl_path: rate(vpls.rays, stages.vpls),
                shadow: rate(shadow, stages.method),
            },
            stages,
            method_phases: frame.phases,
            rays: RayCounts {
                primary: frame.rays.primary,
                vpl_path: vpls.rays,
                shadow,
                matrix: frame.rays.matrix,
            },
            shadow_rays_per_pixel: summary(&film.shadow_rays),
            cut_size_per_pixel: film.cut_size.as_deref().map(summary),
            peak_memory_bytes: stats::peak_memory_bytes(),
            nonfinite_pixels: film.nonfinite.0,
            warnings,
            diagnostics: Diagnostics::merge(
                frame
                    .tiles
                    .iter()
                    .map(|t| (t.diagnostics.clone(), t.gather_points))
                    .collect(),
            ),
            tile_size: settings.tile_size,
            tiles: frame.tiles,
        }
    }
}

/// The checks of a render that need neither work nor a tracer: the settings, the number of
/// gather points and the memory estimate (with the tracer of `backend`, when given).
/// [`render_scene`] also checks the scene's dynamic range ([`Scene::check_radiance`]), which
/// needs the clamping distance, and so the tracer.
pub fn check_before_work(
    scene: &Scene,
    backend: Option<Backend>,
    settings: &RenderSettings,
) -> Result<()> {
    settings.check()?;
    let samples = scene.camera.width as u64 * scene.camera.height as u64 * settings.spp as u64;
    if samples > MAX_SAMPLES {
        return Err(crate::error::Error::Param(format!(
            "{}x{} pixels × {} spp = {samples} gather points, more than the {MAX_SAMPLES} supported",
            scene.camera.width, scene.camera.height, settings.spp
        )));
    }
    Estimate::of(scene, settings, backend, rayon::current_num_threads()).check(settings.max_memory)
}

/// Load the scene, render it with the configured back end and threads, and write the outputs
/// (with `config.tile`, only that share of the tiles, written as a part for
/// [`tiles::merge`]). Every setting and output path is checked first, and the memory estimate
/// and the share before the tracer is built.
pub fn run(config: &RenderConfig) -> Result<Rendered> {
    config.check()?;
    let pool = thread_pool(config.threads)?;
    pool.install(|| {
        let mut load = 0.0;
        let (scene, tiles) = timed(&mut load, || -> Result<(Scene, Vec<usize>)> {
            let mut scene = scene::load_limited(&config.scene, config.settings.max_memory)?;
            config.overrides.apply(&mut scene)?;
            check_before_work(&scene, Some(config.backend), &config.settings)?;
            let grid = Grid::of(&scene, &config.settings);
            let tiles = match config.tile {
                Some(share) => grid.share(share)?,
                None => grid.all(),
            };
            Ok((scene, tiles))
        })?;
        let mut build = 0.0;
        let tracer = timed(&mut build, || accel::build(config.backend, &scene))?;
        let mut rendered = render_tiles(&scene, tracer.as_ref(), &config.settings, &tiles)?;
        let stats = &mut rendered.stats;
        (stats.stages.load, stats.stages.accel_build) = (load, build);
        stats.total_seconds = stats.stages.total();
        match config.tile {
            Some(share) => write_part(config, &scene, &rendered, share, &tiles)?,
            None => write_outputs(config, &rendered)?,
        }
        Ok(rendered)
    })
}

/// Write the part of share `share` (tiles `tiles`): its EXR, then its stats JSON with the
/// [`tiles::PartInfo`] record, which names the EXR's hash. Both are written atomically and the
/// JSON last, so a task killed at any point leaves no part that `merge` would take.
fn write_part(
    config: &RenderConfig,
    scene: &Scene,
    r: &Rendered,
    share: tiles::Share,
    tiles: &[usize],
) -> Result<()> {
    let grid = Grid::of(scene, &config.settings);
    let pixels = tiles::Pixels {
        image: r.image.clone(),
        shadow_rays: r.shadow_rays_per_pixel.clone(),
        cut_size: r.cut_size_per_pixel.clone(),
    };
    tiles::write_part_exr(&config.out, &pixels, &grid, tiles)?;
    let info = tiles::PartInfo {
        scene: config.scene.display().to_string(),
        scene_sha256: tiles::scene_sha256(&config.scene)?,
        settings: tiles::pixel_settings(scene, &config.settings, config.backend),
        grid,
        share,
        tiles: tiles.iter().map(|&t| (t, grid.rect(t))).collect(),
        exr_sha256: tiles::sha256_of(&config.out)?,
    };
    let mut stats = serde_json::to_value(&r.stats).map_err(|e| crate::error::Error::Output {
        path: config.out.clone(),
        message: e.to_string(),
    })?;
    stats["part"] = serde_json::to_value(&info).map_err(|e| crate::error::Error::Output {
        path: config.out.clone(),
        message: e.to_string(),
    })?;
    let path = config
        .stats
        .as_ref()
        .ok_or_else(|| crate::error::Error::Param("a part needs its stats JSON".into()))?;
    output::write_json(path, &stats)
}

/// Write every output `config` names.
fn write_outputs(config: &RenderConfig, r: &Rendered) -> Result<()> {
    let (w, h) = (r.image.width, r.image.height);
    output::write_exr(&config.out, &r.image)?;
    if let Some(png) = &config.png {
        output::write_png(png, &r.image, config.exposure)?;
    }
    if let Some(path) = &config.heatmap {
        output::write_heatmap(path, w, h, &r.shadow_rays_per_pixel, None)?;
        if let Some(cuts) = &r.cut_size_per_pixel {
            output::write_heatmap(&output::cut_heatmap_beside(path), w, h, cuts, None)?;
        }
    }
    if let (Some(path), Some((labels, flagged))) = (&config.debug_slices, &r.groups) {
        output::write_png_rgb8(path, w, h, &output::group_colours(labels, flagged))?;
    }
    if let Some(path) = &config.stats {
        output::write_json(path, &r.stats)?;
    }
    Ok(())
}
