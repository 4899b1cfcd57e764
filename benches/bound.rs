//! The timing bound of the planner (issue 25): per-call latency over millions of queries on the
//! Table I models, checked and unchecked, a cold-cache figure, the worst case, and the work each
//! plan did against the bound its model and configuration fix.
//!
//! Inputs come from `python benches/prepare_bound.py` (see its `--help`): a folder with
//! `models/<row>.json` and `queries/<row>.f64` (little-endian float64, `N × 7` hand poses in the
//! object frame, drawn as the evaluator draws them). Run:
//!
//! ```text
//! GRASPGMM_BOUND_DIR=$PWD/target/bench-bound cargo bench -p gmm-core --bench bound
//! ```
//!
//! Without `GRASPGMM_BOUND_DIR` it runs on the synthetic toy hand and cube. Other variables:
//! `GRASPGMM_BOUND_CALLS` (calls per model and configuration, default 10,000,000),
//! `GRASPGMM_BOUND_ROUNDS` (least calls per query, default 20), `GRASPGMM_BOUND_ROWS` (comma-separated
//! row names), `GRASPGMM_BOUND_COLD` (cold-cache calls, default 2,000), `GRASPGMM_BOUND_README`
//! (comma-separated files whose `<!-- timing:begin -->` … `<!-- timing:end -->` block is replaced
//! by the tables).
//!
//! Figures, per model and configuration:
//! - per call: every call of `Planner::plan` timed alone (`Instant::now` around it, ~20 ns);
//!   the `N` queries are visited round-robin, `max(ROUNDS, ⌈CALLS / N⌉)` times each;
//! - worst case: the maximum over queries of each query's best of its calls, so that it
//!   is the algorithm's worst case and not the hypervisor's (single calls on a VM stall for
//!   milliseconds now and then);
//! - 1 kHz loop: the median of 2,000 calls, each after a 1 ms sleep (`GRASPGMM_BOUND_LOOP`);
//! - cold: the median and p99 of 2,000 calls, each after streaming 64 MiB through the caches;
//! - work: the most tries, placements and narrow-phase calls any query made, against the bound
//!   (`Planner::work_bound`).

use std::fmt::Write as _;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use gmm_core::synthetic::{random_hand_poses, random_pose_model, toy_geometry};
use gmm_core::{GmmModel, OrientationEncoding, Planner, PlannerConfig, Workspace};

const OBJECT: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
const EVICT_BYTES: usize = 64 << 20;

fn env_usize(name: &str, default: usize) -> usize {
    match std::env::var(name) {
        Ok(v) => v.parse().unwrap_or_else(|_| panic!("{name}={v}: not an integer")),
        Err(_) => default,
    }
}

fn read_queries(path: &Path) -> Vec<[f64; 7]> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.len() % 56 == 0 && !bytes.is_empty(),
        "{}: not N x 7 float64",
        path.display()
    );
    bytes
        .chunks_exact(56)
        .map(|c| std::array::from_fn(|i| f64::from_le_bytes(c[8 * i..8 * i + 8].try_into().unwrap())))
        .collect()
}

/// `(row name, model, queries)` for every model of the folder, or the synthetic one.
fn inputs() -> Vec<(String, GmmModel, Vec<[f64; 7]>)> {
    let Ok(dir) = std::env::var("GRASPGMM_BOUND_DIR") else {
        let model = random_pose_model(55, OrientationEncoding::Rot6, 1, 7)
            .with_geometry(Some(toy_geometry(1)))
            .expect("toy geometry fits");
        let poses = random_hand_poses(100_000, 0.15, 11);
        return vec![("synthetic toy hand + cube".into(), model, poses)];
    };
    let rows: Option<Vec<String>> = std::env::var("GRASPGMM_BOUND_ROWS")
        .ok()
        .map(|s| s.split(',').map(str::to_owned).collect());
    let dir = PathBuf::from(dir);
    let mut names: Vec<String> = std::fs::read_dir(dir.join("models"))
        .unwrap_or_else(|e| panic!("{}/models: {e}", dir.display()))
        .filter_map(|e| {
            let p = e.ok()?.path();
            (p.extension()? == "json").then(|| p.file_stem()?.to_str().map(str::to_owned))?
        })
        .filter(|n| rows.as_ref().is_none_or(|r| r.contains(n)))
        .collect();
    names.sort_by_key(|n| (!n.starts_with("barrett"), !n.starts_with("icub"), n.clone()));
    names
        .into_iter()
        .filter_map(|n| {
            let q = dir.join("queries").join(format!("{n}.f64"));
            if !q.is_file() {
                eprintln!("{n}: no {} yet, skipped", q.display());
                return None;
            }
            let m = dir.join("models").join(format!("{n}.json"));
            let model = GmmModel::load(&m).unwrap_or_else(|e| panic!("{}: {e}", m.display()));
            Some((n, model, read_queries(&q)))
        })
        .collect()
}

