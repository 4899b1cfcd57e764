//! A libFuzzer-free fuzz harness for the model loader and the planner: a seeded generator with
//! structure-aware mutation, so a run is reproducible from its seed alone and needs no nightly
//! toolchain.
//!
//! ```text
//! cargo run --release -p gmm-core --example fuzz -- --inputs 10000000 --seed 1
//! ```
//!
//! Each input is one of: model JSON (a small valid model, with or without geometry, mutated
//! byte-wise or in its JSON structure, or random bytes) loaded and, when it loads, planned with;
//! poses, queries and encoded orientations with extreme components (huge, tiny, subnormal,
//! signed zeros, bounds ± one ulp) planned on small valid models; planner settings with extreme
//! values. Every call is wrapped in `catch_unwind`. Printed: inputs, accepted, rejected by error
//! kind, panics, and NaN answers (an `Ok` holding a non-finite number). The exit status is 1 when
//! there was a panic or a NaN answer.

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;

use gmm_core::synthetic::{random_plain_model, random_pose_model, toy_geometry, SplitMix64};
use gmm_core::{GmmModel, OrientationEncoding, Planner, PlannerConfig, Workspace, MAX_POSITION, MAX_QUERY};
use serde_json::Value;

/// What a run found.
#[derive(Debug, Default, Clone)]
pub struct Counts {
    /// Inputs tried.
    pub inputs: u64,
    /// Inputs every call accepted, with finite answers.
    pub accepted: u64,
    /// Inputs refused, by the first error's kind (`ModelError::Json`, `QueryError::OutOfRange`...).
    pub rejected: BTreeMap<String, u64>,
    /// The first message of each rejection kind, to show that each is a clear error.
    pub samples: BTreeMap<String, String>,
    /// Inputs on which a call panicked.
    pub panics: u64,
    /// Inputs on which a call returned `Ok` with a non-finite number in the answer.
    pub nan_answers: u64,
    /// First few panic messages and NaN answers, to reproduce them.
    pub examples: Vec<String>,
}

impl Counts {
    fn note(&mut self, what: String) {
        if self.examples.len() < 10 {
            self.examples.push(what);
        }
    }
}

/// The error kind of a `Debug`-printed error: `Json { field: .. }` becomes `Json`, and
/// `Config(OutOfRange { .. })` becomes `Config(OutOfRange)`.
fn kind(prefix: &str, debug: &str) -> String {
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let outer = ident(debug);
    let rest = &debug[outer.len()..];
    match rest.strip_prefix('(') {
        Some(inner) if inner.starts_with(|c: char| c.is_ascii_uppercase()) => {
            format!("{prefix}::{outer}({})", ident(inner))
        }
        _ => format!("{prefix}::{outer}"),
    }
}

/// The outcome of one input.
enum Outcome {
    Accepted,
    /// The error's kind and message.
    Rejected(String, String),
    NanAnswer(String),
}

fn rejected(prefix: &str, e: &(impl std::fmt::Debug + std::fmt::Display)) -> Outcome {
    Outcome::Rejected(kind(prefix, &format!("{e:?}")), e.to_string())
}

/// Extreme and ordinary values, all finite.
fn value(rng: &mut SplitMix64) -> f64 {
    let sign = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
    let v = match rng.next_u64() % 16 {
        0 => 0.0,
        1 => f64::MIN_POSITIVE * rng.uniform(), // subnormal
        2 => 5e-324,
        3 => f64::MAX * rng.uniform().max(1e-3),
        4 => 1e308,
        5 => 10f64.powi((rng.next_u64() % 617) as i32 - 308),
        6 => MAX_POSITION,
        7 => next_up(MAX_POSITION),
        8 => MAX_QUERY * (1.0 + 1e-15),
        9 => 1e200,
        10 => 1e-200,
        _ => rng.normal() * [0.01, 0.1, 1.0, 10.0][(rng.next_u64() % 4) as usize],
    };
    sign * v
}

