//! Finite but extreme inputs (huge, tiny, subnormal, the bounds ± one ulp) in poses, queries,
//! encoded orientations, settings and model fields: never a panic, never an `Ok` holding a
//! non-finite number, and every rejection one of the documented errors for that input.

use gmm_core::synthetic::{random_plain_model, random_pose_model, toy_geometry};
use gmm_core::{
    ConfigError, GmmModel, ModelError, OrientationEncoding, Planner, PlannerConfig, PlannerError, QueryError,
    Workspace, MAX_MEAN, MAX_MODEL_BYTES, MAX_POSITION, MAX_QUERY, MAX_SCALE, MIN_SCALE,
};
use proptest::prelude::*;
use serde_json::Value;

fn next_up(x: f64) -> f64 {
    f64::from_bits(x.to_bits() + 1)
}

/// Finite values from every corner of the f64 range, either sign.
fn extreme() -> impl Strategy<Value = f64> {
    let magnitude = prop_oneof![
        Just(0.0),
        Just(5e-324),
        Just(1e-320),
        Just(f64::MIN_POSITIVE),
        Just(1e-200),
        Just(1e-12),
        Just(MAX_POSITION),
        Just(next_up(MAX_POSITION)),
        Just(1e200),
        Just(1e308),
        Just(f64::MAX),
        (-308i32..=308).prop_map(|e| 10f64.powi(e)),
        -2.0..2.0f64,
    ];
    (magnitude, any::<bool>()).prop_map(|(m, neg)| if neg { -m } else { m })
}

/// A pose whose position components are extreme, and whose quaternion is unit.
fn extreme_pose() -> impl Strategy<Value = [f64; 7]> {
    (
        proptest::array::uniform3(extreme()),
        proptest::array::uniform4(-1.0..1.0f64)
            .prop_filter("nonzero", |q| q.iter().map(|v| v * v).sum::<f64>() > 0.01),
    )
        .prop_map(|(t, q)| {
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            [t[0], t[1], t[2], q[0] / n, q[1] / n, q[2] / n, q[3] / n]
        })
}

fn planners() -> Vec<Planner> {
    let mut out = Vec::new();
    for (i, enc) in OrientationEncoding::ALL.into_iter().enumerate() {
        out.push(Planner::new(random_pose_model(5, enc, 2, 40 + i as u64)).unwrap());
        let with_geometry = random_pose_model(5, enc, 2, 50 + i as u64)
            .with_geometry(Some(toy_geometry(2)))
            .unwrap();
        out.push(Planner::new(with_geometry).unwrap());
    }
    out
}

