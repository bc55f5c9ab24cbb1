//! `manylights evaluate`: a suite of scenes × methods × quality ladders, each run measured
//! against cached references, written as CSV and JSON, charts, the equal-quality table, the
//! stability table, a side-by-side figure and one `index.html`.
//!
//! # The suite file
//!
//! ```toml
//! name = "default"                # default: the file's stem
//! main = "sampling-recovery"      # whose speedup the equal-quality table gives (this default)
//! targets = [1e-5, 3e-6, 1e-6]    # relative MSE against brute force (these defaults)
//! truth_targets = [1e-2, 3e-3]    # relative MSE against the path-traced truth (defaults)
//! figure_target = 3e-6            # the figure shows each method nearest to this error
//!                                 # (against brute force); default: the middle target
//! repeats = 3                     # timed renders per run, 1 to 100 (default 1; `--repeats`
//!                                 # overrides it): a run's times are its median render's
//!
//! [truth]                         # the path-traced truth: the `path` method at high spp
//! spp = 1024                      # default 1024 (at most 1024)
//! enabled = true                  # default true; skipped with a note when the build has
//!                                 # no `path` method
//!
//! [[scene]]
//! path = "../scenes/cornell-box/cornell-box.toml"   # relative to the suite file
//! name = "cornell"                # default: the scene file's stem; names files and rows
//! resolution = [256, 256]         # each of these defaults to the scene file's value
//! vpls = 10000
//! max_depth = 4
//! seed = 1
//! clamp_distance = 20.0
//! emission_spp = 256              # camera samples of the emitted light seen directly, for
//!                                 # the references and every run (the scene's camera.emission_spp)
//! spp = 1                         # gather points per pixel (default 1)
//! exposure = 0.0                  # of the figure's PNGs, in stops (default 0)
//! skip = ["md-lightcuts"]        # methods of the suite not run here (default none)
//!
//! [[method]]
//! name = "lightcuts"              # a name of `MethodKind`; unknown names are an error
//! optional = false                # true: skipped with a note if this build lacks it
//! ladder = [                      # rungs, each laid over the method's parameter struct
//!   { epsilon = 0.08 },           # (config.rs) with its defaults for what it leaves out
//!   {},                           # {} is the default setting: the stability verdict
//!   { epsilon = 0.005, max_cut = 4000 },   # is read at the rung equal to the defaults
//! ]
//!
//! [[method]]
//! name = "path"
//! ladder = [{ spp = 4 }, { spp = 16 }]    # any method takes `spp` (it replaces the
//!                                         # scene's; the path tracer's quality knob)
//! ```
//!
//! A rung's keys are the fields of the method's parameter struct (`CutParams` for
//! `lightcuts` and `md-lightcuts`, `RecoveryParams` for `sampling-recovery`; see
//! [`ladder`]) and `spp`; an unknown key is an error naming the known ones, and every rung is
//! range-checked before any work.
//!
//! # What a run is
//!
//! Per scene: the scene is loaded once, one tracer built, and the brute-force reference taken
//! from the cache or rendered ([`cache`]); then every method at every rung renders with
//! [`crate::render::render_scene`] on that scene and tracer, so with the same gather points
//! and VPLs (both are deterministic in the seed; their times are reported apart). A run's
//! time is its method's phases plus its light tree; against the path-traced truth (what a
//! user waits for) the charts and tables add its gather points and VPLs. Its rays per pixel
//! include matrix-building rays. See [`runs::Run`] for every column.
//!
//! With `repeats` above 1 every run of a scene that rendered is rendered again for its time,
//! in turn with the scene's other runs: all of them once, then again in reverse order, then
//! forward, and so on, so that a drift of the host's speed within the scene's runs reaches
//! every method alike (one render after another of the same run would put the drift between
//! methods). A run's times are those of its median render by method and light tree, with the
//! least and the most (`seconds_min`, `seconds_max`); its image and errors are the first
//! render's, and a repeat that gives another image or other rays per pixel fails the run (the
//! renderer is deterministic).
//!
//! An interrupted evaluation resumes: the CSV is rewritten after every run, and a run whose
//! scene, method, rung label and references' keys are already in it is not run again (a
//! changed scene, setting or renderer changes the key, so such runs are redone; so is a run
//! with fewer repeats than asked). A failing run (an error, a panic, a non-finite pixel) is
//! recorded as `failed: …` and the rest go on; it is not retried on resume (delete its row,
//! or the CSV, to retry).
//!
//! # Outputs in the output folder
//!
//! `runs.csv`, `runs.json`, `charts/<scene>-<reference>-{time,rays}.{svg,png}`,
//! `equal-quality.md`, `stability.md`, `fig/<scene>/*.png`, `runs/<scene>/*.{exr,rays}` (each
//! run's image and rays per pixel, for the figure), `index.html`, and `cache/` (the
//! references, unless `--cache` puts them elsewhere).

