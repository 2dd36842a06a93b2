//! The thesis's reference numbers, in one place: the results of tests T1–T9
//! in "Sonar Based Autonomous Aquaculture Net Cage Inspection", Section 6.2
//! (Tables 6.4–6.7, and the text of Section 6.2.2 where the tables give
//! none), and this project's beyond-thesis goals. `compare`, the report, the
//! mission summary of the command line and the mission tests read them here;
//! the README's table is the output of `netinspect compare`.

use netinspect_launcher::metrics::Metrics;

/// A metric the thesis reports, or a goal is set on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// RMSE of the measured (corrected) distance d, m (Table 6.7).
    DRmse,
    /// RMSE of the actual distance d_actual (Eq. 6.11), m (Tables 6.4, 6.6, 6.7).
    DActualRmse,
    /// Steady-state error of d_actual, m (Table 6.5).
    DActualSteadyState,
    /// RMSE of the yaw reference error ψ_d − ψ_ideal (Eq. 6.10), degrees (Table 6.4).
    YawRefErrorRmse,
    /// RMSE of the surge velocity u, m/s (Table 6.6).
    SurgeRmse,
    /// RMSE of the sway velocity v, m/s (Table 6.6).
    SwayRmse,
    /// Laps completed (a goal only; the thesis gives no number).
    LapsCompleted,
}

impl Metric {
    /// The metrics the thesis gives numbers for, in the order of the tables.
    pub const THESIS: [Metric; 6] = [
        Metric::DRmse,
        Metric::DActualRmse,
        Metric::DActualSteadyState,
        Metric::YawRefErrorRmse,
        Metric::SurgeRmse,
        Metric::SwayRmse,
    ];

    /// Its key in `metrics.json` (the field of [`Metrics`]).
    pub fn key(self) -> &'static str {
        match self {
            Metric::DRmse => "d_rmse_m",
            Metric::DActualRmse => "d_actual_rmse_m",
            Metric::DActualSteadyState => "d_actual_steady_state_m",
            Metric::YawRefErrorRmse => "yaw_ref_error_rmse_deg",
            Metric::SurgeRmse => "surge_rmse_mps",
            Metric::SwayRmse => "sway_rmse_mps",
            Metric::LapsCompleted => "laps_completed",
        }
    }

    /// A run's value; a value that is not finite is none (as in JSON).
    pub fn of(self, m: &Metrics) -> Option<f64> {
        let v = match self {
            Metric::DRmse => m.d_rmse_m,
            Metric::DActualRmse => m.d_actual_rmse_m,
            Metric::DActualSteadyState => m.d_actual_steady_state_m,
            Metric::YawRefErrorRmse => m.yaw_ref_error_rmse_deg,
            Metric::SurgeRmse => m.surge_rmse_mps,
            Metric::SwayRmse => m.sway_rmse_mps,
            Metric::LapsCompleted => Some(f64::from(m.laps_completed)),
        };
        v.filter(|x| x.is_finite())
    }

    /// The thesis's value for a test; none where it gives none.
    pub fn thesis(self, test: &str) -> Option<f64> {
        reference(test)?.get(self)
    }
}

/// The thesis's results for one test (none where it gives none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// The test, `T1`…`T9`.
    pub test: &'static str,
    /// Table 6.7.
    pub d_rmse_m: Option<f64>,
    /// Table 6.7 (the same numbers in Tables 6.4 and 6.6).
    pub d_actual_rmse_m: Option<f64>,
    /// Table 6.5 for T1–T6; the text of Section 6.2.2 for T7 (0.06 m), T8
    /// (0.08 m) and T9 (0.07 m).
    pub d_actual_steady_state_m: Option<f64>,
    /// Table 6.4 for T1–T6; the text of Section 6.2.2 for T7 (3°).
    pub yaw_ref_error_rmse_deg: Option<f64>,
    /// Table 6.6.
    pub surge_rmse_mps: Option<f64>,
    /// Table 6.6.
    pub sway_rmse_mps: Option<f64>,
}

impl Reference {
    /// The thesis's value of a metric; none where it gives none.
    pub fn get(&self, metric: Metric) -> Option<f64> {
        match metric {
            Metric::DRmse => self.d_rmse_m,
            Metric::DActualRmse => self.d_actual_rmse_m,
            Metric::DActualSteadyState => self.d_actual_steady_state_m,
            Metric::YawRefErrorRmse => self.yaw_ref_error_rmse_deg,
            Metric::SurgeRmse => self.surge_rmse_mps,
            Metric::SwayRmse => self.sway_rmse_mps,
            Metric::LapsCompleted => None,
        }
    }

    /// The metrics the thesis gives a number for, with the number.
    pub fn given(&self) -> impl Iterator<Item = (Metric, f64)> + '_ {
        Metric::THESIS
            .into_iter()
            .filter_map(|m| self.get(m).map(|v| (m, v)))
    }
}

const fn test(
    test: &'static str,
    [d, d_actual, steady, yaw, surge, sway]: [Option<f64>; 6],
) -> Reference {
    Reference {
        test,
        d_rmse_m: d,
        d_actual_rmse_m: d_actual,
        d_actual_steady_state_m: steady,
        yaw_ref_error_rmse_deg: yaw,
        surge_rmse_mps: surge,
        sway_rmse_mps: sway,
    }
}

