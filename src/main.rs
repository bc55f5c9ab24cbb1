//! The `manylights` command line.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::{Args, Parser, Subcommand};

use manylights::accel::{self, Backend};
use manylights::config::{
    self, CutParams, LightSliceParams, MrcsParams, RecoveryParams, RenderConfig, RenderSettings,
    SceneOverrides, within,
};
use manylights::methods::MethodKind;
use manylights::verify::crosscheck;
use manylights::{memory, output, render, scene};

/// Write to stdout without panicking where it is closed early (`manylights compare … | head`):
/// the rest of the output is dropped and the command goes on with its work (an error map still
/// gets written); any other failure to write is told on stderr. [`say!`] is its `println!`.
fn emit(args: std::fmt::Arguments) {
    use std::io::Write as _;
    if let Err(e) = std::io::stdout().lock().write_fmt(args)
        && e.kind() != std::io::ErrorKind::BrokenPipe
    {
        eprintln!("warning: cannot write to stdout: {e}");
    }
}

/// `println!` through [`emit`].
macro_rules! say {
    ($($t:tt)*) => {
        emit(format_args!("{}\n", format_args!($($t)*)))
    };
}

/// Many-lights rendering with virtual point lights.
#[derive(Parser)]
#[command(name = "manylights", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene with one method and write EXR, PNG and stats JSON.
    Render(Box<RenderArgs>),
    /// Trace the rays of a brute-force render on Embree and on the obvhs BVH and compare them.
    Crosscheck(CrosscheckArgs),
    /// Compare an image with a reference (say, a brute-force render of the same scene).
    Compare(CompareArgs),
    /// Measure speed; prints a table and writes JSON.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Run a suite of scenes × methods × quality ladders against cached brute-force (and
    /// path-traced) references; write CSV, JSON, charts, the equal-quality and stability
    /// tables, a side-by-side figure and index.html.
    Evaluate(EvaluateArgs),
    /// Merge the parts written by `render --tile I/N` into the frame: check that they come
    /// from the same scene file and settings and cover every tile once, then write the EXR,
    /// PNG, heatmaps and one stats JSON (times and rays summed, per-tile figures kept). The
    /// pixels are those of a single-process render, bit for bit.
    Merge(MergeArgs),
}

