//! The equal-quality table and the stability table, computed once and written as Markdown
//! (and, by [`super::html`], as HTML).

use super::frontier::{AtTarget, Point, speedup};
use super::runs::{FAIL_ERROR, FAIL_SHARE, Run};

/// The equal-quality table of one scene against one reference.
#[derive(Clone, Debug)]
pub struct EqualQuality {
    /// Scene name.
    pub scene: String,
    /// `brute` or `truth`.
    pub reference: &'static str,
    /// Method names (columns).
    pub methods: Vec<String>,
    /// The main method's column, if it is among them.
    pub main: Option<usize>,
    /// Per target error, each method's time.
    pub rows: Vec<(f64, Vec<AtTarget>)>,
}

/// The (seconds, error) points of `method` on `scene` against `reference` (seconds as
/// [`Run::cost_seconds`] counts them).
pub fn time_points(runs: &[Run], scene: &str, method: &str, reference: &str) -> Vec<Point> {
    runs.iter()
        .filter(|r| r.scene == scene && r.method == method && r.ok())
        .filter_map(|r| {
            r.relmse(reference).map(|error| Point {
                cost: r.cost_seconds(reference),
                error,
            })
        })
        .collect()
}

impl EqualQuality {
    /// The table of `scene` against `reference` for `methods` at `targets`.
    pub fn new(
        runs: &[Run],
        scene: &str,
        reference: &'static str,
        methods: &[String],
        main: &str,
        targets: &[f64],
    ) -> Self {
        let rows = targets
            .iter()
            .map(|&t| {
                let cells = methods
                    .iter()
                    .map(|m| AtTarget::of(&time_points(runs, scene, m, reference), t))
                    .collect();
                (t, cells)
            })
            .collect();
        EqualQuality {
            scene: scene.into(),
            reference,
            methods: methods.to_vec(),
            main: methods.iter().position(|m| m == main),
            rows,
        }
    }

    /// A cell's text: the time, and the main method's speedup over this method.
    pub fn cell(&self, row: usize, column: usize) -> String {
        let (_, cells) = &self.rows[row];
        let time = cells[column].cell("s");
        match self.main {
            Some(m) if m != column => match speedup(cells[m], cells[column]) {
                Some(s) => format!("{time} ({s})"),
                None => time,
            },
            _ => time,
        }
    }

    /// The reference's name in a heading.
    pub fn reference_name(&self) -> &'static str {
        match self.reference {
            "truth" => "against the path-traced truth",
            _ => "against brute force",
        }
    }

    /// As Markdown.
    pub fn markdown(&self, main: &str) -> String {
        let mut s = format!("### {} — {}\n\n", self.scene, self.reference_name());
        s += "| target relative MSE |";
        for m in &self.methods {
            s += &format!(" {m} |");
        }
        s += "\n|---|";
        s += &"---|".repeat(self.methods.len());
        s += "\n";
        for (i, (t, _)) in self.rows.iter().enumerate() {
            s += &format!("| {t:.0e} |");
            for j in 0..self.methods.len() {
                s += &format!(" {} |", self.cell(i, j));
            }
            s += "\n";
        }
        if self.main.is_some() {
            let seconds = match self.reference {
                "truth" => "Seconds of the whole render (gather points, VPLs, light tree, method)",
                _ => "Seconds of the method and its light tree",
            };
            s += &format!(
                "\n{seconds} at the target, interpolated log–log on each method's Pareto \
                 frontier (never extrapolated: `≤` where the cheapest rung is already below the \
                 target, `not reached` where no rung reaches it); in brackets {main}'s speedup \
                 over the method.\n"
            );
        }
        s
    }
}

/// A Markdown table of a row per scene and a column per method, `cell` giving each cell's text.
fn scene_table<C>(
    methods: &[String],
    rows: &[(String, Vec<C>)],
    cell: impl Fn(&C) -> String,
) -> String {
    let mut s = String::from("| scene |");
    for m in methods {
        s += &format!(" {m} |");
    }
    s += "\n|---|";
    s += &"---|".repeat(methods.len());
    s += "\n";
    for (scene, cells) in rows {
        s += &format!("| {scene} |");
        for c in cells {
            s += &format!(" {} |", cell(c));
        }
        s += "\n";
    }
    s
}

/// One cell of the stability table.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// The method has no default rung in the suite, or did not run on the scene.
    NoDefault,
    /// The run at the default setting failed.
    RunFailed(String),
    /// The share of pixels off by more than 20 % against brute force; fails above 1 %.
    Share(f64),
}

impl Verdict {
    /// Whether the method fails the scene.
    pub fn fails(&self) -> bool {
        match self {
            Verdict::NoDefault => false,
            Verdict::RunFailed(_) => true,
            Verdict::Share(s) => *s > FAIL_SHARE,
        }
    }

