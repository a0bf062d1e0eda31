//! A study's results: its rows, the aggregate of each objective, and the front of the
//! runs no other run beats on every objective.

use super::design::StudyError;
use crate::flight::FlightReport;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use utoipa::ToSchema;

/// The report's numeric fields an objective may name. Fields a flight only has with a
/// feature (a world's clearance, a battery's energy) count only for runs that have them.
pub const REPORT_METRICS: &[&str] = &[
    "distance_flown_m",
    "planned_distance_m",
    "flight_time_s",
    "average_speed_mps",
    "position_rms_error_m",
    "position_max_error_m",
    "waypoint_max_miss_m",
    "final_position_error_m",
    "saturated_fraction",
    "envelope_excess_m",
    "sim_time_s",
    "trajectory_duration_s",
    "physics_steps",
    "control_steps",
    "saturated_steps",
    "frames",
    "waypoints_kept",
    "max_speed_mps",
    "max_tilt_deg",
    "peak_thrust_n",
    "planned_peak_thrust_n",
    "min_clearance_m",
    "energy_used_j",
    "battery_soc_end",
    "battery_min_voltage_v",
    "wind_mean_mps",
    "time_stretch",
    "time_scaling_active_fraction",
    "replans",
];

/// A report field to minimise, or to maximise.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Objective {
    /// The report field.
    pub name: String,
    /// Larger is better (given as `-name`).
    pub maximise: bool,
}

impl Objective {
    /// Parses `name` or `-name`; the field must be one of [`REPORT_METRICS`].
    pub fn parse_all(names: &[String]) -> Result<Vec<Objective>, StudyError> {
        if names.is_empty() {
            return Err(StudyError {
                field: "objectives".into(),
                message: "must name at least one report field".into(),
                run: None,
            });
        }
        names
            .iter()
            .enumerate()
            .map(|(i, n)| {
                let (name, maximise) = match n.strip_prefix('-') {
                    Some(rest) => (rest, true),
                    None => (n.as_str(), false),
                };
                if REPORT_METRICS.contains(&name) {
                    Ok(Objective {
                        name: name.to_string(),
                        maximise,
                    })
                } else {
                    Err(StudyError {
                        field: format!("objectives[{i}]"),
                        message: format!(
                            "{name:?} is not a numeric report field; one of {}",
                            REPORT_METRICS.join(", ")
                        ),
                        run: None,
                    })
                }
            })
            .collect()
    }

    /// Its value in a report (as JSON), oriented so that smaller is better.
    pub fn cost(&self, report: &Value) -> Option<f64> {
        let v = report.get(&self.name)?.as_f64()?;
        Some(if self.maximise { -v } else { v })
    }
}

/// One run of a study: its parameters and what came of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RunRow {
    /// The run's index in the study.
    pub index: usize,
    /// Its parameter values by path.
    #[schema(value_type = Object)]
    pub parameters: BTreeMap<String, Value>,
    /// The report's outcome, or `error` when the flight could not be planned.
    pub outcome: String,
    /// The flight's report.
    pub report: Option<FlightReport>,
    /// Why the run could not be flown, when it could not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Statistics of one objective over the completed runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ObjectiveStats {
    /// The report field.
    pub name: String,
    /// Runs it was taken over.
    pub count: usize,
    /// Smallest value.
    pub min: f64,
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest value.
    pub max: f64,
}

/// A study's aggregate: outcome counts and each objective's statistics.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Aggregate {
    /// Runs by outcome.
    pub outcomes: BTreeMap<String, usize>,
    /// Per objective, over the completed runs.
    pub objectives: Vec<ObjectiveStats>,
}

impl Aggregate {
    /// The exact aggregate of `rows` (every value kept and sorted).
    pub fn of(rows: &[RunRow], objectives: &[Objective]) -> Aggregate {
        let mut outcomes = BTreeMap::new();
        for r in rows {
            *outcomes.entry(r.outcome.clone()).or_insert(0) += 1;
        }
        let reports: Vec<Value> = rows
            .iter()
            .filter(|r| r.outcome == "completed")
            .filter_map(|r| serde_json::to_value(&r.report).ok())
            .collect();
        let objectives = objectives
            .iter()
            .map(|o| {
                let mut v: Vec<f64> = reports
                    .iter()
                    .filter_map(|r| r.get(&o.name).and_then(Value::as_f64))
                    .collect();
                v.sort_by(f64::total_cmp);
                let at = |q: f64| {
                    if v.is_empty() {
                        0.0
                    } else {
                        v[rank(q, v.len())]
                    }
                };
                ObjectiveStats {
                    name: o.name.clone(),
                    count: v.len(),
                    min: at(0.0),
                    median: at(0.5),
                    p95: at(0.95),
                    max: at(1.0),
                }
            })
            .collect();
        Aggregate {
            outcomes,
            objectives,
        }
    }
}

/// The index of quantile `q` among `n` sorted values.
fn rank(q: f64, n: usize) -> usize {
    ((q * (n - 1) as f64).round() as usize).min(n - 1)
}

/// Relative accuracy of [`Sketch`]'s quantiles.
pub const SKETCH_RELATIVE_ACCURACY: f64 = 0.005;