pub mod cache;
pub mod charts;
pub mod figure;
pub mod frontier;
pub mod html;
pub mod ladder;
pub mod runs;
pub mod suite;
pub mod tables;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::accel::{self, Backend};
use crate::config::{RenderSettings, SceneOverrides};
use crate::error::{Error, Result};
use crate::film::Image;
use crate::methods::MethodKind;
use crate::output;
use crate::progress::Progress;
use crate::render::{self, Rendered};
use crate::scene::{self, Scene};
use cache::{Key, Reference, ReferenceInfo, ReferenceKind};
use runs::Run;
use suite::{SceneEntry, Suite};

/// What `manylights evaluate` was asked.
#[derive(Clone, Debug)]
pub struct Options {
    /// The suite file.
    pub suite: PathBuf,
    /// The output folder.
    pub out: PathBuf,
    /// Where the references are cached (default: `<out>/cache`).
    pub cache: Option<PathBuf>,
    /// Run the reduced suite ([`Suite::quick`]).
    pub quick: bool,
    /// Run only these of the suite's scenes ([`Suite::only`]); all when empty.
    pub scenes: Vec<String>,
    /// Run only these of the suite's methods ([`Suite::only_methods`]); all when empty.
    pub methods: Vec<String>,
    /// Back end of every render.
    pub backend: Backend,
    /// Show the progress bar and a line per run.
    pub progress: bool,
    /// The memory limit of every render.
    pub max_memory: u64,
    /// Timed renders per run, overriding the suite file's `repeats` (`None`: the suite's).
    pub repeats: Option<usize>,
}

/// A reference of one scene, as the report lists it.
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceRecord {
    /// Scene name.
    pub scene: String,
    /// Its record (kind, key, time, whether it came from the cache).
    #[serde(flatten)]
    pub info: ReferenceInfo,
}

/// Everything an evaluation measured.
#[derive(Clone, Debug, Serialize)]
pub struct Evaluation {
    /// The suite's name.
    pub suite: String,
    /// The suite file.
    pub suite_file: String,
    /// Whether `--quick` reduced it.
    pub quick: bool,
    /// The renderer's code hash.
    pub code: String,
    /// Back end.
    pub backend: String,
    /// Notes (methods skipped, truth off, `--quick`, scenes that failed).
    pub notes: Vec<String>,
    /// The references used.
    pub references: Vec<ReferenceRecord>,
    /// Every run, in suite order.
    pub runs: Vec<Run>,
}

/// The scene file's resolution and VPL count (for `--quick`), if it can be read.
fn file_settings(path: &Path) -> (Option<(u32, u32)>, Option<usize>) {
    let Ok(text) = std::fs::read_to_string(path) else {
        return (None, None);
    };
    let Ok(table) = text.parse::<toml::Table>() else {
        return (None, None);
    };
    let res = table
        .get("camera")
        .and_then(|c| c.get("resolution"))
        .and_then(|r| r.as_array())
        .and_then(|r| Some((r.first()?.as_integer()?, r.get(1)?.as_integer()?)))
        .and_then(|(w, h)| Some((u32::try_from(w).ok()?, u32::try_from(h).ok()?)));
    let vpls = table
        .get("vpl")
        .and_then(|v| v.get("count"))
        .and_then(|c| c.as_integer())
        .and_then(|c| usize::try_from(c).ok())
        .or(Some(crate::scene::VplSettings::default().count));
    (res, vpls)
}