fn next_up(x: f64) -> f64 {
    f64::from_bits(x.to_bits() + 1)
}

/// A pose: ordinary, or with some extreme components (quaternion normalized or not).
fn pose(rng: &mut SplitMix64) -> [f64; 7] {
    let mut p = [0.0; 7];
    for v in &mut p[..3] {
        *v = 0.1 * rng.normal();
    }
    let q = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-300);
    for (o, v) in p[3..].iter_mut().zip(q) {
        *o = v / n;
    }
    match rng.next_u64() % 8 {
        0..=3 => {}
        4 | 5 => {
            let i = (rng.next_u64() % 3) as usize;
            p[i] = value(rng);
        }
        6 => {
            for v in &mut p {
                *v = value(rng);
            }
        }
        _ => {
            let i = (rng.next_u64() % 7) as usize;
            p[i] = value(rng);
        }
    }
    p
}

fn vector(rng: &mut SplitMix64, n: usize, out: &mut [f64; 12]) {
    // Half ordinary, a quarter with some extreme entries, a quarter all extreme.
    let mode = rng.next_u64() % 4;
    for v in out.iter_mut().take(n) {
        *v = match mode {
            0 | 1 => rng.normal(),
            2 if rng.next_u64() % 3 != 0 => rng.normal(),
            _ => value(rng),
        };
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// The planners fuzzed with poses and queries, and the seed models' JSON.
struct Fixtures {
    planners: Vec<(Planner, Workspace)>,
    seeds: Vec<Value>,
}

fn fixtures() -> Fixtures {
    let mut models = Vec::new();
    for (i, enc) in OrientationEncoding::ALL.into_iter().enumerate() {
        models.push(random_pose_model(3 + i, enc, 2, 11 + i as u64));
        let geo = random_pose_model(4, enc, 2, 21 + i as u64)
            .with_geometry(Some(toy_geometry(2)))
            .expect("the toy geometry fits");
        models.push(geo);
    }
    models.push(random_plain_model(3, 4, 1, 31));
    let seeds = models
        .iter()
        .map(|m| serde_json::from_str(&m.to_json()).expect("to_json writes JSON"))
        .collect();
    let mut planners = Vec::new();
    for m in &models {
        for config in [
            PlannerConfig::for_model(m),
            PlannerConfig {
                sigma: 0.3,
                max_attempts: 3,
                backoff_steps: 2,
                ..PlannerConfig::default()
            },
        ] {
            let p = Planner::with_config(m.clone(), config).expect("valid fixtures");
            let ws = Workspace::new(&p);
            planners.push((p, ws));
        }
    }
    Fixtures { planners, seeds }
}

/// Plans one pose pair and one query, checking that every `Ok` is finite.
fn plan_once(p: &Planner, ws: &mut Workspace, rng: &mut SplitMix64) -> Outcome {
    let mut first_error: Option<Outcome> = None;
    if p.orientation_encoding().is_some() {
        let (hand, object) = (pose(rng), pose(rng));
        match p.plan(&hand, &object, ws) {
            Ok(g) => {
                let mut ok = finite(&g.hand_pose)
                    && g.plan.mahalanobis.is_finite()
                    && g.plan.membership.is_finite()
                    && finite(ws.joints())
                    && finite(ws.joints_cov());
                if let Some(c) = g.check {
                    ok &= c.clearance.is_finite() && c.backoff.is_finite();
                }
                if !ok {
                    return Outcome::NanAnswer(format!("plan({hand:?}, {object:?}) = {g:?}"));
                }
            }
            Err(e) => first_error = Some(rejected("QueryError", &e)),
        }
    }
    let mut q = [0.0; 12];
    vector(rng, p.n_query(), &mut q);
    let q = &q[..p.n_query()];
    match p.plan_query(q, ws) {
        Ok(plan) => {
            let ok = plan.mahalanobis.is_finite()
                && plan.membership.is_finite()
                && finite(ws.query_star())
                && finite(ws.joints())
                && finite(ws.joints_cov());
            if !ok {
                return Outcome::NanAnswer(format!("plan_query({q:?}) = {plan:?}"));
            }
        }
        Err(e) => {
            first_error.get_or_insert_with(|| rejected("QueryError", &e));
        }
    }
    if p.geometry().is_some() {
        let palm = pose(rng);
        let mut outputs = [0.0; 12];
        vector(rng, p.n_outputs(), &mut outputs);
        match p.check_placement(&palm, &outputs[..p.n_outputs()], ws) {
            Ok(c) if !c.is_finite() => {
                return Outcome::NanAnswer(format!("check_placement({palm:?}) = {c}"));
            }
            Ok(_) => {}
            Err(e) => {
                first_error.get_or_insert_with(|| rejected("QueryError", &e));
            }
        }
    }
    first_error.unwrap_or(Outcome::Accepted)
}

fn decode_once(rng: &mut SplitMix64) -> Outcome {
    let enc = OrientationEncoding::ALL[(rng.next_u64() % 3) as usize];
    let mut v = [0.0; 12];
    vector(rng, 6, &mut v);
    match rng.next_u64() % 4 {
        0 => {
            let first = [0.5 * v[0], 0.5 * v[1], 0.5 * v[2]];
            v[3..6].copy_from_slice(&first); // parallel rot6 columns
        }
        1 => v[..3].fill(0.0),
        _ => {}
    }
    match enc.decode(&v[..enc.dim()]) {
        Ok(q) => {
            let c = q.coords;
            if !(finite(c.as_slice()) && (c.norm() - 1.0).abs() < 1e-9) {
                return Outcome::NanAnswer(format!("decode({enc:?}, {v:?}) = {q:?}"));
            }
            Outcome::Accepted
        }
        Err(e) => rejected("QueryError", &e),
    }
}

fn config_once(fx: &Fixtures, rng: &mut SplitMix64) -> Outcome {
    let (p, _) = &fx.planners[(rng.next_u64() % fx.planners.len() as u64) as usize];
    let pick = |rng: &mut SplitMix64, ordinary: f64| {
        if rng.next_u64() % 3 == 0 {
            value(rng)
        } else {
            ordinary
        }
    };
    let config = PlannerConfig {
        sigma: pick(rng, 1.0),
        trust_radii: rng.next_u64() & 1 == 0,
        check_geometry: rng.next_u64() & 1 == 0,
        max_attempts: (rng.next_u64() % 20) as usize,
        max_penetration: pick(rng, 5e-4),
        clearance_horizon: pick(rng, 5e-3),
        backoff_steps: (rng.next_u64() % 11) as usize,
        backoff_margin: pick(rng, 2e-3),
        max_narrow_phase: (rng.next_u64() % 200) as usize,
    };
    match Planner::with_config(p.model().clone(), config) {
        Ok(planner) => {
            let mut ws = Workspace::new(&planner);
            plan_once(&planner, &mut ws, rng)
        }
        Err(e) => rejected("PlannerError", &e),
    }
}

/// A random node of `v` (depth-first, each node with some chance).
fn random_node<'a>(v: &'a mut Value, rng: &mut SplitMix64) -> &'a mut Value {
    let stop = rng.next_u64() % 4 == 0;
    let n = match &*v {
        Value::Array(a) => a.len(),
        Value::Object(o) => o.len(),
        _ => 0,
    };
    if stop || n == 0 {
        return v;
    }
    let i = (rng.next_u64() % n as u64) as usize;
    match v {
        Value::Array(a) => random_node(&mut a[i], rng),
        Value::Object(o) => {
            let key = o.keys().nth(i).cloned().unwrap_or_default();
            random_node(o.get_mut(&key).expect("the key exists"), rng)
        }
        _ => unreachable!("leaves returned above"),
    }
}