/// The files `render` and `merge` write beside the EXR (a `render --tile` part writes only
/// the stats), and the PNG's exposure.
#[derive(Args)]
struct ImageOutputs {
    /// Tonemapped sRGB PNG to write [default: the EXR's path with .png].
    #[arg(long)]
    png: Option<PathBuf>,
    /// Do not write the PNG.
    #[arg(long, conflicts_with = "png")]
    no_png: bool,
    /// Stats JSON to write [default: the EXR's path with .json].
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Heatmap PNG of shadow rays per pixel (cut methods add <name>-cut.png, the cut size per
    /// pixel) [default: the EXR's path with -rays.png].
    #[arg(long)]
    heatmap: Option<PathBuf>,
    /// Do not write heatmaps.
    #[arg(long, conflicts_with = "heatmap")]
    no_heatmap: bool,
    /// PNG exposure in stops, finite and within ±128 (the EXR is always linear and unscaled).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    exposure: f32,
}

impl ImageOutputs {
    /// The PNG, stats and heatmap to write beside the EXR `out`: those given, else the default
    /// names beside it, except that a part (`part`: `render --tile`) gets no default PNG or
    /// heatmap.
    fn paths(&self, out: &Path, part: bool) -> (Option<PathBuf>, PathBuf, Option<PathBuf>) {
        let pick =
            |off: bool, given: &Option<PathBuf>, beside: fn(&Path) -> PathBuf| match (off, given) {
                (true, _) => None,
                (false, Some(p)) => Some(p.clone()),
                (false, None) => (!part).then(|| beside(out)),
            };
        (
            pick(self.no_png, &self.png, output::png_beside),
            self.stats
                .clone()
                .unwrap_or_else(|| output::stats_beside(out)),
            pick(self.no_heatmap, &self.heatmap, output::heatmap_beside),
        )
    }
}

#[derive(Args)]
struct MergeArgs {
    /// The parts' EXRs (each with its stats JSON beside it, same name with .json).
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// Linear EXR of the frame to write.
    #[arg(long, short)]
    out: PathBuf,
    /// The PNG, stats and heatmap files, and the PNG's exposure.
    #[command(flatten)]
    images: ImageOutputs,
}

#[derive(Args)]
struct EvaluateArgs {
    /// The suite file (TOML; its format is documented in src/evaluate/mod.rs), such as
    /// suites/default.toml, suites/quick.toml or suites/stress.toml.
    suite: PathBuf,
    /// Output folder [default: out/evaluate/<suite>, or out/evaluate/<suite>-quick with
    /// --quick]. Runs already in its runs.csv (same scene, method, rung and references' keys)
    /// are not run again.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder of the cached reference images [default: <out>/cache]. Share one between
    /// output folders to render each reference once.
    #[arg(long)]
    cache: Option<PathBuf>,
    /// Run a reduced suite: each ladder cut to its first, last and default rungs, every
    /// scene's resolution ÷ 4 per side (at least 16), VPLs ÷ 4 (at least 256), truth spp ÷ 4
    /// (at least 16).
    #[arg(long)]
    quick: bool,
    /// Run only these of the suite's scenes (names as in its tables, comma-separated), such
    /// as the one scene a change affects. The output folder [default:
    /// out/evaluate/<suite>-<scene>-…] then holds only their runs and report.
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<String>,
    /// Run only these of the suite's methods (names as in its tables, comma-separated), such
    /// as the main method and the baseline a comparison needs; the references are rendered
    /// all the same. The output folder [default: out/evaluate/<suite>[-<scene>…]-<method>…]
    /// then holds only their runs and report.
    #[arg(long, value_delimiter = ',')]
    methods: Vec<String>,
    /// Ray tracing back end of every render.
    #[arg(long, default_value_t = Backend::default_available())]
    backend: Backend,
    /// Worker threads [default: one per core].
    #[arg(long)]
    threads: Option<usize>,
    #[arg(long, value_parser = memory::parse_size, help = max_memory_help())]
    max_memory: Option<u64>,
    /// Timed renders per run, 1 to 100 [default: the suite file's `repeats`, else 1]. A run's
    /// times are those of its median render; a scene's runs are rendered in turn, all once,
    /// then again in reverse order, and so on, so that a drift of the host's speed reaches
    /// every method alike; every repeat must give the first render's image and rays per pixel
    /// (else the run fails: not deterministic). Runs of a resumed evaluation with fewer
    /// repeats are run again.
    #[arg(long)]
    repeats: Option<usize>,
    /// Hide the progress bar and the line per run.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Args)]
struct CompareArgs {
    /// The image (EXR).
    image: PathBuf,
    /// The reference (EXR) of the same size.
    reference: PathBuf,
    /// Relative luminance error a pixel may have to count as within tolerance.
    #[arg(long, default_value_t = 0.04)]
    tolerance: f64,
    /// Also write a PNG of each pixel's relative error (black 0 → red at 2 × tolerance).
    #[arg(long)]
    error_map: Option<PathBuf>,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Tracer throughput (primary, bounce and shadow rays of a render) per back end and thread
    /// count, and Embree through our layer against bare Embree calls.
    Tracers(BenchTracersArgs),
    /// Time, shadow rays per pixel and error against brute force of several methods on one
    /// scene, with the same VPLs and gather points.
    Methods(Box<BenchMethodsArgs>),
}

#[derive(Args)]
struct BenchMethodsArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Methods to compare, comma-separated (brute force is the reference when included).
    #[arg(long, value_delimiter = ',', default_values_t = MethodKind::ALL)]
    methods: Vec<MethodKind>,
    /// Ray tracing back end.
    #[arg(long, default_value_t = Backend::default_available())]
    backend: Backend,
    /// The methods' parameters; the comparison's tolerance is 2 × --epsilon.
    #[command(flatten)]
    params: MethodArgs,
    /// Where to write the JSON.
    #[arg(long, default_value = "out/bench-methods.json")]
    json: PathBuf,
}

/// Parameters of the methods that have any: each struct declares its own flags, defaults and
/// ranges (src/config.rs).
#[derive(Args)]
struct MethodArgs {
    #[command(flatten)]
    cuts: CutParams,
    #[command(flatten)]
    recovery: RecoveryParams,
    #[command(flatten)]
    lightslice: LightSliceParams,
    #[command(flatten)]
    mrcs: MrcsParams,
    /// Side in pixels of the frame's grid tiles, each rendered as its own problem (its own
    /// slices, rows and random streams), so that any share of them (--tile) renders the same
    /// pixels; a frame no larger than one tile renders as a whole.
    #[arg(long, default_value_t = manylights::tiles::DEFAULT_TILE_SIZE,
          value_parser = within::<u32>(manylights::tiles::TILE_SIZES))]
    tile_size: u32,
}

