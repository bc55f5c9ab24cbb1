//! One run (a scene, a method, a rung): its measurement, its row of the CSV and JSON, and the
//! image and rays per pixel kept for the figure.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::film::Image;
use crate::output;
use crate::render::Rendered;
use crate::report::{ImageError, relative_errors};

/// A pixel is "off" by more than this relative error in the stability verdict.
pub const FAIL_ERROR: f64 = 0.20;
/// A method fails a scene where more than this share of pixels is off by [`FAIL_ERROR`] at
/// its default setting.
pub const FAIL_SHARE: f64 = 0.01;

/// One row of the CSV (and one entry of the JSON): every field is a column.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// Scene name.
    pub scene: String,
    /// Method name.
    pub method: String,
    /// Position of the rung in the method's ladder (1-based).
    pub rung: usize,
    /// The rung's parameters, `key=value …` or `defaults`.
    pub label: String,
    /// Whether the rung is the method's default setting.
    pub default_rung: bool,
    /// The references' key (the brute-force reference's cache key; with the truth, the hash
    /// of both keys): ties the run to the scene's inputs, settings and the renderer's code
    /// (an evaluation resumes only runs with the same key).
    pub key: String,
    /// `ok`, or `failed: ` and why.
    pub status: String,
    /// Back end.
    pub backend: String,
    /// Worker threads.
    pub threads: usize,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Gather points per pixel.
    pub spp: u32,
    /// VPLs.
    pub vpls: usize,
    /// Seconds of the method's own phases plus its light tree: the time the charts use.
    pub seconds: f64,
    /// Seconds of the method's own phases.
    pub method_seconds: f64,
    /// Seconds of the light tree (0 for methods without one).
    pub tree_seconds: f64,
    /// Seconds of the gather points (the same for every method of a scene and spp).
    pub gather_seconds: f64,
    /// Seconds of the VPLs (the same for every method of a scene).
    pub vpl_seconds: f64,
    /// Timed renders of the run: its times are those of the median one by `seconds` (the
    /// suite's or `--repeats`' count; 1 in CSVs written before this column; 0 for a run that
    /// failed before a render finished).
    #[serde(default = "one")]
    pub repeats: usize,
    /// The least `seconds` over the repeats.
    #[serde(default)]
    pub seconds_min: f64,
    /// The most `seconds` over the repeats.
    #[serde(default)]
    pub seconds_max: f64,
    /// Shadow rays per pixel, mean (matrix-building rays included).
    pub rays_mean: f64,
    /// Shadow rays per pixel, 95th percentile.
    pub rays_p95: f64,
    /// Shadow rays per pixel, maximum.
    pub rays_max: f64,
    /// Cut size per pixel, mean (cut methods).
    pub cut_mean: Option<f64>,
    /// Relative MSE against brute force.
    pub relmse_brute: Option<f64>,
    /// RMSE against brute force.
    pub rmse_brute: Option<f64>,
    /// Share of pixels off by more than 5 % (relative luminance) against brute force.
    pub off5_brute: Option<f64>,
    /// Share of pixels off by more than 20 % against brute force.
    pub off20_brute: Option<f64>,
    /// Relative MSE against the path-traced truth.
    pub relmse_truth: Option<f64>,
    /// RMSE against the truth.
    pub rmse_truth: Option<f64>,
    /// Share of pixels off by more than 5 % against the truth.
    pub off5_truth: Option<f64>,
    /// Share of pixels off by more than 20 % against the truth.
    pub off20_truth: Option<f64>,
    /// Slices flagged as failed (and repaired), for methods that slice.
    pub failed_slices: Option<usize>,
    /// Pixels that were not finite (written black); any makes the run fail.
    pub nonfinite_pixels: usize,
    /// The method's scalar diagnostics, `key=value …`.
    pub diagnostics: String,
    /// The run's image and rays per pixel, `runs/<scene>/<method>-<id>` + `.exr` / `.rays`
    /// under the output folder (empty when the run failed).
    pub files: String,
}