/// A random number node of `v`, when one is reached.
fn random_number<'a>(v: &'a mut Value, rng: &mut SplitMix64) -> Option<&'a mut Value> {
    match v {
        Value::Number(_) => Some(v),
        Value::Array(a) if !a.is_empty() => {
            let i = (rng.next_u64() % a.len() as u64) as usize;
            random_number(&mut a[i], rng)
        }
        Value::Object(o) if !o.is_empty() => {
            let i = (rng.next_u64() % o.len() as u64) as usize;
            let key = o.keys().nth(i).cloned().unwrap_or_default();
            random_number(o.get_mut(&key).expect("the key exists"), rng)
        }
        _ => None,
    }
}

fn mutate_structure(v: &mut Value, rng: &mut SplitMix64) {
    for _ in 0..1 + rng.next_u64() % 3 {
        match rng.next_u64() % 8 {
            0..=2 => {
                if let Some(n) = random_number(v, rng) {
                    let x = value(rng);
                    *n = serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number);
                }
            }
            3 => {
                let node = random_node(v, rng);
                *node = match rng.next_u64() % 6 {
                    0 => Value::Null,
                    1 => Value::from("x"),
                    2 => Value::Array(vec![]),
                    3 => Value::Object(Default::default()),
                    4 => Value::from(u64::MAX),
                    _ => Value::from(-1),
                };
            }
            4 => {
                if let Value::Object(o) = random_node(v, rng) {
                    o.insert("unexpected_key".into(), Value::from(1));
                }
            }
            5 => {
                if let Value::Object(o) = random_node(v, rng) {
                    if let Some(key) = o.keys().next().cloned() {
                        o.remove(&key);
                    }
                }
            }
            6 => {
                if let Value::Array(a) = random_node(v, rng) {
                    if let Some(x) = a.first().cloned() {
                        a.push(x);
                    }
                }
            }
            _ => {
                if let Value::Array(a) = random_node(v, rng) {
                    a.pop();
                }
            }
        }
    }
}

