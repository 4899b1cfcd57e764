//! A 1 kHz control loop that re-plans a grasp every tick while the object moves: what a
//! controller author copies. It prints the planning latency's percentiles at the end.
//!
//! ```text
//! cargo run --release -p gmm-core --example control_loop -- [MODEL.json] [--seconds 3] [--rate 1000]
//! ```
//! Without a model argument it plans on the model `make demo` fitted, `demo-out/model.json`
//! (looked up in the current folder, then at the workspace root), with its geometry check; when
//! there is none, on a synthetic model of the Barrett airplane's size (K = 55, position +
//! axis-angle -> spread). The loop itself is `gmm_core::control_loop`, which Python
//! reaches as `graspgmm.run_control_loop` (`graspgmm bench --control-loop`).

use gmm_core::control_loop::{conveyor, run_control_loop};
use gmm_core::synthetic::random_pose_model;
use gmm_core::{GmmModel, OrientationEncoding, Planner};
use std::path::PathBuf;

/// Where `make demo` writes its model, relative to the folder it runs in (the workspace root).
const DEMO_MODEL: &str = "demo-out/model.json";

/// The demo's model file, in the current folder or at the workspace root, if it exists.
fn demo_model() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    [PathBuf::from(DEMO_MODEL), root.join(DEMO_MODEL)]
        .into_iter()
        .find(|p| p.is_file())
}

struct Args {
    model: Option<String>,
    seconds: f64,
    rate: f64,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        model: None,
        seconds: 3.0,
        rate: 1000.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut number = |name: &str| -> Result<f64, String> {
            it.next()
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|v| v.is_finite() && *v > 0.0)
                .ok_or_else(|| format!("{name} needs a positive number"))
        };
        match a.as_str() {
            "--seconds" => args.seconds = number("--seconds")?,
            "--rate" => args.rate = number("--rate")?,
            "-h" | "--help" => {
                return Err("usage: control_loop [MODEL.json] [--seconds S] [--rate HZ]".into());
            }
            _ if !a.starts_with('-') && args.model.is_none() => args.model = Some(a),
            _ => return Err(format!("unknown argument {a:?}")),
        }
    }
    Ok(args)
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(msg) => {
            eprintln!("{msg}");
            std::process::exit(2);
        }
    };
    let path = args.model.clone().map(PathBuf::from).or_else(|| {
        let found = demo_model();
        if let Some(p) = &found {
            println!("no model file given: using the demo's model {}", p.display());
        }
        found
    });
    let model = match &path {
        Some(path) => match GmmModel::load(path) {
            Ok(m) => m,
            Err(e) => {
                eprintln!("error: {}: {e}", path.display());
                std::process::exit(1);
            }
        },
        None => {
            println!(
                "no model file given and no {DEMO_MODEL}: using a synthetic model (K = 55, position + axis-angle -> 1 joint)"
            );
            random_pose_model(55, OrientationEncoding::AxisAngle, 1, 7)
        }
    };
    let planner = match Planner::new(model) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    // The loop allocates everything it needs before its first tick.
    let report = match run_control_loop(&planner, args.rate, args.seconds, conveyor) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    println!(
        "{} plans in {:.2} s at {:.0} Hz ({} projected, {} errors); last joints {:?}",
        report.ticks, report.elapsed_s, args.rate, report.projected, report.errors, report.last_joints
    );
    println!(
        "planning latency (ns): median {}  p90 {}  p99 {}  p99.9 {}  max {}",
        report.percentile(0.5),
        report.percentile(0.9),
        report.percentile(0.99),
        report.percentile(0.999),
        report.percentile(1.0)
    );
}