impl MethodArgs {
    /// The render settings of `method` with these parameters and `scene`'s sampling, checked
    /// before anything is loaded.
    fn settings(&self, method: MethodKind, scene: &SceneArgs) -> Result<RenderSettings> {
        let settings = RenderSettings {
            method,
            spp: scene.spp,
            progress: !scene.quiet,
            cuts: self.cuts,
            recovery: self.recovery,
            lightslice: self.lightslice,
            mrcs: self.mrcs,
            max_memory: scene.max_memory(),
            tile_size: self.tile_size,
        };
        settings.check()?;
        Ok(settings)
    }
}

#[derive(Args)]
struct BenchTracersArgs {
    /// The scene file (TOML).
    scene: PathBuf,
    /// Thread counts to measure, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2", value_parser = within::<usize>(config::THREADS))]
    threads: Vec<usize>,
    /// Runs per configuration; the best counts.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Shadow rays per gather point (to random VPLs it sees unshadowed).
    #[arg(long, default_value_t = 16)]
    shadow_per_point: usize,
    #[command(flatten)]
    overrides: SceneOverrides,
    /// Back ends to measure, comma-separated [default: every one this build has].
    #[arg(long, value_delimiter = ',')]
    backends: Vec<Backend>,
    /// Where to write the JSON.
    #[arg(long, default_value = "out/bench-tracers.json")]
    json: PathBuf,
}

/// Settings every subcommand that renders shares.
#[derive(Args)]
struct SceneArgs {
    /// The scene file (TOML).
    scene: PathBuf,
    /// Worker threads [default: one per core].
    #[arg(long, value_parser = within::<usize>(config::THREADS))]
    threads: Option<usize>,
    // Help texts that state a memory cost come from the memory model.
    #[arg(long, default_value_t = 1, value_parser = within::<u32>(config::SPPS), help = memory::spp_help())]
    spp: u32,
    #[command(flatten)]
    overrides: SceneOverrides,
    #[arg(long, value_parser = memory::parse_size, help = max_memory_help())]
    max_memory: Option<u64>,
    /// Hide progress bars.
    #[arg(long, short)]
    quiet: bool,
}

fn max_memory_help() -> String {
    format!(
        "Most memory a render may need, such as 16G or 512M: the scene's size and the render's \
         estimate (gather points, per-pixel buffers, VPLs, light tree, the method's buffers, the \
         tracer) are checked against it before anything is allocated [default: {}, here {}]",
        memory::DEFAULT_LIMIT_HELP,
        memory::format_size(memory::default_limit())
    )
}

impl SceneArgs {
    /// The memory limit.
    fn max_memory(&self) -> u64 {
        self.max_memory.unwrap_or_else(memory::default_limit)
    }

    /// Load the scene, apply the overrides and print its warnings.
    fn load(&self) -> Result<scene::Scene> {
        let mut scene = scene::load_limited(&self.scene, self.max_memory())?;
        self.overrides().apply(&mut scene)?;
        for w in &scene.warnings {
            eprintln!("warning: {w}");
        }
        Ok(scene)
    }

    fn overrides(&self) -> SceneOverrides {
        self.overrides.clone()
    }
}

