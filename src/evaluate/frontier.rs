//! Pareto frontiers of (cost, error) points and the cost of a target error read off them:
//! interpolated log–log between the two frontier points around the target, never
//! extrapolated.

/// One run as a point: its cost (seconds, or shadow rays per pixel) and its error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Seconds or rays; positive.
    pub cost: f64,
    /// Relative MSE; positive.
    pub error: f64,
}

/// The indices of the points on the Pareto frontier of `points` (no other point is at most as
/// costly and at most as wrong, and better in one), cheapest first, so errors strictly fall.
/// Points with a cost or error that is not positive and finite (a zero error cannot be drawn
/// on a log axis) are left out.
pub fn frontier(points: &[Point]) -> Vec<usize> {
    let ok = |p: &Point| p.cost.is_finite() && p.cost > 0.0 && p.error.is_finite() && p.error > 0.0;
    let mut order: Vec<usize> = (0..points.len()).filter(|&i| ok(&points[i])).collect();
    order.sort_by(|&a, &b| {
        points[a]
            .cost
            .total_cmp(&points[b].cost)
            .then(points[a].error.total_cmp(&points[b].error))
    });
    let mut out = Vec::new();
    let mut best = f64::INFINITY;
    for i in order {
        if points[i].error < best {
            best = points[i].error;
            out.push(i);
        }
    }
    out
}

/// The cost at which a method reaches a target error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AtTarget {
    /// Interpolated log–log between two frontier points (or exactly a frontier point).
    Cost(f64),
    /// Even the cheapest frontier point is below the target: the cost is at most that point's
    /// (the ladder does not reach up to the target error, and we do not extrapolate).
    AtMost(f64),
    /// No point reaches the target.
    NotReached,
    /// No usable point at all.
    NoData,
}

impl AtTarget {
    /// The cost for `target` on the frontier of `points`.
    pub fn of(points: &[Point], target: f64) -> AtTarget {
        let f: Vec<Point> = frontier(points).iter().map(|&i| points[i]).collect();
        let (Some(first), Some(last)) = (f.first(), f.last()) else {
            return AtTarget::NoData;
        };
        if last.error > target {
            return AtTarget::NotReached;
        }
        if first.error == target {
            return AtTarget::Cost(first.cost);
        }
        if first.error < target {
            return AtTarget::AtMost(first.cost);
        }
        for w in f.windows(2) {
            let (a, b) = (w[0], w[1]);
            if a.error > target && target >= b.error {
                let u = (target.ln() - a.error.ln()) / (b.error.ln() - a.error.ln());
                return AtTarget::Cost((a.cost.ln() + u * (b.cost.ln() - a.cost.ln())).exp());
            }
        }
        unreachable!("the frontier's errors fall from above the target to at most it")
    }

    /// As a table cell: `1.23 s`, `≤ 0.5 s`, `not reached`, `–`.
    pub fn cell(self, unit: &str) -> String {
        match self {
            AtTarget::Cost(c) => format!("{} {unit}", short(c)),
            AtTarget::AtMost(c) => format!("≤ {} {unit}", short(c)),
            AtTarget::NotReached => "not reached".into(),
            AtTarget::NoData => "–".into(),
        }
    }
}

/// A number to three significant digits.
pub fn short(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (2 - x.abs().log10().floor() as i32).max(0) as usize;
    if x.abs() >= 1e5 || x.abs() < 1e-3 {
        format!("{x:.2e}")
    } else {
        format!("{x:.digits$}")
    }
}

/// The main method's speedup over another at one target, `other / main`, or a bound on it;
/// `None` where either does not reach the target or both are bounds.
pub fn speedup(main: AtTarget, other: AtTarget) -> Option<String> {
    use AtTarget::*;
    match (main, other) {
        (Cost(m), Cost(o)) => Some(format!("{}×", short(o / m))),
        (AtMost(m), Cost(o)) => Some(format!("≥ {}×", short(o / m))),
        (Cost(m), AtMost(o)) => Some(format!("≤ {}×", short(o / m))),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(v: &[(f64, f64)]) -> Vec<Point> {
        v.iter()
            .map(|&(cost, error)| Point { cost, error })
            .collect()
    }

    #[test]
    fn interpolation_is_log_log_between_frontier_points() {
        // error = 1e-2 / cost²: a straight line in log–log.
        let p = points(&[(1.0, 1e-2), (10.0, 1e-4), (100.0, 1e-6)]);
        match AtTarget::of(&p, 1e-3) {
            AtTarget::Cost(c) => assert!((c - 10f64.sqrt()).abs() < 1e-9, "{c}"),
            other => panic!("{other:?}"),
        }
        for (target, cost) in [(1e-4, 10.0), (1e-6, 100.0), (1e-2, 1.0)] {
            match AtTarget::of(&p, target) {
                AtTarget::Cost(c) => assert!((c - cost).abs() < 1e-9 * cost, "{c}"),
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn a_method_that_never_reaches_the_target_is_not_reached() {
        let p = points(&[(1.0, 1e-2), (10.0, 5e-3), (100.0, 2e-3)]);
        assert_eq!(AtTarget::of(&p, 1e-3), AtTarget::NotReached);
        assert_eq!(AtTarget::of(&p, 1e-3).cell("s"), "not reached");
        // Never extrapolated above the ladder either: a bound.
        assert_eq!(AtTarget::of(&p, 0.1), AtTarget::AtMost(1.0));
        assert_eq!(AtTarget::of(&[], 0.1), AtTarget::NoData);
        assert_eq!(speedup(AtTarget::Cost(1.0), AtTarget::NotReached), None);
        assert_eq!(
            speedup(AtTarget::Cost(2.0), AtTarget::Cost(6.0)).as_deref(),
            Some("3.00×")
        );
        assert_eq!(
            speedup(AtTarget::AtMost(2.0), AtTarget::Cost(6.0)).as_deref(),
            Some("≥ 3.00×")
        );
    }

    #[test]
    fn a_non_monotone_ladder_uses_its_frontier() {
        // The third rung costs more than the second and is worse: off the frontier, and
        // interpolation between rungs 2 and 4 must not pass through it.
        let p = points(&[(1.0, 1e-2), (2.0, 1e-3), (4.0, 5e-3), (8.0, 1e-5)]);
        assert_eq!(frontier(&p), vec![0, 1, 3]);
        match AtTarget::of(&p, 1e-4) {
            AtTarget::Cost(c) => assert!((c - 4.0).abs() < 1e-9, "{c}"), // halfway in log
            other => panic!("{other:?}"),
        }
        // Zero errors (brute force against itself) and zero costs are left out.
        let q = points(&[(1.0, 0.0), (0.0, 1e-3), (3.0, 1e-3)]);
        assert_eq!(frontier(&q), vec![2]);
        // Same cost, two errors: only the better one.
        let r = points(&[(1.0, 1e-2), (1.0, 1e-3)]);
        assert_eq!(frontier(&r), vec![1]);
    }
}