/// The CSV's columns, in order (every field of [`Run`]).
pub const COLUMNS: [&str; 40] = [
    "scene",
    "method",
    "rung",
    "label",
    "default_rung",
    "key",
    "status",
    "backend",
    "threads",
    "width",
    "height",
    "spp",
    "vpls",
    "seconds",
    "method_seconds",
    "tree_seconds",
    "gather_seconds",
    "vpl_seconds",
    "repeats",
    "seconds_min",
    "seconds_max",
    "rays_mean",
    "rays_p95",
    "rays_max",
    "cut_mean",
    "relmse_brute",
    "rmse_brute",
    "off5_brute",
    "off20_brute",
    "relmse_truth",
    "rmse_truth",
    "off5_truth",
    "off20_truth",
    "failed_slices",
    "nonfinite_pixels",
    "diagnostics",
    "files",
    // Derived for readers of the CSV; ignored when it is read back.
    "share_off20_brute_pct",
    "fails",
    "time_per_ray_ns",
];

/// The columns that are written but not read back.
const DERIVED: usize = 3;

/// One, the repeats of a run read from a CSV without that column.
fn one() -> usize {
    1
}

/// The times of one render of a run, as [`measure`] reads them from its stats.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Times {
    /// The method's phases plus its light tree (what the run is charted by).
    pub seconds: f64,
    /// The method's phases.
    pub method: f64,
    /// The light tree.
    pub tree: f64,
    /// The gather points.
    pub gather: f64,
    /// The VPLs.
    pub vpls: f64,
}

impl Times {
    /// The times of `rendered`.
    pub fn of(rendered: &Rendered) -> Self {
        let s = &rendered.stats.stages;
        Self {
            seconds: s.method_and_tree(),
            method: s.method,
            tree: s.light_tree,
            gather: s.gather_points,
            vpls: s.vpls,
        }
    }
}

/// A digest of what a render produced (its pixels and its shadow rays per pixel): the repeats
/// of a run must all give the first one's, the renderer being deterministic.
pub fn digest(rendered: &Rendered) -> String {
    let mut bytes = Vec::with_capacity(
        rendered.image.pixels.len() * 12 + rendered.shadow_rays_per_pixel.len() * 8,
    );
    for p in &rendered.image.pixels {
        for c in p.to_array() {
            bytes.extend_from_slice(&c.to_bits().to_le_bytes());
        }
    }
    for r in &rendered.shadow_rays_per_pixel {
        bytes.extend_from_slice(&r.to_le_bytes());
    }
    super::cache::sha256(&bytes)
}

/// Set `run`'s times from those of its renders `times` (at least one): each is that of the
/// median render by `seconds` (of an even count, the lower of the middle two), with the least
/// and the most `seconds` and the count.
pub fn set_times(run: &mut Run, times: &[Times]) {
    let mut sorted = times.to_vec();
    sorted.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
    let Some(median) = sorted.get((sorted.len().max(1) - 1) / 2) else {
        return;
    };
    run.seconds = median.seconds;
    run.method_seconds = median.method;
    run.tree_seconds = median.tree;
    run.gather_seconds = median.gather;
    run.vpl_seconds = median.vpls;
    run.repeats = sorted.len();
    run.seconds_min = sorted[0].seconds;
    run.seconds_max = sorted[sorted.len() - 1].seconds;
}

/// Render a run again for its time: `Ok` with the render's times and [`digest`], or why it
/// did not render (an error or a panic, caught).
pub fn time_again(
    render: impl FnOnce() -> Result<Rendered>,
) -> std::result::Result<(Times, String), String> {
    caught(render).map(|r| (Times::of(&r), digest(&r)))
}

/// Run `render`, its error or panic (caught) as text: `panicked: …` for a panic.
fn caught(render: impl FnOnce() -> Result<Rendered>) -> std::result::Result<Rendered, String> {
    match catch_unwind(AssertUnwindSafe(render)) {
        Ok(Ok(r)) => Ok(r),
        Ok(Err(e)) => Err(e.to_string()),
        Err(p) => Err(format!("panicked: {}", panic_text(p.as_ref()))),
    }
}