/// A quantile sketch of bounded size: values counted in logarithmic buckets, each
/// [`SKETCH_RELATIVE_ACCURACY`] wide on either side of its centre, so a quantile is
/// known to that relative accuracy whatever the number of values, and memory grows only
/// with the logarithm of the values' range. (The idea of DDSketch, Masson, Rim and Lee,
/// VLDB 2019.) The smallest and largest values are exact.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sketch {
    positive: BTreeMap<i32, u64>,
    negative: BTreeMap<i32, u64>,
    zeros: u64,
    count: u64,
    min: f64,
    max: f64,
}

/// Values this close to zero are counted as zero.
const SKETCH_ZERO: f64 = 1e-300;

fn gamma_ln() -> f64 {
    let a = SKETCH_RELATIVE_ACCURACY;
    ((1.0 + a) / (1.0 - a)).ln()
}

impl Sketch {
    /// Count one value (non-finite values are ignored).
    pub fn add(&mut self, x: f64) {
        if !x.is_finite() {
            return;
        }
        if self.count == 0 {
            (self.min, self.max) = (x, x);
        } else {
            self.min = self.min.min(x);
            self.max = self.max.max(x);
        }
        self.count += 1;
        let bucket = |v: f64| (v.ln() / gamma_ln()).ceil() as i32;
        if x > SKETCH_ZERO {
            *self.positive.entry(bucket(x)).or_insert(0) += 1;
        } else if x < -SKETCH_ZERO {
            *self.negative.entry(bucket(-x)).or_insert(0) += 1;
        } else {
            self.zeros += 1;
        }
    }

    /// Values counted.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The value at quantile `q` (0 without values), within the relative accuracy.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let want = rank(q, self.count as usize) as u64;
        if want == 0 {
            return self.min;
        }
        if want + 1 == self.count {
            return self.max;
        }
        let g = gamma_ln().exp();
        let centre = |k: i32| 2.0 * g.powi(k) / (g + 1.0);
        let mut seen = 0u64;
        for (k, n) in self.negative.iter().rev() {
            seen += n;
            if seen > want {
                return (-centre(*k)).clamp(self.min, self.max);
            }
        }
        seen += self.zeros;
        if seen > want {
            return 0.0;
        }
        for (k, n) in &self.positive {
            seen += n;
            if seen > want {
                return centre(*k).clamp(self.min, self.max);
            }
        }
        self.max
    }
}

/// An aggregate built one run at a time, in memory that does not grow with the runs:
/// outcome counts are exact, and each objective's median and 95th percentile come from
/// a [`Sketch`] (the minimum and maximum are exact).
#[derive(Clone, Debug, PartialEq)]
pub struct AggregateBuilder {
    objectives: Vec<Objective>,
    outcomes: BTreeMap<String, usize>,
    sketches: Vec<Sketch>,
}

impl AggregateBuilder {
    /// An empty aggregate of these objectives.
    pub fn new(objectives: &[Objective]) -> Self {
        AggregateBuilder {
            objectives: objectives.to_vec(),
            outcomes: BTreeMap::new(),
            sketches: vec![Sketch::default(); objectives.len()],
        }
    }

    /// Count a run (its report as JSON, when it has one).
    pub fn add(&mut self, outcome: &str, report: Option<&Value>) {
        *self.outcomes.entry(outcome.to_string()).or_insert(0) += 1;
        if outcome != "completed" {
            return;
        }
        let Some(report) = report else { return };
        for (o, s) in self.objectives.iter().zip(&mut self.sketches) {
            if let Some(v) = report.get(&o.name).and_then(Value::as_f64) {
                s.add(v);
            }
        }
    }

    /// The aggregate so far.
    pub fn aggregate(&self) -> Aggregate {
        Aggregate {
            outcomes: self.outcomes.clone(),
            objectives: self
                .objectives
                .iter()
                .zip(&self.sketches)
                .map(|(o, s)| ObjectiveStats {
                    name: o.name.clone(),
                    count: s.count() as usize,
                    min: s.quantile(0.0),
                    median: s.quantile(0.5),
                    p95: s.quantile(0.95),
                    max: s.quantile(1.0),
                })
                .collect(),
        }
    }
}

/// One point of a front: a run (or, over seeds, a parameter point) and its objectives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FrontPoint {
    /// The run (for a Monte Carlo study, the point's first run).
    pub index: usize,
    /// Its parameters (the seed left out over seeds).
    #[schema(value_type = Object)]
    pub parameters: BTreeMap<String, Value>,
    /// Its outcome (`completed`: only completed runs make a front).
    pub outcome: String,
    /// The run's report (for a Monte Carlo study, the point's first run's).
    pub report: Option<FlightReport>,
    /// Objective values as reported (mean over the point's seeds).
    pub objectives: BTreeMap<String, f64>,
    /// Their standard deviation over the seeds (empty for one seed).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub spread: BTreeMap<String, f64>,
    /// Seeds the point was flown over.
    pub seeds: usize,
}