fn grasp_is_finite(g: &gmm_core::Grasp, ws: &Workspace) -> bool {
    let f = |v: &[f64]| v.iter().all(|x| x.is_finite());
    f(&g.hand_pose)
        && g.plan.mahalanobis.is_finite()
        && g.plan.membership.is_finite()
        && f(ws.joints())
        && f(ws.joints_cov())
        && g.check
            .is_none_or(|c| c.clearance.is_finite() && c.backoff.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Positions within the bound plan to a finite grasp (with or without a geometry check);
    /// beyond it, `OutOfRange` names the pose or the hand-object offset.
    #[test]
    fn extreme_poses_plan_finite_or_are_out_of_range(hand in extreme_pose(), object in extreme_pose(), which in 0usize..6) {
        let p = &planners()[which];
        let mut ws = Workspace::new(p);
        let within = |pose: &[f64; 7]| pose[..3].iter().all(|x| x.abs() <= MAX_POSITION);
        match p.plan(&hand, &object, &mut ws) {
            Ok(g) => {
                prop_assert!(within(&hand) && within(&object));
                prop_assert!(grasp_is_finite(&g, &ws), "{:?}", g);
            }
            Err(QueryError::OutOfRange { field, bound, .. }) => {
                prop_assert_eq!(bound, MAX_POSITION);
                match field {
                    "hand_pose" => prop_assert!(!within(&hand)),
                    "object_pose" => prop_assert!(within(&hand) && !within(&object)),
                    "hand-object offset" => prop_assert!(within(&hand) && within(&object)),
                    other => prop_assert!(false, "unexpected field {}", other),
                }
            }
            Err(e) => prop_assert!(false, "undocumented rejection {:?}", e),
        }
    }

    /// `plan_query` within `MAX_QUERY` gives a finite plan; beyond it, `OutOfRange`.
    #[test]
    fn extreme_queries_plan_finite_or_are_out_of_range(q in proptest::collection::vec(extreme(), 9), which in 0usize..7) {
        let p = if which == 6 {
            Planner::new(random_plain_model(4, 9, 2, 3)).unwrap()
        } else {
            planners().swap_remove(which)
        };
        let q = &q[..p.n_query()];
        let mut ws = Workspace::new(&p);
        match p.plan_query(q, &mut ws) {
            Ok(plan) => {
                prop_assert!(q.iter().all(|x| x.abs() <= MAX_QUERY));
                let f = |v: &[f64]| v.iter().all(|x| x.is_finite());
                prop_assert!(plan.mahalanobis.is_finite() && plan.membership.is_finite());
                prop_assert!(f(ws.query_star()) && f(ws.joints()) && f(ws.joints_cov()));
            }
            Err(QueryError::OutOfRange { field: "query", value, .. }) => {
                prop_assert!(value.abs() > MAX_QUERY);
            }
            Err(e) => prop_assert!(false, "undocumented rejection {:?}", e),
        }
    }

    /// Any finite vector decodes to a unit quaternion, except rot6 columns that are zero or
    /// parallel, which are `DegenerateOrientation`.
    #[test]
    fn extreme_encodings_decode_to_rotations_or_are_degenerate(v in proptest::array::uniform6(extreme()), parallel in any::<bool>()) {
        let mut v = v;
        if parallel {
            let half = [v[0] * 0.5, v[1] * 0.5, v[2] * 0.5];
            v[3..].copy_from_slice(&half);
        }
        for enc in OrientationEncoding::ALL {
            match enc.decode(&v) {
                Ok(q) => {
                    let c = q.coords;
                    prop_assert!(c.iter().all(|x| x.is_finite()));
                    prop_assert!((c.norm() - 1.0).abs() < 1e-12, "{:?} {:?}: {}", enc, v, c.norm());
                }
                Err(QueryError::DegenerateOrientation { .. }) => prop_assert_eq!(enc, OrientationEncoding::Rot6),
                Err(e) => prop_assert!(false, "undocumented rejection {:?}", e),
            }
        }
    }

    /// Settings: in range, a planner that plans finite answers; out of range,
    /// `PlannerError::Config` naming the setting.
    #[test]
    fn extreme_settings_are_config_errors_or_plan_finite(
        sigma in extreme(), penetration in extreme(), horizon in extreme(), margin in extreme(),
        attempts in 0usize..20, backoff in 0usize..12, hand in extreme_pose(),
    ) {
        let model = random_pose_model(4, OrientationEncoding::AxisAngle, 2, 9)
            .with_geometry(Some(toy_geometry(2)))
            .unwrap();
        let config = PlannerConfig {
            sigma,
            check_geometry: true,
            max_attempts: attempts,
            max_penetration: penetration,
            clearance_horizon: horizon,
            backoff_steps: backoff,
            backoff_margin: margin,
            ..PlannerConfig::default()
        };
        match Planner::with_config(model, config) {
            Ok(p) => {
                let mut ws = Workspace::new(&p);
                let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
                match p.plan(&hand, &object, &mut ws) {
                    Ok(g) => prop_assert!(grasp_is_finite(&g, &ws), "{:?}", g),
                    Err(QueryError::OutOfRange { .. }) => {}
                    Err(e) => prop_assert!(false, "undocumented rejection {:?}", e),
                }
            }
            Err(PlannerError::Config(ConfigError::OutOfRange { field, range, .. })) => {
                prop_assert!(!range.is_empty());
                prop_assert!(["sigma", "max_attempts", "max_penetration", "clearance_horizon", "backoff_steps", "backoff_margin"].contains(&field));
            }
            Err(e) => prop_assert!(false, "undocumented rejection {:?}", e),
        }
    }

    /// One model number set to an extreme value: the model is refused with a documented error
    /// naming the field, or it loads and plans finite answers for queries across the bound.
    #[test]
    fn extreme_model_numbers_are_refused_or_plan_finite(x in extreme(), field in 0usize..6, c in 0usize..3, i in 0usize..9) {
        let m = random_pose_model(3, OrientationEncoding::Rot6, 2, 5);
        let mut v: Value = serde_json::from_str(&m.to_json()).unwrap();
        let j = (i + 1) % 9;
        let (name, slot): (&str, &mut Value) = match field {
            0 => ("normalization.scale", &mut v["normalization"]["scale"][i]),
            1 => ("normalization.mean", &mut v["normalization"]["mean"][i]),
            2 => ("means", &mut v["means"][c][i]),
            3 => ("covariances", &mut v["covariances"][c][i][i]),
            4 => ("covariances", &mut v["covariances"][c][i][j]),
            _ => ("priors", &mut v["priors"][c]),
        };
        *slot = Value::from(x);
        if field == 4 {
            v["covariances"][c][j][i] = Value::from(x);
        }
        match GmmModel::from_json(&v.to_string()) {
            Ok(model) => {
                let p = Planner::new(model).unwrap();
                let mut ws = Workspace::new(&p);
                for scale in [0.0, 1.0, 1e3, MAX_QUERY] {
                    let q: Vec<f64> = (0..p.n_query()).map(|k| if k % 2 == 0 { scale } else { -scale }).collect();
                    let plan = p.plan_query(&q, &mut ws);
                    prop_assert!(plan.is_ok(), "{} = {}: {:?}", name, x, plan);
                    prop_assert!(ws.joints().iter().chain(ws.joints_cov()).all(|y| y.is_finite()));
                }
            }
            Err(e) => {
                let message = e.to_string();
                prop_assert!(message.contains(name), "{} = {}: {}", name, x, message);
                let documented = matches!(
                    e,
                    ModelError::OutOfRange { .. } | ModelError::Scale { .. } | ModelError::Covariance { .. }
                        | ModelError::Unplannable { .. } | ModelError::Priors { .. }
                );
                prop_assert!(documented, "{:?}", e);
            }
        }
    }
}

#[test]
fn the_issue_examples_are_errors() {
    let model = random_pose_model(5, OrientationEncoding::AxisAngle, 1, 1)
        .with_geometry(Some(toy_geometry(1)))
        .unwrap();
    let p = Planner::new(model).unwrap();
    let mut ws = Workspace::new(&p);
    let far = |x: f64| [x, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    // Hand at 1e308, object at -1e308: was an all-NaN pose reported collision-free.
    let e = p.plan(&far(1e308), &far(-1e308), &mut ws).unwrap_err();
    assert!(
        matches!(
            e,
            QueryError::OutOfRange {
                field: "hand_pose",
                ..
            }
        ),
        "{e}"
    );
    // A hand 1e200 m away was accepted.
    let e = p.plan(&far(1e200), &far(0.0), &mut ws).unwrap_err();
    assert!(e.to_string().contains("hand_pose"), "{e}");
    // Both at the bound: the offset is twice it.
    let e = p
        .plan(&far(MAX_POSITION), &far(-MAX_POSITION), &mut ws)
        .unwrap_err();
    assert!(
        matches!(
            e,
            QueryError::OutOfRange {
                field: "hand-object offset",
                ..
            }
        ),
        "{e}"
    );
    // Just within the bound, together: plans.
    let g = p
        .plan(&far(MAX_POSITION), &far(MAX_POSITION - 0.1), &mut ws)
        .unwrap();
    assert!(g.hand_pose.iter().all(|x| x.is_finite()));
    let e = p.plan_query(&[1e308; 7], &mut ws).unwrap_err();
    assert!(matches!(e, QueryError::OutOfRange { field: "query", .. }), "{e}");

    let e = OrientationEncoding::Rot6.decode(&[0.0; 6]).unwrap_err();
    assert!(matches!(e, QueryError::DegenerateOrientation { .. }), "{e}");
    let e = OrientationEncoding::Rot6
        .decode(&[1.0, 2.0, 3.0, -2.0, -4.0, -6.0])
        .unwrap_err();
    assert!(e.to_string().contains("parallel"), "{e}");
    let q = OrientationEncoding::AxisAngle
        .decode(&[0.0, 0.0, 0.0, 0.0])
        .unwrap();
    assert_eq!(q.angle(), 0.0);
    let q = OrientationEncoding::AxisAngle
        .decode(&[1e308, 1e308, 0.0, 1.0])
        .unwrap();
    assert!((q.coords.norm() - 1.0).abs() < 1e-12);
    let q = OrientationEncoding::Rot6
        .decode(&[1e-310, 0.0, 0.0, 0.0, 1e308, 0.0])
        .unwrap();
    assert!((q.angle()).abs() < 1e-12, "{q:?}");
}

fn tweak(f: impl FnOnce(&mut Value)) -> Result<GmmModel, ModelError> {
    let m = random_pose_model(3, OrientationEncoding::AxisAngle, 1, 3);
    let mut v: Value = serde_json::from_str(&m.to_json()).unwrap();
    f(&mut v);
    GmmModel::from_json(&v.to_string())
}

#[test]
fn models_that_cannot_plan_are_refused_naming_the_field() {
    let e = tweak(|v| v["normalization"]["scale"][0] = Value::from(1e-320)).unwrap_err();
    assert!(matches!(e, ModelError::OutOfRange { .. }), "{e}");
    assert!(e.to_string().contains("normalization.scale[0]"), "{e}");
    let e = tweak(|v| v["normalization"]["scale"][2] = Value::from(next_up(MAX_SCALE))).unwrap_err();
    assert!(e.to_string().contains("normalization.scale[2]"), "{e}");
    tweak(|v| v["normalization"]["scale"][2] = Value::from(MIN_SCALE)).unwrap();
    let e = tweak(|v| v["means"][1][3] = Value::from(1e308)).unwrap_err();
    assert!(e.to_string().contains("means[1][3]"), "{e}");
    let e = tweak(|v| v["normalization"]["mean"][4] = Value::from(next_up(MAX_MEAN))).unwrap_err();
    assert!(e.to_string().contains("normalization.mean[4]"), "{e}");
    // A query block with variance 1e-300: positive definite, but distances of queries within the
    // bound overflow.
    let e = tweak(|v| {
        for i in 0..8 {
            for j in 0..8 {
                v["covariances"][2][i][j] = Value::from(if i == j { 1e-300 } else { 0.0 });
            }
        }
    })
    .unwrap_err();
    assert!(matches!(e, ModelError::Unplannable { .. }), "{e}");
    assert!(e.to_string().contains("covariances[2]"), "{e}");
    // Huge output variance: the regressed covariance would overflow once denormalized.
    let e = tweak(|v| {
        v["covariances"][0][7][7] = Value::from(1e300);
        v["normalization"]["scale"][7] = Value::from(1e10);
    })
    .unwrap_err();
    assert!(matches!(e, ModelError::Unplannable { .. }), "{e}");
}

#[test]
fn unknown_keys_in_fixed_objects_are_refused() {
    let e = tweak(|v| v["normalization"]["scael"] = Value::from(vec![1.0; 8])).unwrap_err();
    assert!(matches!(e, ModelError::Json { .. }), "{e}");
    assert!(e.to_string().contains("scael"), "{e}");
    // metadata is free-form user data: other keys are kept.
    let m = tweak(|v| v["metadata"]["notes"] = Value::from("kept")).unwrap();
    assert_eq!(m.metadata().extra["notes"], Value::from("kept"));
}

#[test]
fn oversized_models_are_refused_before_parsing() {
    let text = " ".repeat(MAX_MODEL_BYTES as usize + 1);
    let e = GmmModel::from_json(&text).unwrap_err();
    assert!(matches!(e, ModelError::TooLarge { .. }), "{e}");
    let dir = std::env::temp_dir().join(format!("gmm-core-size-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("big.json");
    let f = std::fs::File::create(&path).unwrap();
    // Sparse: the size is what is checked, not the contents.
    f.set_len(200 << 20).unwrap();
    let e = GmmModel::load(&path).unwrap_err();
    assert!(
        matches!(e, ModelError::TooLarge { size, .. } if size == 200 << 20),
        "{e}"
    );
    let binary = dir.join("binary.json");
    std::fs::write(&binary, [0xff, 0xfe, 0x00, 0x7b]).unwrap();
    let e = GmmModel::load(&binary).unwrap_err();
    assert!(matches!(e, ModelError::Json { .. }), "{e}");
    assert!(e.to_string().contains("not UTF-8"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn invalid_settings_are_config_errors_with_the_true_range() {
    let model = random_pose_model(3, OrientationEncoding::Euler, 1, 2);
    for (config, field, range) in [
        (
            PlannerConfig {
                max_attempts: 17,
                ..Default::default()
            },
            "max_attempts",
            "from 1 to 16",
        ),
        (
            PlannerConfig {
                max_attempts: 0,
                ..Default::default()
            },
            "max_attempts",
            "from 1 to 16",
        ),
        (
            PlannerConfig {
                backoff_steps: 9,
                ..Default::default()
            },
            "backoff_steps",
            "from 0 to 8",
        ),
        (
            PlannerConfig {
                sigma: -1.0,
                ..Default::default()
            },
            "sigma",
            "positive",
        ),
        (
            PlannerConfig {
                backoff_margin: 1e300,
                ..Default::default()
            },
            "backoff_margin",
            "from 0 to",
        ),
    ] {
        let e = Planner::with_config(model.clone(), config).unwrap_err();
        assert!(matches!(e, PlannerError::Config(_)), "{e}");
        let message = e.to_string();
        assert!(message.contains(field) && message.contains(range), "{message}");
    }
}

#[test]
fn saves_never_share_or_leave_a_temporary_file() {
    let dir = std::env::temp_dir().join(format!("gmm-core-save-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let m = random_pose_model(3, OrientationEncoding::Rot6, 1, 4);
    let listing = || {
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    };
    // The rename fails (the target is a folder): the error is reported and nothing is left.
    let folder = dir.join("taken");
    std::fs::create_dir(&folder).unwrap();
    assert!(matches!(m.save(&folder), Err(ModelError::Io { .. })));
    assert_eq!(listing(), ["taken"]);
    // No folder is created for a missing parent.
    let e = m.save(dir.join("missing").join("m.json")).unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }), "{e}");
    assert!(!dir.join("missing").exists());
    // Concurrent saves to one path all succeed and leave one valid model.
    let path = dir.join("m.json");
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| {
                for _ in 0..25 {
                    m.save(&path).unwrap();
                }
            });
        }
    });
    assert_eq!(GmmModel::load(&path).unwrap(), m);
    assert_eq!(listing(), ["m.json", "taken"]);
    std::fs::remove_dir_all(&dir).unwrap();
}