/// Load a suite's scene with its settings applied.
fn load_scene(entry: &SceneEntry, max_memory: u64) -> Result<Scene> {
    let mut scene = scene::load_limited(&entry.path, max_memory)?;
    SceneOverrides {
        seed: entry.seed,
        resolution: entry.resolution,
        vpls: entry.vpls,
        max_depth: entry.max_depth,
        clamp_distance: entry.clamp_distance,
        emission_spp: entry.emission_spp,
    }
    .apply(&mut scene)?;
    Ok(scene)
}

/// Render a reference of `kind` on `scene`.
fn render_reference(
    scene: &Scene,
    tracer: &dyn accel::Tracer,
    kind: ReferenceKind,
    spp: u32,
    max_memory: u64,
) -> Result<Reference> {
    let method = match kind {
        ReferenceKind::Brute => MethodKind::Brute,
        ReferenceKind::Truth { .. } => suite::path_method()
            .ok_or_else(|| Error::Param("this build has no `path` method for the truth".into()))?,
    };
    let spp = match kind {
        ReferenceKind::Brute => spp,
        ReferenceKind::Truth { spp } => spp,
    };
    let settings = RenderSettings {
        method,
        spp,
        progress: false,
        max_memory,
        ..RenderSettings::default()
    };
    let r = render::render_scene(scene, tracer, &settings)?;
    if r.stats.nonfinite_pixels > 0 {
        return Err(Error::Param(format!(
            "the {} reference has {} non-finite pixel(s)",
            kind.name(),
            r.stats.nonfinite_pixels
        )));
    }
    Ok(Reference {
        info: ReferenceInfo {
            kind: kind.name().into(),
            key: String::new(),
            seconds: r.stats.total_seconds,
            method_seconds: r.stats.stages.method,
            rays_per_pixel: r.stats.shadow_rays_per_pixel.mean,
            spp,
            vpls: r.stats.vpls,
            gather_points: r.stats.gather_points,
            cached: false,
        },
        image: r.image,
    })
}

/// A run of the scene being evaluated that rendered (not resumed) and is ok, for its repeats.
struct Timed {
    /// Its place in the evaluation's runs.
    at: usize,
    /// What it renders with.
    settings: RenderSettings,
    /// Its first render's [`runs::digest`], which every repeat must give.
    first: String,
    /// Every render's times so far.
    times: Vec<runs::Times>,
}

/// What the report needs of a scene beyond its runs.
struct SceneImages {
    brute: Image,
    truth: Option<Image>,
}

/// The files the evaluation writes directly into the output folder.
pub const TOP_FILES: [&str; 5] = [
    "runs.csv",
    "runs.json",
    "equal-quality.md",
    "stability.md",
    "index.html",
];