struct Figures {
    median: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

fn figures(v: &mut [u32]) -> Figures {
    v.sort_unstable();
    let n = v.len();
    let q = |p: f64| v[((n as f64 * p) as usize).min(n - 1)] as f64 / 1e3;
    Figures {
        median: q(0.5),
        p99: q(0.99),
        p999: q(0.999),
        max: v[n - 1] as f64 / 1e3,
    }
}

/// Everything measured for one model and configuration.
struct Run {
    calls: usize,
    rounds: usize,
    queries: usize,
    per_call: Figures,
    worst: f64,
    cold_median: f64,
    cold_p99: f64,
    loop_median: f64,
    free: usize,
    exhausted: usize,
    max_tries: usize,
    max_checks: usize,
    max_narrow: usize,
    mean_narrow: f64,
}

fn measure(planner: &Planner, poses: &[[f64; 7]], calls: usize, rounds: usize) -> Run {
    let mut ws = Workspace::new(planner);
    let n = poses.len();
    let rounds = rounds.max(calls.div_ceil(n));
    let query = |i: usize| &poses[i];
    // Work per query, from the first round (plans are deterministic).
    let (mut free, mut exhausted, mut max_tries, mut max_checks, mut max_narrow) = (0, 0, 0, 0, 0);
    let mut narrow_sum = 0usize;
    let mut ns = Vec::with_capacity(n * rounds);
    let mut best = vec![u32::MAX; n];
    for r in 0..rounds {
        for (i, b) in best.iter_mut().enumerate() {
            let pose = query(i);
            let t = Instant::now();
            let g = planner.plan(black_box(pose), &OBJECT, &mut ws);
            let dt = t.elapsed().as_nanos().min(u32::MAX as u128) as u32;
            ns.push(dt);
            *b = (*b).min(dt);
            if r == 0 {
                if let Some(c) = g.expect("bench queries are valid").check {
                    free += c.collision_free as usize;
                    exhausted += c.budget_exhausted as usize;
                    max_tries = max_tries.max(c.attempt);
                    max_checks = max_checks.max(c.checks);
                    max_narrow = max_narrow.max(c.narrow_phase);
                    narrow_sum += c.narrow_phase;
                }
            }
        }
    }
    let worst = *best.iter().max().expect("queries") as f64 / 1e3;
    // Cold caches: stream a buffer larger than the last-level cache before each call.
    let mut evict = vec![1u64; EVICT_BYTES / 8];
    let mut cold = Vec::new();
    let cold_calls = env_usize("GRASPGMM_BOUND_COLD", 2_000);
    for i in 0..cold_calls.min(n) {
        let mut s = 0u64;
        for v in evict.iter_mut().step_by(8) {
            *v = v.wrapping_add(1);
            s = s.wrapping_add(*v);
        }
        black_box(s);
        let t = Instant::now();
        let _ = black_box(planner.plan(black_box(query(i)), &OBJECT, &mut ws));
        cold.push(t.elapsed().as_nanos().min(u32::MAX as u128) as u32);
    }
    if cold.is_empty() {
        cold.push(0);
    }
    let cold = figures(&mut cold);
    // A 1 kHz control loop: each call after a 1 ms sleep, the caches as the scheduler leaves them.
    let mut ticks = Vec::new();
    for i in 0..env_usize("GRASPGMM_BOUND_LOOP", 2_000).min(n) {
        std::thread::sleep(std::time::Duration::from_millis(1));
        let t = Instant::now();
        let _ = black_box(planner.plan(black_box(query(i)), &OBJECT, &mut ws));
        ticks.push(t.elapsed().as_nanos().min(u32::MAX as u128) as u32);
    }
    if ticks.is_empty() {
        ticks.push(0);
    }
    let loop_median = figures(&mut ticks).median;
    Run {
        calls: ns.len(),
        rounds,
        queries: n,
        per_call: figures(&mut ns),
        worst,
        cold_median: cold.median,
        cold_p99: cold.p99,
        loop_median,
        free,
        exhausted,
        max_tries,
        max_checks,
        max_narrow,
        mean_narrow: narrow_sum as f64 / n as f64,
    }
}

fn main() {
    // `cargo bench` passes `--bench`; this harness takes no arguments.
    let calls = env_usize("GRASPGMM_BOUND_CALLS", 10_000_000);
    let rounds = env_usize("GRASPGMM_BOUND_ROUNDS", 20).max(1);
    let mut table = String::new();
    let mut bounds = String::new();
    writeln!(
        table,
        "| model | K | check | median | p99 | p99.9 | worst case | 1 kHz loop, median | cold median | cold p99 | free |"
    )
    .unwrap();
    writeln!(table, "|---|---|---|---|---|---|---|---|---|---|---|").unwrap();
    writeln!(
        bounds,
        "| model | tries (most / bound) | placements | narrow-phase calls (mean / most / bound) | budget spent |"
    )
    .unwrap();
    writeln!(bounds, "|---|---|---|---|---|").unwrap();
    for (name, model, poses) in inputs() {
        let k = model.n_components();
        for check in [false, true] {
            let config = PlannerConfig {
                check_geometry: check,
                ..PlannerConfig::for_model(&model)
            };
            let planner = Planner::with_config(model.clone(), config).expect("valid model");
            let checked = planner.geometry().is_some();
            if check && !checked {
                eprintln!("{name}: no geometry, checked plan skipped");
                continue;
            }
            let t = Instant::now();
            let r = measure(&planner, &poses, calls, rounds);
            let f = &r.per_call;
            eprintln!(
                "{name} {}: {} calls ({} queries x {}) in {:.0} s; median {:.2} p99 {:.2} \
                 p99.9 {:.2} max {:.1} worst {:.2} cold {:.2}/{:.2} µs",
                if checked { "checked" } else { "unchecked" },
                r.calls,
                r.queries,
                r.rounds,
                t.elapsed().as_secs_f64(),
                f.median,
                f.p99,
                f.p999,
                f.max,
                r.worst,
                r.cold_median,
                r.cold_p99,
            );
            let free = if checked {
                format!("{:.1}%", 100.0 * r.free as f64 / r.queries as f64)
            } else {
                "–".into()
            };
            writeln!(
                table,
                "| {name} | {k} | {} | {:.2} µs | {:.2} µs | {:.2} µs | {:.2} µs | {:.2} µs | {:.2} µs | {:.2} µs | {free} |",
                if checked { "on" } else { "off" },
                f.median,
                f.p99,
                f.p999,
                r.worst,
                r.loop_median,
                r.cold_median,
                r.cold_p99,
            )
            .unwrap();
            if checked {
                let b = planner.work_bound();
                assert!(
                    r.max_tries <= b.tries && r.max_checks <= b.placements && r.max_narrow <= b.narrow_phase,
                    "{name}: measured work beyond the bound"
                );
                writeln!(
                    bounds,
                    "| {name} | {} / {} | {} / {} | {:.1} / {} / {} | {} of {} |",
                    r.max_tries,
                    b.tries,
                    r.max_checks,
                    b.placements,
                    r.mean_narrow,
                    r.max_narrow,
                    b.narrow_phase,
                    r.exhausted,
                    r.queries
                )
                .unwrap();
            }
        }
    }
    let text = format!(
        "{table}\n{bounds}\nFrom `cargo bench -p gmm-core --bench bound`: at least {calls} calls per \
         model and setting, every query called at least {rounds} times, round-robin; worst case = the \
         largest of each query's best call; 1 kHz loop = each call after a 1 ms sleep; cold = each \
         call after streaming 64 MiB through the caches; free = share of queries planned \
         collision-free by the check.\n"
    );
    println!("{text}");
    let files = std::env::var("GRASPGMM_BOUND_README").unwrap_or_default();
    for path in files.split(',').filter(|p| !p.is_empty()) {
        let (begin, end) = ("<!-- timing:begin -->", "<!-- timing:end -->");
        let doc = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let (Some(a), Some(b)) = (doc.find(begin), doc.find(end)) else {
            panic!("{path}: no {begin} … {end} block");
        };
        let new = format!("{}{begin}\n{text}{}", &doc[..a], &doc[b..]);
        std::fs::write(path, new).unwrap_or_else(|e| panic!("{path}: {e}"));
        eprintln!("wrote the table into {path}");
    }
}