impl Run {
    /// Whether the run succeeded.
    pub fn ok(&self) -> bool {
        self.status == "ok"
    }

    /// Relative MSE against the reference `kind` (`brute` or `truth`).
    pub fn relmse(&self, kind: &str) -> Option<f64> {
        match kind {
            "truth" => self.relmse_truth,
            _ => self.relmse_brute,
        }
    }

    /// The seconds a comparison against `reference` charges the run: against brute force
    /// (the same gather points and VPLs for every method) the method and its light tree;
    /// against the truth (what a user waits for) its gather points and VPLs too.
    pub fn cost_seconds(&self, reference: &str) -> f64 {
        match reference {
            "truth" => self.seconds + self.gather_seconds + self.vpl_seconds,
            _ => self.seconds,
        }
    }

    /// The stability verdict at this run: `Some(true)` when it fails (more than
    /// [`FAIL_SHARE`] of the pixels off by more than [`FAIL_ERROR`] against brute force, or
    /// the run failed).
    pub fn fails(&self) -> Option<bool> {
        if !self.ok() {
            return Some(true);
        }
        self.off20_brute.map(|s| s > FAIL_SHARE)
    }

    /// The key under which an evaluation finds the run again.
    pub fn resume_key(&self) -> (String, String, String, String) {
        (
            self.scene.clone(),
            self.method.clone(),
            self.label.clone(),
            self.key.clone(),
        )
    }
}

