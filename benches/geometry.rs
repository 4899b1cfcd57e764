//! The plan-time geometry check (issue 7): per-call latency of checked plans with the bounded
//! fallback, and criterion timings of its parts.
//!
//! Run on a real model with geometry and the evaluator's queries (object frame), written by
//! `python benches/prepare_geometry_bench.py` (see its `--help`):
//!
//! ```text
//! GRASPGMM_BENCH_MODEL=$PWD/target/bench-geometry/graspit_airplane.json \
//! GRASPGMM_BENCH_QUERIES=$PWD/target/bench-geometry/graspit_airplane.queries.json \
//!     cargo bench -p gmm-core --bench geometry
//! ```
//!
//! Without the variables it runs on the synthetic toy hand and cube (`synthetic::toy_geometry`).

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, BenchmarkId, Criterion};
use gmm_core::synthetic::{random_hand_poses, random_pose_model, toy_geometry};
use gmm_core::{GmmModel, OrientationEncoding, Planner, PlannerConfig, Workspace};

const OBJECT: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];

fn load() -> (String, GmmModel, Vec<[f64; 7]>) {
    match (
        std::env::var("GRASPGMM_BENCH_MODEL"),
        std::env::var("GRASPGMM_BENCH_QUERIES"),
    ) {
        (Ok(m), Ok(q)) => {
            let model = GmmModel::load(&m).unwrap_or_else(|e| panic!("{m}: {e}"));
            let text = std::fs::read_to_string(&q).unwrap_or_else(|e| panic!("{q}: {e}"));
            let poses: Vec<[f64; 7]> = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{q}: {e}"));
            (m, model, poses)
        }
        _ => {
            let model = random_pose_model(55, OrientationEncoding::Rot6, 1, 7)
                .with_geometry(Some(toy_geometry(1)))
                .expect("toy geometry fits");
            let poses = random_hand_poses(2000, 0.15, 11);
            (
                "synthetic toy hand + cube (set GRASPGMM_BENCH_MODEL)".into(),
                model,
                poses,
            )
        }
    }
}

/// The configurations timed, each with the σ the model was validated with (as `Planner::new`).
fn configs(model: &GmmModel) -> Vec<(&'static str, PlannerConfig)> {
    let base = PlannerConfig::for_model(model);
    vec![
        (
            "unchecked",
            PlannerConfig {
                check_geometry: false,
                ..base
            },
        ),
        (
            "check M=1",
            PlannerConfig {
                max_attempts: 1,
                ..base
            },
        ),
        ("check M=4", base),
        (
            "check M=4 backoff 2",
            PlannerConfig {
                backoff_steps: 2,
                ..base
            },
        ),
    ]
}

/// Per-call distribution over every query, repeated: a controller cares about the tail.
fn latency_distribution(name: &str, model: &GmmModel, poses: &[[f64; 7]]) {
    println!(
        "{name}: {} queries, K = {}, sigma = {}",
        poses.len(),
        model.n_components(),
        PlannerConfig::for_model(model).sigma
    );
    println!("latency (µs; includes ~20 ns of Instant::now): every call, and each query's best call");
    for (label, config) in configs(model) {
        let planner = Planner::with_config(model.clone(), config).expect("valid");
        let mut ws = Workspace::new(&planner);
        let rounds = (200_000 / poses.len()).max(1);
        let mut ns = Vec::with_capacity(rounds * poses.len());
        // Each query's best time over the rounds: its own cost, without the scheduler's
        // interruptions (timer ticks, other processes) that the per-call tail also holds.
        let mut best = vec![u64::MAX; poses.len()];
        let (mut free, mut tries, mut checks) = (0usize, 0usize, 0usize);
        for r in 0..rounds {
            for (pose, best) in poses.iter().zip(best.iter_mut()) {
                let t = Instant::now();
                let g = planner.plan(black_box(pose), &OBJECT, &mut ws);
                let dt = t.elapsed().as_nanos() as u64;
                ns.push(dt);
                *best = (*best).min(dt);
                if r == 0 {
                    if let Ok(Some(c)) = g.map(|g| g.check) {
                        free += c.collision_free as usize;
                        tries += c.attempt;
                        checks += c.checks;
                    }
                }
            }
        }
        let m = poses.len() as f64;
        let stats = |v: &mut Vec<u64>| {
            v.sort_unstable();
            let n = v.len();
            let q = |p: f64| v[((n as f64 * p) as usize).min(n - 1)] as f64 / 1e3;
            format!(
                "median {:>6.2}  p99 {:>6.2}  p99.9 {:>6.2}  max {:>8.2}",
                q(0.5),
                q(0.99),
                q(0.999),
                v[n - 1] as f64 / 1e3
            )
        };
        println!(
            "  {label:<20} per call  {}   planner-free {:>5.1}%  mean try {:.2}  mean checks {:.2}",
            stats(&mut ns),
            100.0 * free as f64 / m,
            tries as f64 / m,
            checks as f64 / m
        );
        println!(
            "  {:<20} per query {}   (each query's best of {rounds} calls)",
            "",
            stats(&mut best)
        );
    }
    if let Some(g) = Planner::new(model.clone())
        .ok()
        .and_then(|p| p.geometry().cloned())
    {
        println!(
            "  geometry: {} links ({} hulls), {} object hulls",
            g.n_links(),
            g.n_link_hulls(),
            g.n_object_hulls()
        );
    }
}

fn bench_check(c: &mut Criterion) {
    let (name, model, poses) = load();
    latency_distribution(&name, &model, &poses);
    let mut group = c.benchmark_group("checked_plan");
    for (label, config) in configs(&model) {
        let planner = Planner::with_config(model.clone(), config).expect("valid");
        let mut ws = Workspace::new(&planner);
        group.bench_function(BenchmarkId::from_parameter(label), |b| {
            let mut i = 0;
            b.iter(|| {
                i = (i + 1) % poses.len();
                black_box(
                    planner
                        .plan(black_box(&poses[i]), &OBJECT, &mut ws)
                        .map(|g| g.hand_pose[0]),
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_check);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
