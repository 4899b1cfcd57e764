//! The query path must not touch the heap: a counting global allocator watches a million plans
//! and the nearest-grasp lookups.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use gmm_core::synthetic::{random_pose_model, SplitMix64};
use gmm_core::{OrientationEncoding, Planner, Workspace};

struct CountingAllocator;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Only this thread's allocations count: the test harness's own threads allocate freely.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn counting() -> bool {
    COUNTING.try_with(Cell::get).unwrap_or(false)
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counting() {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counting() {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn a_million_plans_allocate_nothing() {
    let mut plans = 0usize;
    let mut projected = 0usize;
    for (k, enc, dout) in [
        (55, OrientationEncoding::AxisAngle, 1),
        (40, OrientationEncoding::Euler, 8),
        (30, OrientationEncoding::Rot6, 1),
    ] {
        let planner = Planner::new(random_pose_model(k, enc, dout, 1)).unwrap();
        let mut ws = Workspace::new(&planner);
        let mut rng = SplitMix64::new(2);
        // Queries prepared up front: the generator is not under test.
        let poses: Vec<[f64; 7]> = (0..1000)
            .map(|_| {
                let q = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
                let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                [
                    0.1 * rng.normal(),
                    0.1 * rng.normal(),
                    0.1 * rng.normal(),
                    q[0] / n,
                    q[1] / n,
                    q[2] / n,
                    q[3] / n,
                ]
            })
            .collect();
        let object = [0.01, -0.02, 0.03, 0.0, 0.0, 0.0, 1.0];
        // Half the queries sit at a component mean (not projected), half anywhere (projected).
        let norm = planner.model().normalization().clone();
        let queries: Vec<Vec<f64>> = (0..1000)
            .map(|i| {
                let mu = planner.model().mean(i % k);
                (0..planner.n_query())
                    .map(|j| {
                        let z = if i % 2 == 0 { mu[j] } else { 3.0 * rng.normal() };
                        z * norm.scale[j] + norm.mean[j]
                    })
                    .collect()
            })
            .collect();
        let rounds = if enc == OrientationEncoding::AxisAngle {
            700
        } else {
            150
        };
        COUNTING.with(|c| c.set(true));
        for _ in 0..rounds {
            for (pose, q) in poses.iter().zip(&queries) {
                let g = planner.plan(pose, &object, &mut ws).unwrap();
                projected += g.plan.projected as usize;
                let p = planner.plan_query(q, &mut ws).unwrap();
                projected += p.projected as usize;
                plans += 2;
            }
            // The error path must not allocate either.
            assert!(planner.plan(&[f64::NAN; 7], &object, &mut ws).is_err());
        }
        COUNTING.with(|c| c.set(false));
    }
    assert!(plans >= 1_000_000, "{plans}");
    assert!(
        projected > 0 && projected < plans,
        "both branches exercised: {projected} of {plans}"
    );
    assert_eq!(
        ALLOCATIONS.load(Ordering::Relaxed),
        0,
        "heap allocations during {plans} plans"
    );
}

#[test]
fn checked_plans_with_fallbacks_allocate_nothing() {
    use gmm_core::synthetic::{random_hand_poses, toy_geometry};
    use gmm_core::{GmmModel, PlannerConfig};
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut checks = 0usize;
    let mut fallbacks = 0usize;
    for (dout, backoff) in [(1, 0), (3, 2)] {
        let model: GmmModel = random_pose_model(40, OrientationEncoding::AxisAngle, dout, 7)
            .with_geometry(Some(toy_geometry(dout)))
            .unwrap();
        let config = PlannerConfig {
            max_attempts: 4,
            backoff_steps: backoff,
            ..Default::default()
        };
        let planner = Planner::with_config(model, config).unwrap();
        let mut ws = Workspace::new(&planner);
        let poses = random_hand_poses(2000, 0.15, 4);
        let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        COUNTING.with(|c| c.set(true));
        for _ in 0..25 {
            for pose in &poses {
                let g = planner.plan(pose, &object, &mut ws).unwrap();
                let c = g.check.unwrap();
                checks += c.checks;
                fallbacks += (c.attempt > 1) as usize;
            }
        }
        COUNTING.with(|c| c.set(false));
    }
    assert!(fallbacks > 1000, "fallbacks exercised: {fallbacks}");
    assert_eq!(
        ALLOCATIONS.load(Ordering::Relaxed) - before,
        0,
        "heap allocations during {checks} geometry checks"
    );
}

#[test]
fn nearest_grasp_lookups_allocate_nothing() {
    use gmm_core::synthetic::random_hand_poses;
    use gmm_core::NearestGrasps;

    let model = random_pose_model(4, OrientationEncoding::Rot6, 2, 3);
    let stored = random_hand_poses(1500, 0.2, 4).concat();
    let joints = vec![0.5; 2 * 1500];
    let set = NearestGrasps::new(&model, &stored, &joints).unwrap();
    let queries = random_hand_poses(1000, 0.3, 5);
    let object = [0.1, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0];
    let mut found = 0usize;
    ALLOCATIONS.store(0, Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    for q in &queries {
        found += set.lookup(q, &object).unwrap().index;
    }
    COUNTING.with(|c| c.set(false));
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed), 0);
    assert!(found > 0);
}

#[test]
fn catalogue_plans_allocate_nothing() {
    use gmm_core::synthetic::random_hand_poses;
    use gmm_core::{CatalogPlanner, CatalogWorkspace, Planner};

    let entries = (0..20u64)
        .map(|i| {
            let model = random_pose_model(8, OrientationEncoding::Rot6, 2, i);
            (format!("object{i}"), Planner::new(model).unwrap())
        })
        .collect();
    let catalog = CatalogPlanner::new(entries).unwrap();
    let mut ws = CatalogWorkspace::new(&catalog);
    let names: Vec<String> = catalog.names().to_vec();
    let hands = random_hand_poses(2000, 0.3, 6);
    let object = [0.1, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0];
    let mut projected = 0usize;
    ALLOCATIONS.store(0, Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    for (i, h) in hands.iter().enumerate() {
        let g = catalog
            .plan(h, &names[i % names.len()], &object, &mut ws)
            .unwrap();
        projected += usize::from(g.plan.projected);
    }
    COUNTING.with(|c| c.set(false));
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed), 0);
    assert!(projected > 0);
}