#[derive(Args)]
struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Gathering method.
    #[arg(long, default_value_t = RenderSettings::default().method)]
    method: MethodKind,
    /// The methods' parameters.
    #[command(flatten)]
    params: MethodArgs,
    /// Sampling-recovery and LightSlice: also write a PNG colouring each pixel by its slice,
    /// failed (repaired) slices in red.
    #[arg(long)]
    debug_slices: Option<PathBuf>,
    /// Ray tracing back end.
    #[arg(long, default_value_t = Backend::default_available())]
    backend: Backend,
    /// Linear EXR to write [default: out/<scene>-<method>.exr].
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// The PNG, stats and heatmap files, and the PNG's exposure.
    #[command(flatten)]
    images: ImageOutputs,
    /// Render only share I of N (0 ≤ I < N) of the frame's grid tiles (those whose index is I
    /// modulo N) and write a part for `merge`: the EXR (one layer per tile at its place in the
    /// frame) and the stats JSON beside it, with the hash of the scene and its meshes, the
    /// settings and the tiles. No PNG or heatmap: merge writes those.
    #[arg(long, value_name = "I/N")]
    tile: Option<manylights::tiles::Share>,
}

#[derive(Args)]
struct CrosscheckArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Also write the report (counts and up to 50 disagreements) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn render(args: RenderArgs) -> Result<ExitCode> {
    let out = args
        .out
        .unwrap_or_else(|| output::default_exr(&args.scene.scene, args.method));
    // A part (--tile) writes only its EXR and stats; an explicit --png or --heatmap is refused.
    let (png, stats, heatmap) = args.images.paths(&out, args.tile.is_some());
    let stats = Some(stats);
    let settings = args.params.settings(args.method, &args.scene)?;
    let config = RenderConfig {
        scene: args.scene.scene.clone(),
        backend: args.backend,
        threads: args.scene.threads,
        settings,
        overrides: args.scene.overrides(),
        out: out.clone(),
        png: png.clone(),
        stats: stats.clone(),
        heatmap,
        exposure: args.images.exposure,
        debug_slices: args.debug_slices,
        tile: args.tile,
    };
    let rendered = render::run(&config)?;
    let s = &rendered.stats;
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    if !args.scene.quiet {
        eprintln!(
            "{}: {}x{}, {} VPLs, {} with {} on {} threads in {:.2} s; {:.1} shadow rays/pixel, {:.2} Mrays/s",
            s.scene,
            s.width,
            s.height,
            s.vpls,
            s.method,
            s.backend,
            s.threads,
            s.total_seconds,
            s.shadow_rays_per_pixel.mean,
            s.rays_per_second.shadow / 1e6
        );
        let mut written = vec![out.display().to_string()];
        written.extend(
            png.iter()
                .chain(stats.iter())
                .map(|p| p.display().to_string()),
        );
        eprintln!("wrote {}", written.join(", "));
    }
    Ok(ExitCode::SUCCESS)
}

fn merge(args: MergeArgs) -> Result<ExitCode> {
    if !(args.images.exposure.is_finite() && args.images.exposure.abs() <= config::MAX_EXPOSURE) {
        bail!(
            "--exposure must be a finite number of stops within ±{}, got {}",
            config::MAX_EXPOSURE,
            args.images.exposure
        );
    }
    let (png, stats, heatmap) = args.images.paths(&args.out, false);
    let cut = heatmap.as_deref().map(output::cut_heatmap_beside);
    let mut outputs: Vec<(&str, &Path)> = vec![("--out", &args.out), ("--stats", &stats)];
    outputs.extend(png.as_deref().map(|p| ("--png", p)));
    outputs.extend(heatmap.as_deref().map(|p| ("--heatmap", p)));
    outputs.extend(
        cut.as_deref()
            .map(|p| ("the cut-size heatmap (beside --heatmap)", p)),
    );
    output::prepare(&outputs)?;
    // No output may overwrite a part that is being read.
    for part in &args.parts {
        for file in [part.clone(), output::stats_beside(part)] {
            let Ok(known) = std::fs::canonicalize(&file) else {
                continue;
            };
            if let Some((flag, _)) = outputs
                .iter()
                .find(|(_, o)| std::fs::canonicalize(o).is_ok_and(|o| o == known))
            {
                bail!(
                    "{flag} would overwrite {}, which is one of the parts",
                    file.display()
                );
            }
        }
    }
    let merged = manylights::tiles::merge(&args.parts)?;
    let image = &merged.pixels.image;
    let (w, h) = (image.width, image.height);
    output::write_exr(&args.out, image)?;
    if let Some(p) = &png {
        output::write_png(p, image, args.images.exposure)?;
    }
    if let Some(p) = &heatmap {
        output::write_heatmap(p, w, h, &merged.pixels.shadow_rays, None)?;
        if let (Some(c), Some(cuts)) = (&cut, &merged.pixels.cut_size) {
            output::write_heatmap(c, w, h, cuts, None)?;
        }
    }
    output::write_json(&stats, &merged.stats)?;
    let mut written = vec![args.out.display().to_string(), stats.display().to_string()];
    written.extend(png.iter().map(|p| p.display().to_string()));
    eprintln!(
        "merged {} part(s) into {w}x{h}; wrote {}",
        args.parts.len(),
        written.join(", ")
    );
    Ok(ExitCode::SUCCESS)
}