/// Errors of `image` against `reference`: relative MSE, RMSE, share off by more than 5 % and
/// by more than 20 %.
pub fn errors(image: &Image, reference: &Image) -> [f64; 4] {
    let e = ImageError::between(image, reference, 0.05);
    let rel = relative_errors(image, reference);
    let n = rel.len().max(1) as f64;
    let off = |t: f64| rel.iter().filter(|&&x| x > t).count() as f64 / n;
    [e.relative_mse, e.rmse, off(0.05), off(FAIL_ERROR)]
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// The scalar entries of a method's diagnostics, `key=value …` in key order.
pub fn diagnostics_text(d: &crate::methods::Diagnostics) -> String {
    let d = serde_json::to_value(d).unwrap_or_default();
    let Some(map) = d.as_object() else {
        return String::new();
    };
    map.iter()
        .filter_map(|(k, v)| match v {
            serde_json::Value::Number(n) => Some(format!("{k}={n}")),
            serde_json::Value::Bool(b) => Some(format!("{k}={b}")),
            serde_json::Value::String(s) => Some(format!("{k}={s}")),
            _ => None,
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The message of a caught panic.
fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Run `render` and fill `run` (whose scene, method, rung and key are set) from it: times from
/// the stats' phases, rays per pixel, errors against `brute` and `truth`. An error, a panic,
/// a non-finite pixel or a wrong image size makes the run `failed: …`, never an abort.
/// Returns the render when it produced an image.
pub fn measure(
    mut run: Run,
    brute: &Image,
    truth: Option<&Image>,
    render: impl FnOnce() -> Result<Rendered>,
) -> (Run, Option<Rendered>) {
    let rendered = match caught(render) {
        Ok(r) => r,
        Err(e) => {
            run.status = format!("failed: {e}");
            return (run, None);
        }
    };
    let s = &rendered.stats;
    run.backend = s.backend.clone();
    run.threads = s.threads;
    run.width = s.width;
    run.height = s.height;
    run.spp = s.spp;
    run.vpls = s.vpls;
    // The light tree is reported apart but counted in a run's time: the methods that use it
    // need it, the others do not build it.
    set_times(&mut run, &[Times::of(&rendered)]);
    run.rays_mean = s.shadow_rays_per_pixel.mean;
    run.rays_p95 = s.shadow_rays_per_pixel.p95;
    run.rays_max = s.shadow_rays_per_pixel.max;
    run.cut_mean = s.cut_size_per_pixel.map(|c| c.mean);
    run.failed_slices = rendered.groups.as_ref().map(|(_, f)| f.len());
    run.nonfinite_pixels = s.nonfinite_pixels;
    run.diagnostics = diagnostics_text(&s.diagnostics);
    let image = &rendered.image;
    if (image.width, image.height) != (brute.width, brute.height) {
        run.status = format!(
            "failed: the image is {}x{}, the reference {}x{}",
            image.width, image.height, brute.width, brute.height
        );
        return (run, None);
    }
    let [a, b, c, d] = errors(image, brute);
    (
        run.relmse_brute,
        run.rmse_brute,
        run.off5_brute,
        run.off20_brute,
    ) = (finite(a), finite(b), Some(c), Some(d));
    if let Some(t) = truth {
        let [a, b, c, d] = errors(image, t);
        (
            run.relmse_truth,
            run.rmse_truth,
            run.off5_truth,
            run.off20_truth,
        ) = (finite(a), finite(b), Some(c), Some(d));
    }
    run.status = if s.nonfinite_pixels > 0 {
        format!(
            "failed: {} pixel(s) were not finite (written black)",
            s.nonfinite_pixels
        )
    } else if run.relmse_brute.is_none() {
        "failed: the error against brute force is not finite".into()
    } else {
        "ok".into()
    };
    (run, Some(rendered))
}

/// Write a run's image (`<stem>.exr`) and shadow rays per pixel (`<stem>.rays`, one
/// little-endian u64 per pixel) under `dir`.
pub fn save_files(dir: &Path, stem: &str, image: &Image, rays: &[u64]) -> Result<()> {
    let exr = dir.join(format!("{stem}.exr"));
    if let Some(parent) = exr.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    output::write_exr(&exr, image)?;
    let path = dir.join(format!("{stem}.rays"));
    output::write_atomic(&path, |w| {
        use std::io::Write;
        for r in rays {
            w.write_all(&r.to_le_bytes())
                .map_err(|e| Error::io(&path, e))?;
        }
        Ok(())
    })
}

/// Read back what [`save_files`] wrote.
pub fn load_files(dir: &Path, stem: &str) -> Result<(Image, Vec<u64>)> {
    let image = output::read_exr(&dir.join(format!("{stem}.exr")))?;
    let path = dir.join(format!("{stem}.rays"));
    let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
    let rays: Vec<u64> = bytes
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    if rays.len() != image.pixels.len() {
        return Err(Error::Output {
            path,
            message: format!("{} counts for {} pixels", rays.len(), image.pixels.len()),
        });
    }
    Ok((image, rays))
}

fn csv_cell(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn value_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => String::new(),
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The CSV text of `runs`: a header of [`COLUMNS`], then one row per run.
pub fn to_csv(runs: &[Run]) -> String {
    let mut out = COLUMNS.join(",");
    out.push('\n');
    for r in runs {
        let v = serde_json::to_value(r).expect("a run serializes");
        let derived = [
            r.off20_brute
                .map_or(String::new(), |s| format!("{:.3}", 100.0 * s)),
            r.fails().map_or(String::new(), |f| f.to_string()),
            if r.rays_mean > 0.0 && r.ok() {
                format!(
                    "{:.1}",
                    1e9 * r.seconds / (r.rays_mean * (r.width as f64 * r.height as f64))
                )
            } else {
                String::new()
            },
        ];
        let cells: Vec<String> = COLUMNS[..COLUMNS.len() - DERIVED]
            .iter()
            .map(|c| csv_cell(&value_text(&v[*c])))
            .chain(derived)
            .collect();
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out
}

/// Split CSV text into rows of cells (RFC 4180 quoting).
fn csv_rows(text: &str) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    let (mut row, mut cell) = (Vec::new(), String::new());
    let mut quoted = false;
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                cell.push('"');
                chars.next();
            }
            (true, '"') => quoted = false,
            (true, c) => cell.push(c),
            (false, '"') => quoted = true,
            (false, ',') => row.push(std::mem::take(&mut cell)),
            (false, '\r') => {}
            (false, '\n') => {
                row.push(std::mem::take(&mut cell));
                rows.push(std::mem::take(&mut row));
            }
            (false, c) => cell.push(c),
        }
    }
    if !cell.is_empty() || !row.is_empty() {
        row.push(cell);
        rows.push(row);
    }
    rows
}

/// The runs of a CSV written by [`to_csv`]; rows that do not parse are left out and counted.
pub fn from_csv(text: &str) -> (Vec<Run>, usize) {
    let rows = csv_rows(text);
    let Some((header, body)) = rows.split_first() else {
        return (Vec::new(), 0);
    };
    let strings = serde_json::to_value(Run::default()).expect("a run serializes");
    let mut runs = Vec::new();
    let mut bad = 0;
    for row in body {
        let mut map = serde_json::Map::new();
        for (name, cell) in header.iter().zip(row) {
            if !COLUMNS[..COLUMNS.len() - DERIVED].contains(&name.as_str()) {
                continue;
            }
            let value = if strings[name.as_str()].is_string() {
                serde_json::Value::String(cell.clone())
            } else if cell.is_empty() {
                serde_json::Value::Null
            } else if let Ok(b) = cell.parse::<bool>() {
                serde_json::Value::Bool(b)
            } else if let Ok(u) = cell.parse::<u64>() {
                u.into()
            } else if let Ok(f) = cell.parse::<f64>() {
                serde_json::Number::from_f64(f).map_or(serde_json::Value::Null, Into::into)
            } else {
                serde_json::Value::String(cell.clone())
            };
            map.insert(name.clone(), value);
        }
        match serde_json::from_value::<Run>(serde_json::Value::Object(map)) {
            Ok(r) => runs.push(r),
            Err(_) => bad += 1,
        }
    }
    (runs, bad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn sample() -> Run {
        Run {
            scene: "cornell".into(),
            method: "lightcuts".into(),
            rung: 2,
            label: "epsilon=0.01 tree=top-down".into(),
            default_rung: false,
            key: "ab12".into(),
            status: "failed: a, \"quoted\"\nmessage".into(),
            seconds: 0.1 + 0.2,
            rays_mean: 123.456789,
            cut_mean: Some(1e-7),
            relmse_brute: Some(2.5e-6),
            off20_brute: Some(0.02),
            failed_slices: Some(3),
            nonfinite_pixels: 1,
            diagnostics: "capped_cuts=0".into(),
            ..Run::default()
        }
    }

    #[test]
    fn columns_are_the_fields() {
        let v = serde_json::to_value(Run::default()).unwrap();
        let mut fields: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        let mut cols: Vec<&str> = COLUMNS[..COLUMNS.len() - DERIVED].to_vec();
        fields.sort();
        cols.sort();
        assert_eq!(fields, cols);
    }

    #[test]
    fn csv_round_trip_is_exact() {
        let runs = vec![sample(), Run::default()];
        let text = to_csv(&runs);
        let (back, bad) = from_csv(&text);
        assert_eq!(bad, 0);
        assert_eq!(back, runs);
        // A torn last line (an interrupted write) loses only that row.
        let torn = &text[..text.len() - 5];
        let (back, _) = from_csv(torn);
        assert_eq!(back[0], runs[0]);
    }

    #[test]
    fn a_run_takes_its_median_renders_times() {
        let t = |seconds: f64| Times {
            seconds,
            method: seconds - 0.25,
            tree: 0.25,
            gather: 10.0 * seconds,
            vpls: 100.0 * seconds,
        };
        let mut run = Run::default();
        set_times(&mut run, &[t(3.0), t(1.0), t(2.0)]);
        assert_eq!(
            (run.seconds, run.seconds_min, run.seconds_max, run.repeats),
            (2.0, 1.0, 3.0, 3)
        );
        // Every time of the same (median) render.
        assert_eq!(
            (
                run.method_seconds,
                run.tree_seconds,
                run.gather_seconds,
                run.vpl_seconds
            ),
            (1.75, 0.25, 20.0, 200.0)
        );
        // Of an even count, the lower of the middle two.
        set_times(&mut run, &[t(4.0), t(1.0), t(3.0), t(2.0)]);
        assert_eq!((run.seconds, run.seconds_max, run.repeats), (2.0, 4.0, 4));
        set_times(&mut run, &[t(0.5)]);
        assert_eq!(
            (run.seconds, run.seconds_min, run.seconds_max),
            (0.5, 0.5, 0.5)
        );
    }

    #[test]
    fn a_csv_without_the_repeats_columns_reads_as_one_render() {
        let run = Run {
            scene: "cornell".into(),
            status: "ok".into(),
            seconds: 0.5,
            repeats: 3,
            seconds_min: 0.4,
            seconds_max: 0.7,
            ..Run::default()
        };
        // No cell of this run is quoted, so a comma parts every cell.
        let text = to_csv(std::slice::from_ref(&run));
        let rows: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
        let gone = ["repeats", "seconds_min", "seconds_max"];
        let old: String = rows
            .iter()
            .map(|row| {
                let cells: Vec<&str> = (0..row.len())
                    .filter(|&k| !gone.contains(&rows[0][k]))
                    .map(|k| row[k])
                    .collect();
                cells.join(",") + "\n"
            })
            .collect();
        let (back, bad) = from_csv(&old);
        assert_eq!(bad, 0);
        assert_eq!(
            (
                back[0].repeats,
                back[0].seconds_min,
                back[0].seconds_max,
                back[0].seconds
            ),
            (1, 0.0, 0.0, 0.5)
        );
        assert_eq!(from_csv(&text).0, vec![run]);
    }

    #[test]
    fn the_digest_sees_one_pixel_and_one_ray_count() {
        let mut image = Image::new(3, 2);
        image.pixels = (0..6).map(|k| Vec3::splat(k as f32 * 0.25)).collect();
        let rendered = Rendered {
            image,
            stats: Default::default(),
            shadow_rays_per_pixel: vec![5; 6],
            cut_size_per_pixel: None,
            groups: None,
        };
        let first = digest(&rendered);
        assert_eq!(digest(&rendered.clone()), first);
        let mut other = rendered.clone();
        other.image.pixels[4].y = f32::from_bits(other.image.pixels[4].y.to_bits() + 1);
        assert_ne!(digest(&other), first);
        let mut other = rendered.clone();
        other.shadow_rays_per_pixel[0] = 6;
        assert_ne!(digest(&other), first);
        // -0 and +0 are other bits: a sign change counts too.
        let mut other = rendered;
        other.image.pixels[0].x = -0.0;
        assert_ne!(digest(&other), first);
    }

    #[test]
    fn a_failing_render_is_a_failed_run_not_an_abort() {
        let mut brute = Image::new(2, 1);
        brute.pixels = vec![Vec3::ONE, Vec3::ONE];
        let (r, _) = measure(Run::default(), &brute, None, || {
            Err(Error::Param("boom".into()))
        });
        assert!(r.status.starts_with("failed:") && r.status.contains("boom"));
        assert_eq!(r.fails(), Some(true));
        let (r, _) = measure(Run::default(), &brute, None, || panic!("kaput"));
        assert!(r.status.contains("panicked: kaput"), "{}", r.status);
    }

    #[test]
    fn errors_count_pixels_off() {
        let mut brute = Image::new(4, 1);
        brute.pixels = vec![Vec3::ONE; 4];
        let mut image = brute.clone();
        image.pixels[0] = Vec3::splat(1.1); // 10 % off
        image.pixels[1] = Vec3::splat(1.5); // 50 % off
        let [relmse, _, off5, off20] = errors(&image, &brute);
        assert!(relmse > 0.0);
        assert_eq!((off5, off20), (0.5, 0.25));
    }
}
