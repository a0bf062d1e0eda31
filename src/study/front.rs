//! A study's results: its rows, the aggregate of each objective, and the front of the
//! runs no other run beats on every objective.

use super::design::StudyError;
use crate::flight::FlightReport;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// The run's index in the study.
    pub index: usize,
    /// Its parameter values by path.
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    /// Runs by outcome.
    pub outcomes: BTreeMap<String, usize>,
    /// Per objective, over the completed runs.
    pub objectives: Vec<ObjectiveStats>,
}

impl Aggregate {
    /// The aggregate of `rows`.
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
                        v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)]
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

/// One point of a front: a run (or, over seeds, a parameter point) and its objectives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrontPoint {
    /// The run (for a Monte Carlo study, the point's first run).
    pub index: usize,
    /// Its parameters (the seed left out over seeds).
    pub parameters: BTreeMap<String, Value>,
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
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Front {
    /// The points, by index.
    pub items: Vec<FrontPoint>,
}

fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x <= y) && a.iter().zip(b).any(|(x, y)| x < y)
}

impl Front {
    /// The front of `rows`: over the runs whose outcome is `completed`; with several
    /// seeds per point (`point_of` maps a run to its point, `seed_path` names the seed
    /// parameter), over each point's mean, a point counting only when every one of its
    /// runs completed.
    pub fn of(
        rows: &[RunRow],
        objectives: &[Objective],
        point_of: impl Fn(usize) -> usize,
        seed_path: Option<&str>,
    ) -> Front {
        // (costs per run) grouped by point
        let mut groups: BTreeMap<usize, (Vec<&RunRow>, bool)> = BTreeMap::new();
        for r in rows {
            let g = groups
                .entry(point_of(r.index))
                .or_insert((Vec::new(), true));
            g.0.push(r);
            g.1 &= r.outcome == "completed";
        }
        let mut candidates: Vec<(Vec<f64>, FrontPoint)> = Vec::new();
        for (runs, all_completed) in groups.values() {
            if !all_completed {
                continue;
            }
            let reports: Vec<Value> = runs
                .iter()
                .filter_map(|r| serde_json::to_value(&r.report).ok())
                .collect();
            let mut costs = Vec::new();
            let mut shown = BTreeMap::new();
            let mut spread = BTreeMap::new();
            let mut complete = true;
            for o in objectives {
                let c: Vec<f64> = reports.iter().filter_map(|r| o.cost(r)).collect();
                if c.len() != reports.len() || c.is_empty() {
                    complete = false;
                    break;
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
            if !complete {
                continue;
            }
            let first = runs[0];
            let mut parameters = first.parameters.clone();
            if runs.len() > 1
                && let Some(p) = seed_path
            {
                parameters.remove(p);
            }
            candidates.push((
                costs,
                FrontPoint {
                    index: first.index,
                    parameters,
                    objectives: shown,
                    spread,
                    seeds: runs.len(),
                },
            ));
        }
        let mut items: Vec<FrontPoint> = candidates
            .iter()
            .filter(|(c, _)| !candidates.iter().any(|(d, _)| dominates(d, c)))
            .map(|(_, p)| p.clone())
            .collect();
        items.sort_by_key(|p| p.index);
        Front { items }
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
