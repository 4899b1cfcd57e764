//! A fixed-rate re-planning loop, as a controller runs the planner: one plan per tick against
//! the hand and object poses of that tick, then a sleep to the next tick. It measures the
//! planning latency of every tick; the sleeps leave the caches cold, as on a robot.
//!
//! ```
//! use gmm_core::control_loop::{conveyor, run_control_loop};
//! use gmm_core::{synthetic, OrientationEncoding, Planner};
//!
//! let planner = Planner::new(synthetic::random_pose_model(8, OrientationEncoding::AxisAngle, 1, 7))?;
//! let report = run_control_loop(&planner, 1000.0, 0.02, conveyor)?;
//! assert_eq!(report.ticks, 20);
//! println!("median {} ns", report.percentile(0.5));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::time::{Duration, Instant};

use crate::error::QueryError;
use crate::planner::{Planner, Workspace};

/// Longest loop [`run_control_loop`] runs: its latency record is allocated up front.
pub const MAX_TICKS: usize = 100_000_000;

/// What a run of [`run_control_loop`] measured.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopReport {
    /// Ticks run, one plan each.
    pub ticks: usize,
    /// Wall time of the whole loop, sleeps included (s).
    pub elapsed_s: f64,
    /// Plans that projected the query onto a component.
    pub projected: usize,
    /// Plans that returned an error.
    pub errors: usize,
    /// Finger joints of the last successful plan (empty when none succeeded).
    pub last_joints: Vec<f64>,
    /// Planning latency of every tick (ns), sorted ascending.
    pub latency_ns: Vec<u64>,
}

impl LoopReport {
    /// The `p`-quantile of the latencies (ns), `p` in [0, 1], nearest rank below; 0 when no tick
    /// ran.
    pub fn percentile(&self, p: f64) -> u64 {
        let n = self.latency_ns.len();
        if n == 0 {
            return 0;
        }
        let i = (n as f64 * p.clamp(0.0, 1.0)) as usize;
        self.latency_ns[i.min(n - 1)]
    }
}

/// The demo's scene at time `t` (s): the object drifts and turns on a conveyor, the hand
/// approaches from above. Returns `(hand_pose, object_pose)`, world frame, x y z qx qy qz qw.
pub fn conveyor(t: f64) -> ([f64; 7], [f64; 7]) {
    let (s, c) = (0.25 * t).sin_cos();
    let object = [0.2 * (0.5 * t).sin(), 0.05 * t, 0.0, 0.0, 0.0, s, c];
    let hand = [0.0, 0.05 * t, 0.35 - 0.02 * t, 1.0, 0.0, 0.0, 0.0];
    (hand, object)
}

/// Runs `planner` at `rate_hz` for `seconds`, planning each tick against `scene(t)`.
///
/// Everything the loop needs (the workspace, the latency record) is allocated before the first
/// tick; the ticks themselves allocate nothing. A tick that overruns its period is not made up
/// for by skipping: the next tick starts at once.
///
/// # Errors
/// [`QueryError::LoopSettings`] when `rate_hz` or `seconds` is not positive and finite, or when
/// the loop would run more than [`MAX_TICKS`] ticks. Errors of single plans are counted in
/// [`LoopReport::errors`], not returned.
pub fn run_control_loop(
    planner: &Planner,
    rate_hz: f64,
    seconds: f64,
    mut scene: impl FnMut(f64) -> ([f64; 7], [f64; 7]),
) -> Result<LoopReport, QueryError> {
    let valid = |x: f64| x.is_finite() && x > 0.0;
    let ticks_f = seconds * rate_hz;
    // ticks_f is infinite when the product overflows, and then fails the bound too.
    let settings_ok = valid(rate_hz) && valid(seconds) && ticks_f <= MAX_TICKS as f64;
    if !settings_ok {
        return Err(QueryError::LoopSettings {
            rate_hz,
            seconds,
            max_ticks: MAX_TICKS,
        });
    }
    let ticks = ticks_f as usize;
    let mut ws = Workspace::new(planner);
    let mut latency_ns = Vec::with_capacity(ticks);
    let mut last_joints = Vec::with_capacity(ws.joints().len());
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let (mut projected, mut errors) = (0usize, 0usize);
    let start = Instant::now();
    let mut next = start;
    for tick in 0..ticks {
        let (hand, object) = scene(tick as f64 / rate_hz);
        let t0 = Instant::now();
        let result = planner.plan(&hand, &object, &mut ws);
        latency_ns.push(t0.elapsed().as_nanos() as u64);
        match result {
            Ok(g) => {
                projected += g.plan.projected as usize;
                // A controller would now send these to the hand; capacity is reserved.
                last_joints.clear();
                last_joints.extend_from_slice(ws.joints());
            }
            Err(_) => errors += 1,
        }
        next += period;
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    let elapsed_s = start.elapsed().as_secs_f64();
    latency_ns.sort_unstable();
    Ok(LoopReport {
        ticks,
        elapsed_s,
        projected,
        errors,
        last_joints,
        latency_ns,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::random_pose_model;
    use crate::OrientationEncoding;

    fn planner() -> Planner {
        Planner::new(random_pose_model(8, OrientationEncoding::AxisAngle, 2, 3)).unwrap()
    }

    #[test]
    fn runs_one_plan_per_tick_and_sorts_the_latencies() {
        let p = planner();
        let r = run_control_loop(&p, 2000.0, 0.01, conveyor).unwrap();
        assert_eq!(r.ticks, 20);
        assert_eq!(r.latency_ns.len(), 20);
        assert_eq!(r.errors, 0);
        assert_eq!(r.last_joints.len(), 2);
        assert!(r.latency_ns.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(r.percentile(0.0), r.latency_ns[0]);
        assert_eq!(r.percentile(1.0), r.latency_ns[19]);
        // 20 ticks at 0.5 ms each cannot take less than the 19 periods between them.
        assert!(r.elapsed_s >= 0.0095, "{}", r.elapsed_s);
    }

    #[test]
    fn the_last_joints_are_those_of_planning_the_last_tick() {
        let p = planner();
        let r = run_control_loop(&p, 1000.0, 0.005, conveyor).unwrap();
        let mut ws = Workspace::new(&p);
        let (hand, object) = conveyor(4.0 / 1000.0);
        p.plan(&hand, &object, &mut ws).unwrap();
        assert_eq!(r.last_joints, ws.joints());
    }

    #[test]
    fn plan_errors_are_counted_not_returned() {
        let p = planner();
        let r = run_control_loop(&p, 1000.0, 0.003, |_| ([f64::NAN; 7], [0.0; 7])).unwrap();
        assert_eq!((r.ticks, r.errors), (3, 3));
        assert!(r.last_joints.is_empty());
    }

    #[test]
    fn bad_settings_are_errors() {
        let p = planner();
        for (rate, secs) in [
            (0.0, 1.0),
            (-1.0, 1.0),
            (f64::NAN, 1.0),
            (1000.0, f64::INFINITY),
            (1e9, 1e9),
        ] {
            let e = run_control_loop(&p, rate, secs, conveyor).unwrap_err();
            assert!(matches!(e, QueryError::LoopSettings { .. }), "{e}");
        }
    }
}