/// Run the suite of `options` and write its report. Returns what was measured.
pub fn run(options: &Options) -> Result<Evaluation> {
    let mut suite = Suite::load(&options.suite)?;
    if !options.scenes.is_empty() {
        suite = suite.only(&options.scenes)?;
    }
    if !options.methods.is_empty() {
        suite = suite.only_methods(&options.methods)?;
    }
    if options.quick {
        suite = suite.quick(|s| file_settings(&s.path));
    }
    let out = &options.out;
    let tops: Vec<(String, PathBuf)> = TOP_FILES
        .iter()
        .map(|f| (f.to_string(), out.join(f)))
        .collect();
    let outputs: Vec<(&str, &Path)> = tops
        .iter()
        .map(|(f, p)| (f.as_str(), p.as_path()))
        .collect();
    output::prepare(&outputs)?;
    let cache_dir = options.cache.clone().unwrap_or_else(|| out.join("cache"));
    std::fs::create_dir_all(&cache_dir).map_err(|e| Error::io(&cache_dir, e))?;

    // Runs already done (an interrupted evaluation).
    let csv_path = out.join("runs.csv");
    let previous: HashMap<_, Run> = match std::fs::read_to_string(&csv_path) {
        Ok(text) => runs::from_csv(&text)
            .0
            .into_iter()
            .map(|r| (r.resume_key(), r))
            .collect(),
        Err(_) => HashMap::new(),
    };

    let repeats = match options.repeats {
        Some(r) => suite::check_repeats(r).map_err(|e| Error::Param(format!("--repeats {e}")))?,
        None => suite.repeats,
    };
    let total: usize = suite
        .scenes
        .iter()
        .map(|s| {
            1 + usize::from(suite.truth_spp.is_some())
                + repeats * suite.methods_of(s).map(|m| m.rungs.len()).sum::<usize>()
        })
        .sum();
    let bar = Progress::new(options.progress).bar(total as u64, "evaluate");
    // A line per step above the bar; on standard error when the bar is hidden (no terminal).
    let say = |line: String| {
        if options.progress && bar.is_hidden() {
            eprintln!("{line}");
        } else if options.progress {
            bar.println(line);
        }
    };
    let mut notes = suite.notes.clone();
    if repeats > 1 {
        notes.push(format!(
            "each run's times are those of the median of its {repeats} renders (by method and \
             light tree); a scene's runs were rendered in turn, all of them once, then again in \
             reverse order, and so on, so that a drift of the host's speed reaches them alike"
        ));
    }
    let mut references = Vec::new();
    let mut images: HashMap<String, SceneImages> = HashMap::new();
    let mut evaluation = Evaluation {
        suite: suite.name.clone(),
        suite_file: suite.path.display().to_string(),
        quick: options.quick,
        code: cache::CODE_HASH.into(),
        backend: options.backend.name().into(),
        notes: Vec::new(),
        references: Vec::new(),
        runs: Vec::new(),
    };
    let save = |evaluation: &Evaluation| -> Result<()> {
        output::write_atomic(&csv_path, |w| {
            use std::io::Write;
            w.write_all(runs::to_csv(&evaluation.runs).as_bytes())
                .map_err(|e| Error::io(&csv_path, e))
        })?;
        output::write_json(&out.join("runs.json"), evaluation)
    };

    for entry in &suite.scenes {
        let rungs: Vec<(&suite::MethodEntry, &ladder::Rung)> = suite
            .methods_of(entry)
            .flat_map(|m| m.rungs.iter().map(move |r| (m, r)))
            .collect();
        let base = |m: &suite::MethodEntry, r: &ladder::Rung, key: &str| Run {
            scene: entry.name.clone(),
            method: m.kind.name().into(),
            rung: r.index + 1,
            label: r.label.clone(),
            default_rung: r.is_default,
            key: key.into(),
            backend: options.backend.name().into(),
            ..Run::default()
        };
        bar.set_message(entry.name.clone());
        // The scene, its tracer and its brute-force reference; without them, every run of
        // the scene fails with the reason.
        let prepared = (|| -> Result<_> {
            let scene = load_scene(entry, options.max_memory)?;
            let tracer = accel::build(options.backend, &scene)?;
            let key = cache::key(
                cache::CODE_HASH,
                &entry.path,
                &scene,
                entry.spp,
                options.backend,
                ReferenceKind::Brute,
            )?;
            let size = (scene.camera.width, scene.camera.height);
            let t = Instant::now();
            let brute = cache::obtain(&cache_dir, &key, size, || {
                render_reference(
                    &scene,
                    tracer.as_ref(),
                    ReferenceKind::Brute,
                    entry.spp,
                    options.max_memory,
                )
            })
            .map_err(|e| Error::Param(format!("the brute-force reference failed: {e}")))?;
            say(format!(
                "{}: brute-force reference {} ({:.1} s)",
                entry.name,
                if brute.info.cached {
                    "from the cache"
                } else {
                    "rendered"
                },
                t.elapsed().as_secs_f64()
            ));
            Ok((scene, tracer, key, brute))
        })();
        bar.inc(1);
        let (scene, tracer, key, brute) = match prepared {
            Ok(p) => p,
            Err(e) => {
                notes.push(format!("scene '{}' failed: {e}", entry.name));
                say(format!("{}: failed: {e}", entry.name));
                for (m, r) in &rungs {
                    let mut run = base(m, r, "");
                    run.status = format!("failed: {e}");
                    evaluation.runs.push(run);
                }
                bar.inc((usize::from(suite.truth_spp.is_some()) + repeats * rungs.len()) as u64);
                evaluation.notes = notes.clone();
                save(&evaluation)?;
                continue;
            }
        };
        references.push(ReferenceRecord {
            scene: entry.name.clone(),
            info: brute.info.clone(),
        });

        let truth: Option<Reference> = match suite.truth_spp {
            None => None,
            Some(spp) => {
                let kind = ReferenceKind::Truth { spp };
                let result = cache::key(
                    cache::CODE_HASH,
                    &entry.path,
                    &scene,
                    spp,
                    options.backend,
                    kind,
                )
                .and_then(|k: Key| {
                    let size = (scene.camera.width, scene.camera.height);
                    cache::obtain(&cache_dir, &k, size, || {
                        render_reference(&scene, tracer.as_ref(), kind, spp, options.max_memory)
                    })
                });
                bar.inc(1);
                match result {
                    Ok(t) => {
                        references.push(ReferenceRecord {
                            scene: entry.name.clone(),
                            info: t.info.clone(),
                        });
                        Some(t)
                    }
                    Err(e) => {
                        notes.push(format!("scene '{}': no path-traced truth: {e}", entry.name));
                        None
                    }
                }
            }
        };
        evaluation.references = references.clone();
        // The runs' key: the references they are measured against.
        let runs_key = match &truth {
            None => key.hex.clone(),
            Some(t) => cache::sha256(format!("{}\n{}", key.hex, t.info.key).as_bytes()),
        };

        // The runs rendered (not resumed) and ok, for the repeats.
        let mut timed: Vec<Timed> = Vec::new();
        for (m, r) in &rungs {
            let run = base(m, r, &runs_key);
            bar.set_message(format!("{} {} {}", entry.name, m.kind, r.index + 1));
            if let Some(done) = previous
                .get(&run.resume_key())
                .filter(|done| done.repeats >= repeats || !done.ok())
            {
                evaluation.runs.push(done.clone());
                bar.inc(repeats as u64);
                continue;
            }
            let settings = ladder::settings(m.kind, r, entry.spp).map(|s| RenderSettings {
                max_memory: options.max_memory,
                ..s
            });
            let (mut run, rendered): (Run, Option<Rendered>) = match &settings {
                Err(e) => {
                    let mut run = run;
                    run.status = format!("failed: {e}");
                    (run, None)
                }
                Ok(settings) => {
                    runs::measure(run, &brute.image, truth.as_ref().map(|t| &t.image), || {
                        render::render_scene(&scene, tracer.as_ref(), settings)
                    })
                }
            };
            // Fairness: a run at the reference's spp must have had its VPLs and gather points
            // (both deterministic in the seed; a method without VPLs is not checked).
            if let Some(rendered) = &rendered
                && run.ok()
                && rendered.stats.spp == brute.info.spp
                && rendered.stats.vpls > 0
                && brute.info.vpls > 0
                && (rendered.stats.vpls, rendered.stats.gather_points)
                    != (brute.info.vpls, brute.info.gather_points)
            {
                run.status = format!(
                    "failed: {} VPLs and {} gather points, the reference had {} and {}",
                    rendered.stats.vpls,
                    rendered.stats.gather_points,
                    brute.info.vpls,
                    brute.info.gather_points
                );
            }
            if let Some(rendered) = &rendered {
                let id = &cache::sha256(format!("{}\n{}", run.label, run.key).as_bytes())[..12];
                let stem = format!("runs/{}/{}-{id}", entry.name, m.kind);
                match runs::save_files(out, &stem, &rendered.image, &rendered.shadow_rays_per_pixel)
                {
                    Ok(()) => run.files = stem,
                    Err(e) => notes.push(format!("{stem}: not saved: {e}")),
                }
            }
            say(format!(
                "{} {} [{}] {}: {}",
                entry.name,
                m.kind,
                run.rung,
                run.label,
                if run.ok() {
                    format!(
                        "{:.3} s, {:.1} rays/pixel, relative MSE {:.3e}",
                        run.seconds,
                        run.rays_mean,
                        run.relmse_brute.unwrap_or(f64::NAN)
                    )
                } else {
                    run.status.clone()
                }
            ));
            if let (Some(rendered), Ok(settings)) = (&rendered, settings)
                && run.ok()
                && repeats > 1
            {
                timed.push(Timed {
                    at: evaluation.runs.len(),
                    settings,
                    first: runs::digest(rendered),
                    times: vec![runs::Times::of(rendered)],
                });
            } else {
                bar.inc((repeats - 1) as u64);
            }
            evaluation.runs.push(run);
            evaluation.notes = notes.clone();
            save(&evaluation)?;
            bar.inc(1);
        }
        // The repeats: every run of the scene again, in reverse order on every other pass.
        for pass in 2..=repeats {
            say(format!("{}: repeat {pass} of {repeats}", entry.name));
            let order: Vec<usize> = match pass % 2 {
                0 => (0..timed.len()).rev().collect(),
                _ => (0..timed.len()).collect(),
            };
            for t in order {
                let Timed {
                    at,
                    settings,
                    first,
                    times,
                } = &mut timed[t];
                let run = &mut evaluation.runs[*at];
                bar.set_message(format!(
                    "{} {} {} ({pass})",
                    entry.name, run.method, run.rung
                ));
                bar.inc(1);
                if !run.ok() {
                    continue;
                }
                match runs::time_again(|| render::render_scene(&scene, tracer.as_ref(), settings)) {
                    Ok((time, digest)) if digest == *first => times.push(time),
                    Ok(_) => {
                        run.status = format!(
                            "failed: render {pass} of {repeats} gave another image or other \
                             rays per pixel than the first (not deterministic)"
                        )
                    }
                    Err(e) => run.status = format!("failed: render {pass} of {repeats}: {e}"),
                }
                if run.ok() {
                    runs::set_times(run, times);
                } else {
                    say(format!(
                        "{} {} [{}] {}: {}",
                        entry.name, run.method, run.rung, run.label, run.status
                    ));
                }
            }
            save(&evaluation)?;
        }
        if repeats > 1 {
            for t in &timed {
                let run = &evaluation.runs[t.at];
                if run.ok() {
                    say(format!(
                        "{} {} [{}] {}: median {:.3} s of {} ({:.3}–{:.3} s)",
                        entry.name,
                        run.method,
                        run.rung,
                        run.label,
                        run.seconds,
                        run.repeats,
                        run.seconds_min,
                        run.seconds_max
                    ));
                }
            }
        }
        images.insert(
            entry.name.clone(),
            SceneImages {
                brute: brute.image,
                truth: truth.map(|t| t.image),
            },
        );
    }
    bar.finish_and_clear();
    evaluation.notes = notes;
    evaluation.references = references;
    save(&evaluation)?;
    write_report(out, &suite, &evaluation, &images)?;
    Ok(evaluation)
}

