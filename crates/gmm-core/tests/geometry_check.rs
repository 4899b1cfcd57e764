//! The plan-time geometry check, its bounded fallback (issue 7) and its work bound (issue 25), on
//! the synthetic toy hand and a 10 cm cube: invariants that hold whatever the model learned.

use gmm_core::synthetic::{random_hand_poses, random_pose_model, toy_geometry};
use gmm_core::{
    GmmModel, OrientationEncoding, Planner, PlannerConfig, Workspace, DEFAULT_NARROW_PHASE,
    MAX_CALLS_PER_PAIR, MAX_NARROW_PHASE,
};

fn model(k: usize, dout: usize) -> GmmModel {
    random_pose_model(k, OrientationEncoding::AxisAngle, dout, 7)
        .with_geometry(Some(toy_geometry(dout)))
        .unwrap()
}

fn poses(n: usize, seed: u64) -> Vec<[f64; 7]> {
    random_hand_poses(n, 0.15, seed)
}

const OBJECT: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];

fn planner(m: &GmmModel, attempts: usize, backoff: usize) -> Planner {
    budgeted(m, attempts, backoff, DEFAULT_NARROW_PHASE)
}

fn budgeted(m: &GmmModel, attempts: usize, backoff: usize, budget: usize) -> Planner {
    let config = PlannerConfig {
        max_attempts: attempts,
        backoff_steps: backoff,
        max_narrow_phase: budget,
        ..Default::default()
    };
    Planner::with_config(m.clone(), config).unwrap()
}

#[test]
fn reported_clearance_matches_an_independent_check_of_the_returned_placement() {
    let m = model(20, 3);
    let p = planner(&m, 4, 1);
    let mut ws = Workspace::new(&p);
    let mut ws2 = Workspace::new(&p);
    let (mut free, mut fell_back) = (0, 0);
    for h in poses(400, 3) {
        let g = p.plan(&h, &OBJECT, &mut ws).unwrap();
        let c = g.check.expect("the model has geometry");
        let joints = ws.joints().to_vec();
        let again = p.check_placement(&g.hand_pose, &joints, &mut ws2).unwrap();
        assert!((again - c.clearance).abs() < 1e-9, "{again} vs {}", c.clearance);
        assert_eq!(c.collision_free, c.clearance >= -5e-4);
        assert!(c.checks <= 4 * 2 && c.attempt <= 4 && c.attempt >= 1);
        for (a, b) in ws.fingertip_distances().iter().zip(ws2.fingertip_distances()) {
            assert!((a - b).abs() < 1e-9);
        }
        free += c.collision_free as usize;
        fell_back += (c.attempt > 1 || c.backoff > 0.0) as usize;
    }
    // The cube sits where the synthetic components are: both branches are exercised.
    assert!(free > 50 && fell_back > 20, "free {free}, fell back {fell_back}");
}

#[test]
fn first_try_is_the_unchecked_plan_and_fallback_never_loses_a_free_grasp() {
    let m = model(30, 1);
    let unchecked = Planner::with_config(
        m.clone(),
        PlannerConfig {
            check_geometry: false,
            ..Default::default()
        },
    )
    .unwrap();
    let one = planner(&m, 1, 0);
    let four = planner(&m, 4, 0);
    let (mut wu, mut w1, mut w4) = (
        Workspace::new(&unchecked),
        Workspace::new(&one),
        Workspace::new(&four),
    );
    let (mut free1, mut free4) = (0, 0);
    for h in poses(500, 5) {
        let gu = unchecked.plan(&h, &OBJECT, &mut wu).unwrap();
        let g1 = one.plan(&h, &OBJECT, &mut w1).unwrap();
        let g4 = four.plan(&h, &OBJECT, &mut w4).unwrap();
        assert!(gu.check.is_none());
        assert_eq!(gu.hand_pose, g1.hand_pose);
        assert_eq!(wu.joints(), w1.joints());
        let (c1, c4) = (g1.check.unwrap(), g4.check.unwrap());
        assert_eq!((c1.attempt, c1.checks), (1, 1));
        assert_eq!(c1.component, g1.plan.nearest_component);
        if c1.collision_free {
            assert_eq!(g4.hand_pose, g1.hand_pose);
            assert_eq!(c4.attempt, 1);
        } else {
            // The least-penetrating of four tries is no worse than the first.
            assert!(c4.clearance >= c1.clearance);
        }
        free1 += c1.collision_free as usize;
        free4 += c4.collision_free as usize;
    }
    assert!(
        free4 > free1,
        "fallback found no extra free grasp ({free1} vs {free4})"
    );
}

#[test]
fn backoff_moves_the_palm_along_its_approach_axis() {
    let m = model(20, 1);
    let p = planner(&m, 1, 3);
    let mut ws = Workspace::new(&p);
    let unchecked = Planner::with_config(
        m.clone(),
        PlannerConfig {
            check_geometry: false,
            ..Default::default()
        },
    )
    .unwrap();
    let mut wu = Workspace::new(&unchecked);
    let mut seen = 0;
    for h in poses(1500, 9) {
        let g = p.plan(&h, &OBJECT, &mut ws).unwrap();
        let c = g.check.unwrap();
        if c.backoff == 0.0 {
            continue;
        }
        seen += 1;
        let gu = unchecked.plan(&h, &OBJECT, &mut wu).unwrap();
        let (a, b) = (gu.hand_pose, g.hand_pose);
        // Same orientation; displaced by `backoff` along the palm's −z.
        assert!((0..4).all(|i| (a[3 + i] - b[3 + i]).abs() < 1e-12));
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        assert!((dist - c.backoff).abs() < 1e-9, "{dist} vs {}", c.backoff);
        let (x, y, z, w) = (a[3], a[4], a[5], a[6]);
        let palm_z = [
            2.0 * (x * z + w * y),
            2.0 * (y * z - w * x),
            1.0 - 2.0 * (x * x + y * y),
        ];
        let along = d[0] * palm_z[0] + d[1] * palm_z[1] + d[2] * palm_z[2];
        assert!((along + dist).abs() < 1e-9);
        assert!(c.checks <= 4);
    }
    assert!(seen > 10, "only {seen} backed-off plans");
}