fn crosscheck(args: CrosscheckArgs) -> Result<ExitCode> {
    if !cfg!(feature = "embree") {
        bail!("crosscheck compares Embree with the BVH, but this build has no Embree");
    }
    if let Some(path) = &args.json {
        output::prepare(&[("--json", path)])?;
    }
    let pool = config::thread_pool(args.scene.threads)?;
    pool.install(|| {
        let scene = args.scene.load()?;
        let embree = accel::build(Backend::Embree, &scene)?;
        let bvh = accel::build(Backend::Bvh, &scene)?;
        let report = crosscheck::run(&scene, embree.as_ref(), bvh.as_ref(), &crosscheck::Options { spp: args.scene.spp });
        say!("{} vs {} on {}", report.backends[0], report.backends[1], scene.source.display());
        emit(format_args!("{}", report.table()));
        for d in report.examples.iter().filter(|d| d.verdict == crosscheck::Verdict::Unexplained).take(5) {
            say!("unexplained: {d:?}");
        }
        if let Some(path) = &args.json {
            write_json(path, &report)?;
        }
        if report.passed() {
            say!(
                "identical visibility: no unexplained disagreement, explained {} ≤ {:.0e} of {} rays ({} more stopped on a shared edge)",
                report.explained(),
                crosscheck::MAX_EXPLAINED_SHARE,
                report.rays(),
                report.shared_edges()
            );
            Ok(ExitCode::SUCCESS)
        } else {
            say!(
                "FAILED: {} unexplained, {} explained of {} rays",
                report.unexplained(),
                report.explained(),
                report.rays()
            );
            Ok(ExitCode::FAILURE)
        }
    })
}