/// The charts, tables, figures and `index.html` of an evaluation.
fn write_report(
    out: &Path,
    suite: &Suite,
    evaluation: &Evaluation,
    images: &HashMap<String, SceneImages>,
) -> Result<()> {
    let runs = &evaluation.runs;
    let charts_dir = out.join("charts");
    std::fs::create_dir_all(&charts_dir).map_err(|e| Error::io(&charts_dir, e))?;
    let main = suite.main.name().to_string();
    let scene_names: Vec<String> = suite.scenes.iter().map(|s| s.name.clone()).collect();
    let all_methods: Vec<String> = suite
        .methods
        .iter()
        .map(|m| m.kind.name().to_string())
        .collect();
    let mut html_scenes = Vec::new();
    let mut eq_md = format!("# Equal quality: {}\n\n", suite.name);
    if let Some(line) = repeats_line(runs) {
        eq_md += &line;
        eq_md += "\n\n";
    }
    for entry in &suite.scenes {
        let methods: Vec<String> = suite
            .methods_of(entry)
            .map(|m| m.kind.name().to_string())
            .collect();
        let has_truth = runs
            .iter()
            .any(|r| r.scene == entry.name && r.relmse_truth.is_some());
        let mut kinds: Vec<(&'static str, &[f64])> = vec![("brute", &suite.targets)];
        if has_truth {
            kinds.push(("truth", &suite.truth_targets));
        }
        let mut charts = Vec::new();
        let mut tables = Vec::new();
        for (kind, targets) in &kinds {
            let reference = if *kind == "truth" {
                "the path-traced truth"
            } else {
                "brute force"
            };
            let seconds = if *kind == "truth" {
                "seconds (whole render: gather points, VPLs, light tree, method)"
            } else {
                "seconds (method and light tree)"
            };
            for (cost, x_label) in [("time", seconds), ("rays", "shadow rays per pixel (mean)")] {
                let series = methods
                    .iter()
                    .map(|m| charts::Series {
                        name: m.clone(),
                        points: runs
                            .iter()
                            .filter(|r| r.scene == entry.name && &r.method == m && r.ok())
                            .filter_map(|r| {
                                Some(frontier::Point {
                                    cost: if cost == "time" {
                                        r.cost_seconds(kind)
                                    } else {
                                        r.rays_mean
                                    },
                                    error: r.relmse(kind)?,
                                })
                            })
                            .collect(),
                    })
                    .collect();
                let chart = charts::Chart {
                    title: format!("{}: error against {reference}", entry.name),
                    x_label: x_label.into(),
                    y_label: format!("relative MSE against {reference}"),
                    series,
                    targets: targets.to_vec(),
                };
                let stem = format!("charts/{}-{kind}-{cost}", entry.name);
                charts::write(&chart, &out.join(&stem))?;
                charts.push(stem);
            }
            let t = tables::EqualQuality::new(runs, &entry.name, kind, &methods, &main, targets);
            eq_md += &t.markdown(&main);
            eq_md += "\n";
            tables.push(t);
        }
        let figure = match images.get(&entry.name) {
            Some(img) => Some(figure::write(
                out,
                &entry.name,
                &methods,
                runs,
                suite.figure_target,
                &img.brute,
                img.truth.as_ref(),
                entry.exposure,
            )?),
            None => None,
        };
        html_scenes.push(html::SceneSection {
            name: entry.name.clone(),
            charts,
            tables,
            figure,
        });
    }
    write_text(&out.join("equal-quality.md"), &eq_md)?;
    let stability = tables::Stability::new(runs, &scene_names, &all_methods);
    // The main method against each baseline's default (brute force is the reference).
    let baselines: Vec<String> = all_methods
        .iter()
        .filter(|m| **m != main && m.as_str() != MethodKind::Brute.name())
        .cloned()
        .collect();
    let worst = tables::WorstPixels::new(runs, &scene_names, &main, &baselines);
    write_text(
        &out.join("stability.md"),
        &format!(
            "# Stability: {}\n\n{}\n## Equal error and worst pixels\n\n{}",
            suite.name,
            stability.markdown(),
            worst.markdown()
        ),
    )?;
    let page = html::page(suite, evaluation, &html_scenes, &stability, &worst);
    write_text(&out.join("index.html"), &page)
}

/// Where the runs were rendered several times (`--repeats`), what their times are and how far
/// the renders of one run were apart: the slowest over the fastest, the median and the most
/// over the runs. `None` where every run was rendered once.
pub fn repeats_line(runs: &[Run]) -> Option<String> {
    let mut spread: Vec<f64> = runs
        .iter()
        .filter(|r| r.ok() && r.repeats > 1 && r.seconds_min > 0.0)
        .map(|r| r.seconds_max / r.seconds_min)
        .collect();
    if spread.is_empty() {
        return None;
    }
    spread.sort_by(f64::total_cmp);
    let counts: std::collections::BTreeSet<usize> = runs
        .iter()
        .filter(|r| r.ok() && r.repeats > 1)
        .map(|r| r.repeats)
        .collect();
    let counts: Vec<String> = counts.iter().map(|c| c.to_string()).collect();
    Some(format!(
        "Times are each run's median render of {} (every repeat gave the run's first image); \
         the slowest over the fastest render of a run: median {:.2}, at most {:.2}, over {} runs.",
        counts.join(" or "),
        spread[(spread.len() - 1) / 2],
        spread[spread.len() - 1],
        spread.len()
    ))
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    output::write_atomic(path, |w| {
        use std::io::Write;
        w.write_all(text.as_bytes()).map_err(|e| Error::io(path, e))
    })
}