    /// The cell's text (Markdown marks a failure with **FAIL**).
    pub fn text(&self, markdown: bool) -> String {
        let fail = if markdown { "**FAIL** " } else { "FAIL " };
        match self {
            Verdict::NoDefault => "–".into(),
            Verdict::RunFailed(_) => format!("{fail}run failed"),
            Verdict::Share(s) if self.fails() => format!("{fail}{:.2} %", 100.0 * s),
            Verdict::Share(s) => format!("{:.2} %", 100.0 * s),
        }
    }
}

/// Per scene and method, the verdict at the method's default rung.
#[derive(Clone, Debug)]
pub struct Stability {
    /// Method names (columns).
    pub methods: Vec<String>,
    /// Scene name and one verdict per method.
    pub rows: Vec<(String, Vec<Verdict>)>,
}

impl Stability {
    /// The table of `runs` over `scenes` and `methods`.
    pub fn new(runs: &[Run], scenes: &[String], methods: &[String]) -> Self {
        let rows = scenes
            .iter()
            .map(|s| {
                let cells = methods
                    .iter()
                    .map(|m| {
                        match runs
                            .iter()
                            .find(|r| &r.scene == s && &r.method == m && r.default_rung)
                        {
                            None => Verdict::NoDefault,
                            Some(r) if !r.ok() => Verdict::RunFailed(r.status.clone()),
                            Some(r) => r.off20_brute.map_or(Verdict::NoDefault, Verdict::Share),
                        }
                    })
                    .collect();
                (s.clone(), cells)
            })
            .collect();
        Stability {
            methods: methods.to_vec(),
            rows,
        }
    }

    /// As Markdown.
    pub fn markdown(&self) -> String {
        let s = format!(
            "Share of pixels off by more than {:.0} % (relative luminance, against brute force) \
             at each method's default setting; a method **FAIL**s a scene above {:.0} %. `–`: \
             no default rung in the suite.\n\n",
            100.0 * FAIL_ERROR,
            100.0 * FAIL_SHARE
        );
        s + &scene_table(&self.methods, &self.rows, |c| c.text(true))
    }
}

/// One cell of the worst-pixels table ([`WorstPixels`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Match {
    /// The method has no default rung that ran on the scene with errors against brute force.
    NoDefault,
    /// No rung of the main method has both no more relative MSE and no larger share of pixels
    /// off by more than 20 % than the default's.
    Unmatched {
        /// The default's seconds.
        baseline: f64,
    },
    /// The main method's cheapest such rung.
    Matched {
        /// The default's seconds.
        baseline: f64,
        /// The rung's seconds.
        main: f64,
        /// The rung's share of pixels off by more than 20 %.
        share: f64,
    },
}

impl Match {
    /// The cell's text.
    pub fn text(&self) -> String {
        match *self {
            Match::NoDefault => "–".into(),
            Match::Unmatched { baseline } => format!("{baseline:.3} s → none"),
            Match::Matched {
                baseline,
                main,
                share,
            } => format!(
                "{baseline:.3} s → {main:.3} s ({:.2} %): {:.2}×",
                100.0 * share,
                baseline / main
            ),
        }
    }
}

/// Per scene, the main method against each other method's default: its cheapest rung with no
/// more relative MSE and no larger share of pixels off by more than 20 % than the default,
/// both against brute force. Measured rungs, not interpolated: equal error in time and in the
/// worst pixels (the equal-quality tables compare the error alone).
#[derive(Clone, Debug)]
pub struct WorstPixels {
    /// The main method.
    pub main: String,
    /// The other methods (columns).
    pub methods: Vec<String>,
    /// Scene name and one cell per method.
    pub rows: Vec<(String, Vec<Match>)>,
}

impl WorstPixels {
    /// The table of `runs` over `scenes`: `main` against each of `methods`.
    pub fn new(runs: &[Run], scenes: &[String], main: &str, methods: &[String]) -> Self {
        let measured = |r: &Run| Some((r.relmse_brute?, r.off20_brute?));
        let rows = scenes
            .iter()
            .map(|s| {
                let mains: Vec<(&Run, f64, f64)> = runs
                    .iter()
                    .filter(|r| &r.scene == s && r.method == main && r.ok())
                    .filter_map(|r| measured(r).map(|(e, o)| (r, e, o)))
                    .collect();
                let cells = methods
                    .iter()
                    .map(|m| {
                        let default = runs
                            .iter()
                            .find(|r| &r.scene == s && &r.method == m && r.default_rung && r.ok());
                        let Some((d, (error, share))) =
                            default.and_then(|d| measured(d).map(|x| (d, x)))
                        else {
                            return Match::NoDefault;
                        };
                        let baseline = d.cost_seconds("brute");
                        mains
                            .iter()
                            .filter(|&&(_, e, o)| e <= error && o <= share)
                            .map(|&(r, _, o)| (r.cost_seconds("brute"), o))
                            .min_by(|a, b| a.0.total_cmp(&b.0))
                            .map_or(Match::Unmatched { baseline }, |(main, share)| {
                                Match::Matched {
                                    baseline,
                                    main,
                                    share,
                                }
                            })
                    })
                    .collect();
                (s.clone(), cells)
            })
            .collect();
        WorstPixels {
            main: main.into(),
            methods: methods.to_vec(),
            rows,
        }
    }