/// The non-dominated set: no other point is at least as good on every objective and
/// better on one.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Front {
    /// The points, by index.
    pub items: Vec<FrontPoint>,
}

fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x <= y) && a.iter().zip(b).any(|(x, y)| x < y)
}

impl Front {
    /// The front of `rows`: over the runs whose outcome is `completed`; with
    /// `seeds` runs per point (consecutive indices, the seed parameter at `seed_path`),
    /// over each point's mean, a point counting only when every one of its runs
    /// completed.
    pub fn of(
        rows: &[RunRow],
        objectives: &[Objective],
        seeds: usize,
        seed_path: Option<&str>,
    ) -> Front {
        let mut b = FrontBuilder::new(objectives, seeds, seed_path);
        for r in rows {
            b.add(r.clone());
        }
        b.finish()
    }
}

/// A front built one run at a time. A point's runs are held until all its seeds are
/// in, then the point joins the front or is dropped: memory holds the front and the
/// points still open, not the runs.
#[derive(Clone, Debug)]
pub struct FrontBuilder {
    objectives: Vec<Objective>,
    seeds: usize,
    seed_path: Option<String>,
    open: BTreeMap<usize, Vec<RunRow>>,
    items: Vec<(Vec<f64>, FrontPoint)>,
}

impl FrontBuilder {
    /// An empty front of `objectives`, over points of `seeds` consecutive runs.
    pub fn new(objectives: &[Objective], seeds: usize, seed_path: Option<&str>) -> Self {
        FrontBuilder {
            objectives: objectives.to_vec(),
            seeds: seeds.max(1),
            seed_path: seed_path.map(str::to_string),
            open: BTreeMap::new(),
            items: Vec::new(),
        }
    }

    /// Add a run; its point closes when its last seed is in.
    pub fn add(&mut self, row: RunRow) {
        let point = row.index / self.seeds;
        let runs = self.open.entry(point).or_default();
        runs.push(row);
        if runs.len() >= self.seeds
            && let Some(runs) = self.open.remove(&point)
        {
            self.close(runs);
        }
    }

    /// Points waiting for more of their seeds.
    pub fn open_points(&self) -> usize {
        self.open.len()
    }

    fn close(&mut self, mut runs: Vec<RunRow>) {
        if runs.iter().any(|r| r.outcome != "completed") {
            return;
        }
        runs.sort_by_key(|r| r.index);
        let reports: Vec<Value> = runs
            .iter()
            .filter_map(|r| serde_json::to_value(&r.report).ok())
            .collect();
        let mut costs = Vec::new();
        let mut shown = BTreeMap::new();
        let mut spread = BTreeMap::new();
        for o in &self.objectives {
            let c: Vec<f64> = reports.iter().filter_map(|r| o.cost(r)).collect();
            if c.len() != reports.len() || c.is_empty() {
                return;
            }
            let n = c.len() as f64;
            let mean = c.iter().sum::<f64>() / n;
            costs.push(mean);
            shown.insert(o.name.clone(), if o.maximise { -mean } else { mean });
            if c.len() > 1 {
                let var = c.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
                spread.insert(o.name.clone(), var.sqrt());
            }
        }
        if self.items.iter().any(|(d, _)| dominates(d, &costs)) {
            return;
        }
        self.items.retain(|(d, _)| !dominates(&costs, d));
        let seeds = runs.len();
        let first = runs.swap_remove(0);
        let mut parameters = first.parameters;
        if seeds > 1
            && let Some(p) = &self.seed_path
        {
            parameters.remove(p);
        }
        self.items.push((
            costs,
            FrontPoint {
                index: first.index,
                parameters,
                outcome: first.outcome,
                report: first.report,
                objectives: shown,
                spread,
                seeds,
            },
        ));
    }

    /// The front of the points closed so far, by index.
    pub fn front(&self) -> Front {
        let mut items: Vec<FrontPoint> = self.items.iter().map(|(_, p)| p.clone()).collect();
        items.sort_by_key(|p| p.index);
        Front { items }
    }

    /// Close the points still open (with the seeds they have) and return the front.
    pub fn finish(mut self) -> Front {
        let open = std::mem::take(&mut self.open);
        for runs in open.into_values() {
            self.close(runs);
        }
        self.front()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objectives_parse_and_orient() {
        let o = Objective::parse_all(&["flight_time_s".into(), "-min_clearance_m".into()]).unwrap();
        assert!(!o[0].maximise && o[1].maximise);
        let r = serde_json::json!({"flight_time_s": 3.0, "min_clearance_m": 0.4});
        assert_eq!((o[0].cost(&r), o[1].cost(&r)), (Some(3.0), Some(-0.4)));
        assert!(Objective::parse_all(&[]).is_err());
        assert_eq!(
            Objective::parse_all(&["outcome".into()]).unwrap_err().field,
            "objectives[0]"
        );
    }

    #[test]
    fn domination_is_strict_somewhere() {
        assert!(dominates(&[1.0, 2.0], &[1.0, 3.0]));
        assert!(!dominates(&[1.0, 2.0], &[1.0, 2.0]));
        assert!(!dominates(&[0.0, 3.0], &[1.0, 2.0]));
    }
}