fn compare(args: CompareArgs) -> Result<ExitCode> {
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        bail!("--tolerance must be finite and ≥ 0, got {}", args.tolerance);
    }
    if let Some(path) = &args.error_map {
        output::prepare(&[("--error-map", path)])?;
    }
    let image = output::read_exr(&args.image)?;
    let reference = output::read_exr(&args.reference)?;
    if (image.width, image.height) != (reference.width, reference.height) {
        bail!(
            "{} is {}x{} but {} is {}x{}",
            args.image.display(),
            image.width,
            image.height,
            args.reference.display(),
            reference.width,
            reference.height
        );
    }
    // A non-finite pixel makes every metric NaN: say where it is instead.
    for (path, img) in [(&args.image, &image), (&args.reference, &reference)] {
        let bad: Vec<usize> = (0..img.pixels.len())
            .filter(|&i| !img.pixels[i].is_finite())
            .collect();
        if let Some(&i) = bad.first() {
            let w = img.width.max(1) as usize;
            bail!(
                "{}: {} pixel(s) are not finite (the first at x = {}, y = {}: {:?}), so the metrics \
                 would be NaN",
                path.display(),
                bad.len(),
                i % w,
                i / w,
                img.pixels[i].to_array()
            );
        }
    }
    let e = manylights::report::ImageError::between(&image, &reference, args.tolerance);
    let metrics = [
        e.rmse,
        e.relative_mse,
        e.mean_relative_error,
        e.within_tolerance,
    ];
    if metrics.iter().any(|m| !m.is_finite()) {
        bail!(
            "the metrics of {} against {} are not finite ({metrics:?}): the values overflow",
            args.image.display(),
            args.reference.display()
        );
    }
    say!("rmse {:.6e}", e.rmse);
    say!("relative mse {:.6e}", e.relative_mse);
    say!("mean relative error {:.6}", e.mean_relative_error);
    say!(
        "pixels within {} relative error: {:.4} %",
        e.tolerance,
        100.0 * e.within_tolerance
    );
    say!("worst pixel relative error {:.4}", e.worst_relative_error);
    say!(
        "pixels more than {} off: {:.4} %",
        manylights::report::FAR_OFF,
        100.0 * e.far_off
    );
    if let Some(path) = &args.error_map {
        let errors = manylights::report::relative_errors(&image, &reference);
        // Heatmap counts in units of 1 % of the tolerance, full scale at twice the tolerance.
        let unit = args.tolerance.max(1e-12) / 100.0;
        let counts: Vec<u64> = errors.iter().map(|&e| (e / unit).min(1e9) as u64).collect();
        output::write_heatmap(path, image.width, image.height, &counts, Some(200))?;
        say!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn bench_methods(args: BenchMethodsArgs) -> Result<ExitCode> {
    if args.methods.is_empty() {
        bail!("--methods needs at least one method");
    }
    output::prepare(&[("--json", &args.json)])?;
    let settings = args.params.settings(args.methods[0], &args.scene)?;
    let pool = config::thread_pool(args.scene.threads)?;
    pool.install(|| {
        let scene = args.scene.load()?;
        let tracer = accel::build(args.backend, &scene)?;
        let result =
            manylights::bench::run_methods(&scene, tracer.as_ref(), &args.methods, &settings)?;
        emit(format_args!("{}", result.table()));
        write_json(&args.json, &result)?;
        Ok(ExitCode::SUCCESS)
    })
}

fn evaluate(args: EvaluateArgs) -> Result<ExitCode> {
    let stem = args
        .suite
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "suite".into());
    let out = args.out.unwrap_or_else(|| {
        let mut name = stem;
        for part in args.scenes.iter().chain(&args.methods) {
            name = format!("{name}-{part}");
        }
        if args.quick {
            name.push_str("-quick");
        }
        PathBuf::from("out/evaluate").join(name)
    });
    let options = manylights::evaluate::Options {
        suite: args.suite,
        out: out.clone(),
        cache: args.cache,
        quick: args.quick,
        scenes: args.scenes,
        methods: args.methods,
        backend: args.backend,
        progress: !args.quiet,
        max_memory: args.max_memory.unwrap_or_else(memory::default_limit),
        repeats: args.repeats,
    };
    let pool = config::thread_pool(args.threads)?;
    let evaluation = pool.install(|| manylights::evaluate::run(&options))?;
    let failed = evaluation.runs.iter().filter(|r| !r.ok()).count();
    for n in &evaluation.notes {
        eprintln!("note: {n}");
    }
    say!(
        "{} runs ({failed} failed); wrote {}",
        evaluation.runs.len(),
        out.join("index.html").display()
    );
    Ok(ExitCode::SUCCESS)
}

fn bench_tracers(args: BenchTracersArgs) -> Result<ExitCode> {
    if args.threads.is_empty() || args.repeats == 0 || args.shadow_per_point == 0 {
        bail!("--threads, --repeats and --shadow-per-point must be non-empty and positive");
    }
    for &t in &args.threads {
        config::check_threads(Some(t))?;
    }
    output::prepare(&[("--json", &args.json)])?;
    let mut scene = scene::load(&args.scene)?;
    args.overrides.apply(&mut scene)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let backends = if args.backends.is_empty() {
        Backend::available()
    } else {
        args.backends.clone()
    };
    let result = manylights::bench::run_tracers(
        &scene,
        &backends,
        &args.threads,
        args.repeats,
        args.shadow_per_point,
    )?;
    emit(format_args!("{}", result.table()));
    write_json(&args.json, &result)?;
    Ok(ExitCode::SUCCESS)
}

/// Write `value` as pretty JSON to `path` (atomically, see [`output::write_json`]).
fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    output::write_json(path, value)?;
    say!("wrote {}", path.display());
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(a) => render(*a),
        Command::Crosscheck(a) => crosscheck(a),
        Command::Compare(a) => compare(a),
        Command::Bench(BenchCommand::Tracers(a)) => bench_tracers(a),
        Command::Bench(BenchCommand::Methods(a)) => bench_methods(*a),
        Command::Evaluate(a) => evaluate(a),
        Command::Merge(a) => merge(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
