//! The suite file (its format is documented in [`crate::evaluate`]): parsed, checked, and
//! reduced for `--quick`.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::ladder::{self, Rung};
use crate::error::{Error, Result};
use crate::methods::MethodKind;

/// The default relative-MSE targets against brute force.
pub const DEFAULT_TARGETS: [f64; 3] = [1e-5, 3e-6, 1e-6];
/// The default relative-MSE targets against the path-traced truth.
pub const DEFAULT_TRUTH_TARGETS: [f64; 2] = [1e-2, 3e-3];
/// The most timed renders per run a suite (or `--repeats`) may ask.
pub const MAX_REPEATS: usize = 100;
/// `repeats` if it is 1 to [`MAX_REPEATS`], else what it must be (after the name of what
/// gave it).
pub fn check_repeats(repeats: usize) -> std::result::Result<usize, String> {
    if (1..=MAX_REPEATS).contains(&repeats) {
        Ok(repeats)
    } else {
        Err(format!("must be 1 to {MAX_REPEATS}, got {repeats}"))
    }
}
/// The default samples per pixel of the path-traced truth.
pub const DEFAULT_TRUTH_SPP: u32 = 1024;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    main: Option<String>,
    #[serde(default)]
    targets: Option<Vec<f64>>,
    #[serde(default)]
    truth_targets: Option<Vec<f64>>,
    #[serde(default)]
    figure_target: Option<f64>,
    #[serde(default)]
    repeats: Option<usize>,
    #[serde(default)]
    truth: Option<TruthFile>,
    #[serde(default)]
    scene: Vec<SceneFile>,
    #[serde(default)]
    method: Vec<MethodFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TruthFile {
    #[serde(default)]
    spp: Option<u32>,
    #[serde(default)]
    enabled: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    path: PathBuf,
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    resolution: Option<[u32; 2]>,
    #[serde(default)]
    vpls: Option<usize>,
    #[serde(default)]
    spp: Option<u32>,
    #[serde(default)]
    seed: Option<u64>,
    #[serde(default)]
    max_depth: Option<u32>,
    #[serde(default)]
    clamp_distance: Option<f32>,
    #[serde(default)]
    emission_spp: Option<u32>,
    #[serde(default)]
    exposure: Option<f32>,
    #[serde(default)]
    skip: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MethodFile {
    name: String,
    #[serde(default)]
    optional: bool,
    ladder: Vec<toml::Table>,
}

/// One scene of a suite, with its per-scene settings.
#[derive(Clone, Debug)]
pub struct SceneEntry {
    /// Its name in tables, file names and the CSV (default: the file's stem).
    pub name: String,
    /// The scene file, resolved against the suite file's folder.
    pub path: PathBuf,
    /// Image size [default: the scene file's].
    pub resolution: Option<(u32, u32)>,
    /// VPL count [default: the scene file's].
    pub vpls: Option<usize>,
    /// Gather points per pixel of the reference and every run (default 1).
    pub spp: u32,
    /// Seed [default: the scene file's].
    pub seed: Option<u64>,
    /// Light-path depth [default: the scene file's].
    pub max_depth: Option<u32>,
    /// Clamping distance d_min [default: the scene file's, else derived from the view].
    pub clamp_distance: Option<f32>,
    /// Camera samples per pixel of the emitted light seen directly, for the references and
    /// every run [default: the scene file's].
    pub emission_spp: Option<u32>,
    /// Exposure of the figure's images, in stops (default 0).
    pub exposure: f32,
    /// Methods of the suite not run on this scene (default none).
    pub skip: Vec<MethodKind>,
}

/// One method of a suite with its ladder.
#[derive(Clone, Debug)]
pub struct MethodEntry {
    /// The method.
    pub kind: MethodKind,
    /// Its rungs, in the file's order.
    pub rungs: Vec<Rung>,
}

/// A parsed and checked suite.
#[derive(Clone, Debug)]
pub struct Suite {
    /// The suite file.
    pub path: PathBuf,
    /// Its name (default: the file's stem).
    pub name: String,
    /// The method whose speedup the equal-quality table gives (default sampling-recovery).
    pub main: MethodKind,
    /// Relative-MSE targets against brute force, largest first.
    pub targets: Vec<f64>,
    /// Relative-MSE targets against the path-traced truth, largest first.
    pub truth_targets: Vec<f64>,
    /// The error (against brute force) at which the figure shows each method.
    pub figure_target: f64,
    /// Timed renders per run (default 1, at most [`MAX_REPEATS`]): a run's times are its
    /// median render's.
    pub repeats: usize,
    /// Samples per pixel of the path-traced truth; `None` when it is off or this build has
    /// no `path` method.
    pub truth_spp: Option<u32>,
    /// Scenes.
    pub scenes: Vec<SceneEntry>,
    /// Methods with their ladders.
    pub methods: Vec<MethodEntry>,
    /// Things the reader of the report should know (methods skipped, truth off, `--quick`).
    pub notes: Vec<String>,
}

/// The `path` method, when this build has one.
pub fn path_method() -> Option<MethodKind> {
    "path".parse().ok()
}

fn method_kind(name: &str) -> std::result::Result<MethodKind, String> {
    name.parse::<MethodKind>()
}

impl Suite {
    /// Read and check the suite file `path`: every scene path exists, every method is known,
    /// every rung deserializes into its method's parameters and passes their range checks.
    pub fn load(path: &Path) -> Result<Suite> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(path, &text)
    }

    /// [`Suite::load`] on the text of a suite file at `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Suite> {
        let line_of = |span: Option<std::ops::Range<usize>>| {
            span.map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
        };
        let file: SuiteFile = toml::from_str(text)
            .map_err(|e| Error::scene(path, line_of(e.span()), e.message().to_string()))?;
        let err = |m: String| Error::scene(path, None, m);
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut notes = Vec::new();

        let main = match &file.main {
            Some(m) => method_kind(m).map_err(|e| err(format!("main: {e}")))?,
            None => MethodKind::SamplingRecovery,
        };
        let check_targets = |key: &str, t: Vec<f64>| -> Result<Vec<f64>> {
            if t.is_empty() || t.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
                return Err(err(format!(
                    "{key} must be a non-empty list of positive relative MSEs, got {t:?}"
                )));
            }
            let mut t = t;
            t.sort_by(|a, b| b.total_cmp(a));
            t.dedup();
            Ok(t)
        };
        let targets = check_targets(
            "targets",
            file.targets.unwrap_or_else(|| DEFAULT_TARGETS.to_vec()),
        )?;
        let truth_targets = check_targets(
            "truth_targets",
            file.truth_targets
                .unwrap_or_else(|| DEFAULT_TRUTH_TARGETS.to_vec()),
        )?;
        let figure_target = match file.figure_target {
            Some(t) if t.is_finite() && t > 0.0 => t,
            Some(t) => return Err(err(format!("figure_target must be positive, got {t}"))),
            None => targets[targets.len() / 2],
        };

        let repeats = match file.repeats {
            None => 1,
            Some(r) => check_repeats(r).map_err(|e| err(format!("repeats {e}")))?,
        };

        let truth = file.truth.unwrap_or(TruthFile {
            spp: None,
            enabled: None,
        });
        let truth_spp = match (truth.enabled.unwrap_or(true), path_method()) {
            (false, _) => {
                notes.push(
                    "the path-traced truth is off in this suite ([truth] enabled = false)".into(),
                );
                None
            }
            (true, None) => {
                notes.push(
                    "no path-traced truth: this build has no `path` method, so errors are against \
                     brute force only"
                        .into(),
                );
                None
            }
            (true, Some(_)) => {
                let spp = truth.spp.unwrap_or(DEFAULT_TRUTH_SPP);
                if spp == 0 || spp > 1024 {
                    return Err(err(format!("truth.spp must be in 1..=1024, got {spp}")));
                }
                Some(spp)
            }
        };

        if file.method.is_empty() {
            return Err(err("the suite has no [[method]]".into()));
        }
        let mut methods: Vec<MethodEntry> = Vec::new();
        let mut skipped: Vec<String> = Vec::new();
        for m in file.method {
            let kind = match method_kind(&m.name) {
                Ok(k) => k,
                Err(e) if m.optional => {
                    skipped.push(m.name.clone());
                    notes.push(format!(
                        "method '{}' skipped: this build does not have it (optional = true): {e}",
                        m.name
                    ));
                    continue;
                }
                Err(e) => return Err(err(format!("[[method]] name: {e}"))),
            };
            if methods.iter().any(|x| x.kind == kind) {
                return Err(err(format!("method '{kind}' is listed twice")));
            }
            if m.ladder.is_empty() {
                return Err(err(format!("method '{kind}': its ladder has no rung")));
            }
            let mut rungs = Vec::new();
            for (i, table) in m.ladder.into_iter().enumerate() {
                let rung = Rung::new(kind, i, table)
                    .map_err(|e| err(format!("method '{kind}', rung {}: {e}", i + 1)))?;
                if rungs.iter().any(|r: &Rung| r.label == rung.label) {
                    return Err(err(format!(
                        "method '{kind}': rung {} ({}) is listed twice",
                        i + 1,
                        rung.label
                    )));
                }
                rungs.push(rung);
            }
            methods.push(MethodEntry { kind, rungs });
        }
        if methods.is_empty() {
            return Err(err("no method of the suite exists in this build".into()));
        }

        if file.scene.is_empty() {
            return Err(err("the suite has no [[scene]]".into()));
        }
        let mut scenes: Vec<SceneEntry> = Vec::new();
        for s in file.scene {
            let scene_path = dir.join(&s.path);
            let name = s.name.clone().unwrap_or_else(|| {
                scene_path
                    .file_stem()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "scene".into())
            });
            if name.is_empty()
                || !name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(err(format!(
                    "scene name '{name}' must be ASCII letters, digits, '-' or '_' (it names files)"
                )));
            }
            if scenes.iter().any(|x| x.name == name) {
                return Err(err(format!(
                    "two scenes are named '{name}': give one a `name`"
                )));
            }
            let spp = s.spp.unwrap_or(1);
            if spp == 0 || spp > 1024 {
                return Err(err(format!(
                    "scene '{name}': spp must be in 1..=1024, got {spp}"
                )));
            }
            if let Some(c) = s.clamp_distance
                && !(c.is_finite() && c > 0.0)
            {
                return Err(err(format!(
                    "scene '{name}': clamp_distance must be positive, got {c}"
                )));
            }
            if let Some(n) = s.emission_spp
                && !crate::scene::EMISSION_SPPS.contains(n as f64)
            {
                return Err(err(format!(
                    "scene '{name}': emission_spp must be in {}, got {n}",
                    crate::scene::EMISSION_SPPS
                )));
            }
            let exposure = s.exposure.unwrap_or(0.0);
            if !(exposure.is_finite() && exposure.abs() <= crate::config::MAX_EXPOSURE) {
                return Err(err(format!(
                    "scene '{name}': exposure {exposure} out of range"
                )));
            }
            let mut skip = Vec::new();
            for m in &s.skip {
                match method_kind(m) {
                    Ok(k) => skip.push(k),
                    // A method the suite skipped as optional needs no skipping here.
                    Err(_) if skipped.contains(m) => {}
                    Err(e) => return Err(err(format!("scene '{name}': skip: {e}"))),
                }
            }
            scenes.push(SceneEntry {
                name,
                path: scene_path,
                resolution: s.resolution.map(|[w, h]| (w, h)),
                vpls: s.vpls,
                spp,
                seed: s.seed,
                max_depth: s.max_depth,
                clamp_distance: s.clamp_distance,
                emission_spp: s.emission_spp,
                exposure,
                skip,
            });
        }
        // Check the rungs against each scene's spp (md-lightcuts, say, is fine at any).
        for m in &methods {
            for r in &m.rungs {
                for s in &scenes {
                    ladder::settings(m.kind, r, s.spp)
                        .map_err(|e| err(format!("method '{}', {}: {e}", m.kind, r.label)))?;
                }
            }
        }
        let name = file.name.unwrap_or_else(|| {
            path.file_stem()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "suite".into())
        });
        Ok(Suite {
            path: path.to_path_buf(),
            name,
            main,
            targets,
            truth_targets,
            figure_target,
            repeats,
            truth_spp,
            scenes,
            methods,
            notes,
        })
    }

    /// The `--quick` version: each ladder keeps its first and last rung and its default rung;
    /// every scene's resolution is divided by 4 on each side (at least 16 pixels), its VPL
    /// count by 4 (at least 256), and the truth's samples per pixel by 4 (at least 16).
    /// `scene_file` gives a scene file's own resolution and VPL count, used where the suite
    /// gives none.
    pub fn quick(
        mut self,
        scene_file: impl Fn(&SceneEntry) -> (Option<(u32, u32)>, Option<usize>),
    ) -> Self {
        for m in &mut self.methods {
            let last = m.rungs.len() - 1;
            m.rungs = m
                .rungs
                .iter()
                .enumerate()
                .filter(|(i, r)| *i == 0 || *i == last || r.is_default)
                .map(|(_, r)| r.clone())
                .collect();
        }
        for s in &mut self.scenes {
            let (resolution, vpls) = scene_file(s);
            if let Some((w, h)) = s.resolution.or(resolution) {
                s.resolution = Some(((w / 4).max(16), (h / 4).max(16)));
            }
            s.vpls = s.vpls.or(vpls).map(|v| (v / 4).max(256));
        }
        self.truth_spp = self.truth_spp.map(|t| (t / 4).max(16));
        self.notes.push(
            "--quick: each ladder cut to its first, last and default rungs; resolution ÷ 4 per \
             side (at least 16), VPLs ÷ 4 (at least 256; the scene file's count where the suite \
             gives none), truth spp ÷ 4 (at least 16)"
                .into(),
        );
        self
    }

    /// The suite cut to the scenes named in `names` (`--scenes`), in the suite's order. A
    /// name the suite does not have is an error that lists the names it has.
    pub fn only(mut self, names: &[String]) -> Result<Self> {
        if let Some(unknown) = names
            .iter()
            .find(|n| !self.scenes.iter().any(|s| &s.name == *n))
        {
            let known: Vec<&str> = self.scenes.iter().map(|s| s.name.as_str()).collect();
            return Err(Error::Param(format!(
                "--scenes: {} has no scene '{unknown}' (its scenes: {})",
                self.path.display(),
                known.join(", ")
            )));
        }
        let all = self.scenes.len();
        self.scenes.retain(|s| names.contains(&s.name));
        let kept: Vec<&str> = self.scenes.iter().map(|s| s.name.as_str()).collect();
        self.notes.push(format!(
            "--scenes: {} of the suite's {all} scenes",
            kept.join(", ")
        ));
        Ok(self)
    }

    /// The suite with only the methods named (by [`MethodKind`] name, as in its tables), in the
    /// suite's order, and a note that says so; a name that is not one of its methods is an
    /// error listing them. The references (brute force, the truth) are rendered all the same.
    pub fn only_methods(mut self, names: &[String]) -> Result<Self> {
        if let Some(unknown) = names
            .iter()
            .find(|n| !self.methods.iter().any(|m| m.kind.name() == n.as_str()))
        {
            let known: Vec<&str> = self.methods.iter().map(|m| m.kind.name()).collect();
            return Err(Error::Param(format!(
                "--methods: {} has no method '{unknown}' (its methods: {})",
                self.path.display(),
                known.join(", ")
            )));
        }
        let all = self.methods.len();
        self.methods
            .retain(|m| names.iter().any(|n| n.as_str() == m.kind.name()));
        let kept: Vec<&str> = self.methods.iter().map(|m| m.kind.name()).collect();
        let mut note = format!(
            "--methods: {} of the suite's {all} methods",
            kept.join(", ")
        );
        if !kept.contains(&self.main.name()) {
            note += &format!(
                " (not its main method, {}: the tables give no speedups)",
                self.main.name()
            );
        }
        self.notes.push(note);
        Ok(self)
    }

    /// The methods run on `scene`, in the suite's order.
    pub fn methods_of<'a>(
        &'a self,
        scene: &'a SceneEntry,
    ) -> impl Iterator<Item = &'a MethodEntry> {
        self.methods
            .iter()
            .filter(move |m| !scene.skip.contains(&m.kind))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Suite> {
        Suite::parse(Path::new("suites/x.toml"), text)
    }

    #[test]
    fn a_minimal_suite_and_its_defaults() {
        let s = parse(
            "[[scene]]\npath = \"a.toml\"\n[[method]]\nname = \"lightcuts\"\nladder = [{ epsilon = 0.04 }, {}]\n",
        )
        .unwrap();
        assert_eq!(s.name, "x");
        assert_eq!(s.main, MethodKind::SamplingRecovery);
        assert_eq!(s.scenes[0].name, "a");
        assert_eq!(s.scenes[0].path, Path::new("suites/a.toml"));
        assert_eq!(s.methods[0].rungs.len(), 2);
        assert!(!s.methods[0].rungs[0].is_default);
        assert!(s.methods[0].rungs[1].is_default);
        assert_eq!(s.targets, DEFAULT_TARGETS.to_vec());
    }

    #[test]
    fn unknown_methods_and_parameters_are_clear_errors() {
        let e = parse(
            "[[scene]]\npath = \"a.toml\"\n[[method]]\nname = \"lightkuts\"\nladder = [{}]\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("unknown method 'lightkuts'") && e.contains("lightcuts"),
            "{e}"
        );
        let e = parse("[[scene]]\npath = \"a.toml\"\n[[method]]\nname = \"lightcuts\"\nladder = [{ epsilom = 1 }]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("epsilom") && e.contains("epsilon"), "{e}");
        let e = parse("[[scene]]\npath = \"a.toml\"\n[[method]]\nname = \"lightcuts\"\nladder = [{ epsilon = 7.0 }]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("epsilon must be in (0, 1], got 7"), "{e}");
        let e = parse("[[scene]]\npath = \"a.toml\"\nemission_spp = 0\n[[method]]\nname = \"lightcuts\"\nladder = [{}]\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("scene 'a': emission_spp must be in [1, 1024], got 0"),
            "{e}"
        );
        // An optional method this build lacks is skipped with a note.
        let s = parse(
            "[[scene]]\npath = \"a.toml\"\nskip = [\"brute\", \"no-such\"]\n[[method]]\nname = \"lightcuts\"\nladder = [{}]\n[[method]]\nname = \"no-such\"\noptional = true\nladder = [{ budget = 300 }]\n",
        )
        .unwrap();
        assert_eq!(s.methods.len(), 1);
        assert!(s.notes.iter().any(|n| n.contains("'no-such' skipped")));
    }

    #[test]
    fn only_keeps_the_named_scenes_and_names_the_unknown() {
        let text = "[[scene]]\npath = \"a.toml\"\n[[scene]]\npath = \"b.toml\"\n[[scene]]\npath = \"c.toml\"\n[[method]]\nname = \"lightcuts\"\nladder = [{}]\n";
        let s = parse(text)
            .unwrap()
            .only(&["c".into(), "a".into()])
            .unwrap();
        let names: Vec<_> = s.scenes.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["a", "c"]);
        assert!(
            s.notes
                .iter()
                .any(|n| n == "--scenes: a, c of the suite's 3 scenes")
        );
        let e = parse(text)
            .unwrap()
            .only(&["d".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("no scene 'd' (its scenes: a, b, c)"), "{e}");
    }

    #[test]
    fn only_methods_keeps_the_named_methods_and_names_the_unknown() {
        let text = "[[scene]]\npath = \"a.toml\"\n[[method]]\nname = \"lightcuts\"\nladder = [{}]\n[[method]]\nname = \"md-lightcuts\"\nladder = [{}]\n[[method]]\nname = \"sampling-recovery\"\nladder = [{}, { alpha = 0.01 }]\n";
        let s = parse(text)
            .unwrap()
            .only_methods(&["sampling-recovery".into(), "lightcuts".into()])
            .unwrap();
        let kinds: Vec<_> = s.methods.iter().map(|m| m.kind.name()).collect();
        assert_eq!(kinds, ["lightcuts", "sampling-recovery"]);
        assert_eq!(s.methods[1].rungs.len(), 2);
        assert!(
            s.notes
                .iter()
                .any(|n| n == "--methods: lightcuts, sampling-recovery of the suite's 3 methods"),
            "{:?}",
            s.notes
        );
        let s = parse(text)
            .unwrap()
            .only_methods(&["md-lightcuts".into()])
            .unwrap();
        assert!(
            s.notes
                .iter()
                .any(|n| n.contains("not its main method, sampling-recovery")),
            "{:?}",
            s.notes
        );
        let e = parse(text)
            .unwrap()
            .only_methods(&["path".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(
                "no method 'path' (its methods: lightcuts, md-lightcuts, sampling-recovery)"
            ),
            "{e}"
        );
    }

    #[test]
    fn quick_keeps_first_last_and_default_rungs() {
        let s = parse(
            "[[scene]]\npath = \"a.toml\"\nresolution = [256, 128]\nvpls = 10000\n[[method]]\nname = \"lightcuts\"\nladder = [{ epsilon = 0.08 }, { epsilon = 0.04 }, {}, { epsilon = 0.01 }, { epsilon = 0.005 }]\n",
        )
        .unwrap()
        .quick(|_| (None, None));
        let labels: Vec<_> = s.methods[0]
            .rungs
            .iter()
            .map(|r| r.label.as_str())
            .collect();
        assert_eq!(labels, ["epsilon=0.08", "defaults", "epsilon=0.005"]);
        assert_eq!(s.scenes[0].resolution, Some((64, 32)));
        assert_eq!(s.scenes[0].vpls, Some(2500));
    }
}