#[test]
fn bad_configs_and_foreign_workspaces_are_errors() {
    let m = model(10, 1);
    for config in [
        PlannerConfig {
            max_attempts: 0,
            ..Default::default()
        },
        PlannerConfig {
            max_attempts: 17,
            ..Default::default()
        },
        PlannerConfig {
            backoff_steps: 9,
            ..Default::default()
        },
        PlannerConfig {
            max_penetration: f64::NAN,
            ..Default::default()
        },
    ] {
        assert!(Planner::with_config(m.clone(), config).is_err());
    }
    let with = planner(&m, 4, 0);
    let without = Planner::new(random_pose_model(10, OrientationEncoding::AxisAngle, 1, 7)).unwrap();
    let mut ws = Workspace::new(&without);
    assert!(with.plan(&poses(1, 1)[0], &OBJECT, &mut ws).is_err());
    assert!(without.check_placement(&OBJECT, &[0.0], &mut ws).is_err());
    let mut ws = Workspace::new(&with);
    assert!(with.check_placement(&OBJECT, &[f64::NAN], &mut ws).is_err());
    assert!(with.check_placement(&OBJECT, &[0.0, 1.0], &mut ws).is_err());
}

#[test]
fn geometry_round_trips_through_json_and_bad_sections_name_their_field() {
    let m = model(5, 2);
    let back = GmmModel::from_json(&m.to_json()).unwrap();
    assert_eq!(back, m);
    let mut bad = toy_geometry(2);
    bad.hand.joints[0].value = gmm_core::geometry::JointValue::Output(5);
    let e = random_pose_model(5, OrientationEncoding::AxisAngle, 2, 7)
        .with_geometry(Some(bad))
        .unwrap_err()
        .to_string();
    assert!(e.contains("geometry.hand.joints[0].value"), "{e}");
    let mut bad = toy_geometry(2);
    bad.hand.name = "barrett".into();
    let e = random_pose_model(5, OrientationEncoding::AxisAngle, 2, 7)
        .with_geometry(Some(bad))
        .unwrap_err()
        .to_string();
    assert!(e.contains("synthetic"), "{e}");
    let text = m.to_json().replace("\"follow\": 0", "\"follow\": \"x\"");
    assert!(GmmModel::from_json(&text).is_err());
}

/// Every plan stays within `Planner::work_bound`.
#[test]
fn every_plan_stays_within_the_stated_bound() {
    let m = model(20, 3);
    let mut most = 0;
    for (attempts, backoff) in [(1, 0), (4, 0), (4, 2), (16, 8)] {
        for budget in [1, 3, 8, MAX_NARROW_PHASE] {
            let p = budgeted(&m, attempts, backoff, budget);
            let b = p.work_bound();
            assert_eq!(b.tries, attempts.min(20));
            assert_eq!(b.placements, b.tries * (backoff + 1));
            let mut ws = Workspace::new(&p);
            for h in random_hand_poses(300, 0.12, 5) {
                let c = p.plan(&h, &OBJECT, &mut ws).unwrap().check.unwrap();
                assert!(c.attempt <= b.tries && c.checks <= b.placements, "{c:?} vs {b:?}");
                assert!(c.narrow_phase <= b.narrow_phase, "{c:?} vs {b:?}");
                // The scan's own calls: at most one pair beyond the budget.
                let tips = 2 * p.geometry().unwrap().fingertip_names().len();
                assert!(c.narrow_phase <= budget.saturating_sub(1) + MAX_CALLS_PER_PAIR + tips);
                most = most.max(c.narrow_phase);
            }
        }
    }
    // The toy scene makes plans that run several narrow-phase calls, so the bounds above bite.
    assert!(most > 8, "most narrow-phase calls {most}");
}

/// A budget that is not spent changes nothing; a spent one never claims a collision-free grasp.
#[test]
fn an_unspent_budget_changes_nothing_and_a_spent_one_never_claims_free() {
    let m = model(20, 3);
    let unlimited = budgeted(&m, 4, 1, MAX_NARROW_PHASE);
    let (mut wu, mut spent) = (Workspace::new(&unlimited), 0);
    for budget in [1, 2, 4, 8] {
        let p = budgeted(&m, 4, 1, budget);
        let (mut ws, mut ws2) = (Workspace::new(&p), Workspace::new(&p));
        for h in random_hand_poses(300, 0.12, 9) {
            let gu = unlimited.plan(&h, &OBJECT, &mut wu).unwrap();
            let g = p.plan(&h, &OBJECT, &mut ws).unwrap();
            let c = g.check.unwrap();
            assert!(!gu.check.unwrap().budget_exhausted);
            if !c.budget_exhausted {
                assert_eq!(g, gu, "a budget that is not spent changes nothing");
                assert_eq!(ws.joints(), wu.joints());
                assert_eq!(ws.fingertip_distances(), wu.fingertip_distances());
                continue;
            }
            spent += 1;
            assert!(!c.collision_free, "a spent budget verifies nothing: {c:?}");
            // The reported clearance is exact for a finished try, an upper bound otherwise.
            let again = p.check_placement(&g.hand_pose, ws.joints(), &mut ws2).unwrap();
            assert!(again <= c.clearance + 1e-9, "{again} vs {}", c.clearance);
        }
    }
    assert!(spent > 50, "budgets spent {spent} times");
}