    /// The explanation above the table.
    pub fn caption(&self) -> String {
        format!(
            "For each method's default setting, {main}'s cheapest rung with no more relative \
             MSE and no larger share of pixels off by more than {:.0} % (both against brute \
             force): the default's seconds → {main}'s (its share of such pixels) and {main}'s \
             speedup; measured rungs, not interpolated. `none`: no rung of {main}'s matches \
             both; `–`: no default rung that ran.",
            100.0 * FAIL_ERROR,
            main = self.main
        )
    }

    /// As Markdown.
    pub fn markdown(&self) -> String {
        format!("{}\n\n", self.caption()) + &scene_table(&self.methods, &self.rows, Match::text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(method: &str, seconds: f64, error: f64, default_rung: bool) -> Run {
        Run {
            scene: "s".into(),
            method: method.into(),
            status: "ok".into(),
            seconds,
            relmse_brute: Some(error),
            off20_brute: Some(error),
            default_rung,
            ..Run::default()
        }
    }

    #[test]
    fn the_table_reads_times_and_speedups_off_the_frontiers() {
        let runs = vec![
            run("main", 1.0, 1e-2, false),
            run("main", 2.0, 1e-4, true),
            run("other", 4.0, 1e-2, true),
            run("other", 8.0, 1e-3, false),
        ];
        let methods = vec!["main".to_string(), "other".to_string()];
        let t = EqualQuality::new(&runs, "s", "brute", &methods, "main", &[1e-2, 1e-3, 1e-4]);
        assert_eq!(t.cell(0, 0), "1.00 s");
        assert_eq!(t.cell(0, 1), "4.00 s (4.00×)");
        assert_eq!(t.cell(2, 1), "not reached");
        assert_eq!(t.cell(1, 1), "8.00 s (5.66×)");
        let md = t.markdown("main");
        assert!(
            md.contains("| 1e-3 |") && md.contains("not reached"),
            "{md}"
        );
        let s = Stability::new(&runs, &["s".into()], &methods);
        assert_eq!(
            s.rows[0].1,
            vec![Verdict::Share(1e-4), Verdict::Share(1e-2)]
        );
        assert!(!s.rows[0].1[1].fails(), "exactly 1 % is not more than 1 %");
        let failing = vec![run("main", 1.0, 0.05, true)];
        let s = Stability::new(&failing, &["s".into()], &["main".into()]);
        assert!(s.markdown().contains("**FAIL** 5.00 %"));
    }

    #[test]
    fn the_main_method_must_match_error_and_worst_pixels_both() {
        let run = |method: &str, seconds: f64, error: f64, share: f64, default_rung: bool| Run {
            scene: "s".into(),
            method: method.into(),
            status: "ok".into(),
            seconds,
            relmse_brute: Some(error),
            off20_brute: Some(share),
            default_rung,
            ..Run::default()
        };
        let runs = vec![
            // The cheapest rung has the error but too many bad pixels; the next has both.
            run("main", 1.0, 1e-4, 0.05, false),
            run("main", 2.0, 1e-4, 0.001, false),
            run("main", 3.0, 1e-5, 0.0, true),
            run("other", 4.0, 1e-3, 0.002, true),
            run("other", 1.0, 1e-2, 0.0, false),
            // No bad pixel and less error than any rung of main's.
            run("exact", 9.0, 1e-6, 0.0, true),
            // No default rung.
            run("path", 1.0, 1e-1, 0.5, false),
        ];
        let methods: Vec<String> = ["other", "exact", "path"].map(String::from).to_vec();
        let t = WorstPixels::new(&runs, &["s".into()], "main", &methods);
        assert_eq!(
            t.rows[0].1,
            vec![
                Match::Matched {
                    baseline: 4.0,
                    main: 2.0,
                    share: 0.001
                },
                Match::Unmatched { baseline: 9.0 },
                Match::NoDefault,
            ]
        );
        let md = t.markdown();
        assert!(
            md.contains("| s | 4.000 s → 2.000 s (0.10 %): 2.00× | 9.000 s → none | – |"),
            "{md}"
        );
        // A failed run of the main method does not count.
        let mut failed = runs.clone();
        failed[1].status = "failed: out of memory".into();
        let t = WorstPixels::new(&failed, &["s".into()], "main", &methods);
        assert_eq!(
            t.rows[0].1[0],
            Match::Matched {
                baseline: 4.0,
                main: 3.0,
                share: 0.0
            }
        );
    }
}