fn mutate_bytes(bytes: &mut Vec<u8>, rng: &mut SplitMix64) {
    for _ in 0..1 + rng.next_u64() % 4 {
        let n = bytes.len().max(1) as u64;
        let at = (rng.next_u64() % n) as usize;
        match rng.next_u64() % 5 {
            0 if !bytes.is_empty() => bytes[at] = rng.next_u64() as u8,
            1 => bytes.insert(
                at.min(bytes.len()),
                b"0123456789.eE-+[]{},:\"nul"[(rng.next_u64() % 25) as usize],
            ),
            2 if !bytes.is_empty() => {
                let end = (at + (rng.next_u64() % 16) as usize).min(bytes.len());
                bytes.drain(at..end);
            }
            3 => bytes.truncate(at),
            _ => {
                let end = (at + (rng.next_u64() % 32) as usize).min(bytes.len());
                let chunk = bytes[at.min(end)..end].to_vec();
                bytes.splice(at.min(bytes.len())..at.min(bytes.len()), chunk);
            }
        }
    }
}

fn load_once(fx: &Fixtures, rng: &mut SplitMix64) -> Outcome {
    let seed = &fx.seeds[(rng.next_u64() % fx.seeds.len() as u64) as usize];
    let bytes = match rng.next_u64() % 8 {
        0..=3 => {
            let mut v = seed.clone();
            mutate_structure(&mut v, rng);
            v.to_string().into_bytes()
        }
        4..=6 => {
            let mut b = seed.to_string().into_bytes();
            mutate_bytes(&mut b, rng);
            b
        }
        _ => (0..rng.next_u64() % 256).map(|_| rng.next_u64() as u8).collect(),
    };
    // The loader reads text; bytes that are not UTF-8 go through `load` in the real API, which
    // refuses them before parsing (the same check as here).
    let Ok(text) = String::from_utf8(bytes) else {
        return Outcome::Rejected("ModelError::Json (not UTF-8)".into(), "not UTF-8 text".into());
    };
    let model = match GmmModel::from_json(&text) {
        Ok(m) => m,
        Err(e) => return rejected("ModelError", &e),
    };
    let planner = match Planner::new(model) {
        Ok(p) => p,
        Err(e) => return rejected("ModelError", &e),
    };
    let mut ws = Workspace::new(&planner);
    plan_once(&planner, &mut ws, rng)
}