/// Tests T1–T9 of the thesis: d RMSE, d_actual RMSE, d_actual steady state,
/// yaw reference RMSE, surge RMSE, sway RMSE.
#[rustfmt::skip]
pub const REFERENCES: [Reference; 9] = [
    //        d      d_actual    steady      yaw         surge       sway
    test("T1", [Some(0.85), Some(0.79), Some(0.03), Some(1.96), None,       None]),
    test("T2", [Some(0.89), Some(0.83), Some(0.04), Some(2.21), None,       None]),
    test("T3", [Some(1.35), Some(1.25), Some(0.09), Some(2.50), None,       None]),
    test("T4", [Some(0.41), Some(0.36), Some(0.04), Some(1.60), None,       None]),
    test("T5", [Some(0.62), Some(0.55), Some(0.05), Some(1.13), None,       None]),
    test("T6", [Some(0.65), Some(0.57), Some(0.08), Some(1.76), None,       None]),
    test("T7", [Some(0.48), Some(0.45), Some(0.06), Some(3.0),  None,       None]),
    test("T8", [Some(0.63), Some(0.55), Some(0.08), None,       Some(0.02), Some(0.04)]),
    test("T9", [Some(0.61), Some(0.54), Some(0.07), None,       Some(0.02), Some(0.03)]),
];

/// The thesis tests, T1…T9.
pub const TESTS: [&str; 9] = ["T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8", "T9"];

/// The realistic scenarios (issue 15): the thesis's tests in a sea that
/// fights back, and the commercial pen. `compare` lists them without thesis
/// numbers.
pub const REALISTIC: [&str; 4] = ["R1", "R2", "R3", "pen50"];

/// The thesis's results for a test (`None` for a scenario it has none for,
/// e.g. `steps`, `smoke`).
pub fn reference(test: &str) -> Option<&'static Reference> {
    REFERENCES.iter().find(|r| r.test == test)
}

/// Goal beyond the thesis: yaw reference error RMSE in T1–T6, degrees.
pub const YAW_REF_GOAL_DEG: f64 = 1.0;
/// Goal beyond the thesis: d_actual steady-state error in T1–T6, m.
pub const STEADY_STATE_GOAL_M: f64 = 0.03;
/// Goal beyond the thesis: sway RMSE in T8 (with current), m/s.
pub const T8_SWAY_GOAL_MPS: f64 = 0.02;
/// Goal beyond the thesis: laps of T7 (four depths).
pub const T7_LAPS_GOAL: u32 = 4;

/// One beyond-thesis goal.
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    /// What it says.
    pub text: String,
    /// The test it is about.
    pub test: &'static str,
    /// The metric.
    pub metric: Metric,
    /// The limit.
    pub limit: f64,
    /// True: reached at or above the limit; false: at or below.
    pub at_least: bool,
}

impl Goal {
    /// Whether a value reaches it.
    pub fn reached_by(&self, value: f64) -> bool {
        if self.at_least {
            value >= self.limit
        } else {
            value <= self.limit
        }
    }
}

/// The beyond-thesis goals, in the order `compare` lists them.
pub fn goals() -> Vec<Goal> {
    let t16 = &TESTS[..6];
    let at_most = |test: &'static str, metric, limit, text: String| Goal {
        text,
        test,
        metric,
        limit,
        at_least: false,
    };
    let mut g: Vec<Goal> = t16
        .iter()
        .map(|t| {
            at_most(
                t,
                Metric::YawRefErrorRmse,
                YAW_REF_GOAL_DEG,
                format!("{t}: yaw reference error RMSE ≤ {YAW_REF_GOAL_DEG:.1}°"),
            )
        })
        .collect();
    g.extend(t16.iter().map(|t| {
        at_most(
            t,
            Metric::DActualSteadyState,
            STEADY_STATE_GOAL_M,
            format!("{t}: d_actual steady-state error ≤ {STEADY_STATE_GOAL_M:.2} m"),
        )
    }));
    g.push(at_most(
        "T8",
        Metric::SwayRmse,
        T8_SWAY_GOAL_MPS,
        format!("T8: sway RMSE ≤ {T8_SWAY_GOAL_MPS:.2} m/s"),
    ));
    g.push(Goal {
        text: "T7: four laps completed".into(),
        test: "T7",
        metric: Metric::LapsCompleted,
        limit: f64::from(T7_LAPS_GOAL),
        at_least: true,
    });
    g
}

/// The goals about one test.
pub fn goals_of(test: &str) -> Vec<Goal> {
    goals().into_iter().filter(|g| g.test == test).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_test_has_its_tables_values() {
        for t in TESTS {
            let r = reference(t).unwrap();
            // Table 6.7 covers every test.
            assert!(r.d_rmse_m.is_some() && r.d_actual_rmse_m.is_some(), "{t}");
            // Table 6.6 only T8 and T9.
            assert_eq!(r.surge_rmse_mps.is_some(), t == "T8" || t == "T9", "{t}");
        }
        assert_eq!(Metric::DActualRmse.thesis("T1"), Some(0.79));
        assert_eq!(Metric::SwayRmse.thesis("T9"), Some(0.03));
        assert!(reference("steps").is_none());
        let t8: Vec<Metric> = reference("T8").unwrap().given().map(|(m, _)| m).collect();
        assert!(!t8.contains(&Metric::YawRefErrorRmse));
        assert_eq!(t8.len(), 5);
    }

    #[test]
    fn goals_read_a_run() {
        let g = goals();
        assert_eq!(g.len(), 14);
        assert_eq!(g[0].text, "T1: yaw reference error RMSE ≤ 1.0°");
        assert_eq!(g[6].text, "T1: d_actual steady-state error ≤ 0.03 m");
        assert_eq!(g[12].text, "T8: sway RMSE ≤ 0.02 m/s");
        let m = Metrics {
            laps_completed: 4,
            yaw_ref_error_rmse_deg: Some(f64::NAN),
            ..Default::default()
        };
        let laps = &goals_of("T7")[0];
        assert!(laps.reached_by(Metric::LapsCompleted.of(&m).unwrap()));
        assert_eq!(Metric::YawRefErrorRmse.of(&m), None);
    }
}
