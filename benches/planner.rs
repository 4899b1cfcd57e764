//! Criterion benchmarks of the planner's query path at the sizes of Table I, of batch planning
//! on all cores, plus a per-call latency distribution (median, p99, p99.9, max) that criterion's
//! summary does not give.
//!
//! Run: `cargo bench -p gmm-core --bench planner` (add `-- --quick` for a short run).

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, BenchmarkId, Criterion, Throughput};
use gmm_core::batch::{plan_batch, GraspBatch};
use gmm_core::synthetic::{random_pose_model, SplitMix64};
use gmm_core::{OrientationEncoding, Planner, Workspace};

struct Case {
    name: &'static str,
    planner: Planner,
    inside: Vec<[f64; 7]>,
    outside: Vec<[f64; 7]>,
}

/// Hand poses in the object frame (object at the origin) whose encoded query lies at a component
/// mean (inside: not projected) or far from every component (outside: projected).
fn case(name: &'static str, k: usize, encoding: OrientationEncoding, dout: usize) -> Case {
    let planner = Planner::new(random_pose_model(k, encoding, dout, 2024)).expect("valid model");
    let norm = planner.model().normalization().clone();
    let mut rng = SplitMix64::new(99);
    let mut inside = Vec::new();
    let mut outside = Vec::new();
    let mut ws = Workspace::new(&planner);
    let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    for c in 0..k * 20 {
        let mu = planner.model().mean(c % k);
        let q: Vec<f64> = (0..planner.n_query())
            .map(|j| mu[j] * norm.scale[j] + norm.mean[j])
            .collect();
        let rot = encoding.decode(&q[3..]).expect("finite");
        let quat = rot.quaternion();
        let pose = [q[0], q[1], q[2], quat.i, quat.j, quat.k, quat.w];
        if !planner
            .plan(&pose, &object, &mut ws)
            .expect("valid")
            .plan
            .projected
        {
            inside.push(pose);
        }
        let v = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let far = [
            0.5 * rng.normal(),
            0.5 * rng.normal(),
            0.5 * rng.normal(),
            v[0] / n,
            v[1] / n,
            v[2] / n,
            v[3] / n,
        ];
        if planner
            .plan(&far, &object, &mut ws)
            .expect("valid")
            .plan
            .projected
        {
            outside.push(far);
        }
    }
    assert!(!inside.is_empty() && !outside.is_empty());
    Case {
        name,
        planner,
        inside,
        outside,
    }
}

fn cases() -> Vec<Case> {
    vec![
        // Barrett airplane row of Table I: K = 55, 7 query dims (position + axis-angle) -> 1 output.
        case("barrett_k55_q7_o1", 55, OrientationEncoding::AxisAngle, 1),
        // iCub cylinder row: K = 40, 6 query dims (position + Euler) -> 8 joints.
        case("icub_k40_q6_o8", 40, OrientationEncoding::Euler, 8),
    ]
}

fn bench_plan(c: &mut Criterion) {
    let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    let mut group = c.benchmark_group("plan");
    for case in cases() {
        let mut ws = Workspace::new(&case.planner);
        for (label, poses) in [("inside", &case.inside), ("outside", &case.outside)] {
            group.bench_function(BenchmarkId::new(case.name, label), |b| {
                let mut i = 0;
                b.iter(|| {
                    i = (i + 1) % poses.len();
                    let g = case.planner.plan(black_box(&poses[i]), &object, &mut ws);
                    black_box(g.map(|g| g.hand_pose[0]))
                })
            });
        }
    }
    group.finish();
    // The kernel alone: queries already in the object frame and encoded.
    let mut group = c.benchmark_group("plan_query");
    for case in cases() {
        let mut ws = Workspace::new(&case.planner);
        let enc = case.planner.orientation_encoding().expect("pose model");
        for (label, poses) in [("inside", &case.inside), ("outside", &case.outside)] {
            let queries: Vec<Vec<f64>> = poses
                .iter()
                .map(|p| {
                    let mut q = vec![0.0; case.planner.n_query()];
                    q[..3].copy_from_slice(&p[..3]);
                    let rot = gmm_core::pose_from_slice("pose", p).expect("valid").rotation;
                    enc.encode(&rot, &mut q[3..]).expect("sized");
                    q
                })
                .collect();
            group.bench_function(BenchmarkId::new(case.name, label), |b| {
                let mut i = 0;
                b.iter(|| {
                    i = (i + 1) % queries.len();
                    black_box(
                        case.planner
                            .plan_query(black_box(&queries[i]), &mut ws)
                            .map(|p| p.membership),
                    )
                })
            });
        }
    }
    group.finish();
}

/// `plan_batch` on rayon's global pool (all cores): half inside, half projected queries.
fn bench_batch(c: &mut Criterion) {
    const N: usize = 10_000;
    let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    let mut group = c.benchmark_group("plan_batch");
    group.throughput(Throughput::Elements(N as u64));
    for case in cases() {
        let mixed = case.inside.iter().zip(&case.outside).flat_map(|(a, b)| [a, b]);
        let hands: Vec<f64> = mixed.cycle().take(N).flatten().copied().collect();
        let mut out = GraspBatch::new();
        group.bench_function(BenchmarkId::new(case.name, N), |b| {
            b.iter(|| black_box(plan_batch(&case.planner, black_box(&hands), &object, &mut out)))
        });
    }
    group.finish();
}

/// Times single calls one by one and prints the distribution; criterion reports means/medians of
/// batches, but a controller cares about the tail.
fn latency_distribution() {
    let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    println!("per-call latency, 1,000,000 calls each (ns; includes ~20 ns of Instant::now):");
    for case in cases() {
        let mut ws = Workspace::new(&case.planner);
        for (label, poses) in [("inside", &case.inside), ("outside", &case.outside)] {
            let n = 1_000_000;
            let mut ns = Vec::with_capacity(n);
            for i in 0..n {
                let pose = &poses[i % poses.len()];
                let t = Instant::now();
                let g = case.planner.plan(black_box(pose), &object, &mut ws);
                black_box(&g);
                ns.push(t.elapsed().as_nanos() as u64);
            }
            ns.sort_unstable();
            let q = |p: f64| ns[((n as f64 * p) as usize).min(n - 1)];
            println!(
                "  {:<18} {:<7} median {:>6}  p99 {:>6}  p99.9 {:>6}  max {:>7}",
                case.name,
                label,
                q(0.5),
                q(0.99),
                q(0.999),
                ns[n - 1]
            );
        }
    }
}

criterion_group!(benches, bench_plan, bench_batch);

fn main() {
    latency_distribution();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