/// Runs `inputs` inputs from `seed`: about 8% loader inputs, 2% settings, 10% orientations, the
/// rest poses and queries.
pub fn run(inputs: u64, seed: u64) -> Counts {
    static LAST_PANIC: Mutex<String> = Mutex::new(String::new());
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(|info| {
        if let Ok(mut m) = LAST_PANIC.lock() {
            *m = info.to_string();
        }
    }));
    let mut fx = fixtures();
    let mut counts = Counts::default();
    let mut rng = SplitMix64::new(seed);
    for i in 0..inputs {
        // One generator per input: input `i` of seed `s` replays alone.
        let mut r = SplitMix64::new(rng.next_u64());
        let pick = r.next_u64() % 100;
        let outcome = catch_unwind(AssertUnwindSafe(|| match pick {
            0..=7 => load_once(&fx, &mut r),
            8..=9 => config_once(&fx, &mut r),
            10..=19 => decode_once(&mut r),
            _ => {
                let j = (r.next_u64() % fx.planners.len() as u64) as usize;
                let (p, ws) = &mut fx.planners[j];
                plan_once(p, ws, &mut r)
            }
        }));
        counts.inputs += 1;
        match outcome {
            Ok(Outcome::Accepted) => counts.accepted += 1,
            Ok(Outcome::Rejected(k, message)) => {
                counts.samples.entry(k.clone()).or_insert(message);
                *counts.rejected.entry(k).or_default() += 1;
            }
            Ok(Outcome::NanAnswer(what)) => {
                counts.nan_answers += 1;
                counts.note(format!("input {i}: NaN answer: {what}"));
            }
            Err(_) => {
                counts.panics += 1;
                let msg = LAST_PANIC.lock().map(|m| m.clone()).unwrap_or_default();
                counts.note(format!("input {i}: panic: {msg}"));
            }
        }
    }
    std::panic::set_hook(previous);
    counts
}

#[allow(dead_code)] // the smoke test includes this file as a module and calls `run` only
fn main() {
    let mut inputs = 100_000u64;
    let mut seed = 1u64;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut number = |name: &str| -> u64 {
            match it.next().and_then(|v| v.parse().ok()) {
                Some(v) => v,
                None => {
                    eprintln!("fuzz: {name} needs a non-negative integer");
                    std::process::exit(2);
                }
            }
        };
        match a.as_str() {
            "--inputs" => inputs = number("--inputs"),
            "--seed" => seed = number("--seed"),
            _ => {
                eprintln!("usage: fuzz [--inputs N] [--seed S]");
                std::process::exit(2);
            }
        }
    }
    let start = std::time::Instant::now();
    let c = run(inputs, seed);
    println!(
        "seed {seed}: {} inputs in {:.1} s",
        c.inputs,
        start.elapsed().as_secs_f64()
    );
    println!("accepted     {}", c.accepted);
    let rejected: u64 = c.rejected.values().sum();
    println!("rejected     {rejected}");
    for (k, n) in &c.rejected {
        println!("  {k:<40} {n:>10}  e.g. {}", c.samples[k]);
    }
    println!("panics       {}", c.panics);
    println!("NaN answers  {}", c.nan_answers);
    for e in &c.examples {
        println!("{e}");
    }
    if c.panics > 0 || c.nan_answers > 0 {
        std::process::exit(1);
    }
}
