//! Random, well-conditioned models of a given size, for benchmarks, examples and tests where the
//! timing or an invariant does not depend on what the model learned. Deterministic in the seed.

use crate::encoding::OrientationEncoding;
use crate::geometry::{
    FingertipSpec, GeometrySpec, HandSpec, JointKind, JointSpec, JointValue, LinkSpec, ObjectSpec,
};
use crate::model::{GmmModel, Metadata, Normalization};

/// SplitMix64: a tiny, well-mixed generator; enough for synthetic fixtures.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A random plain-vector model: `K` components, query dims `0..dq`, outputs `dq..dq+dout`.
pub fn random_plain_model(k: usize, dq: usize, dout: usize, seed: u64) -> GmmModel {
    build(k, dq, dout, None, seed)
}

/// A random pose model: query dims are position (3) then the encoded orientation, followed by
/// `dout` finger joints. Normalization scales are those of metres and radians.
pub fn random_pose_model(k: usize, encoding: OrientationEncoding, dout: usize, seed: u64) -> GmmModel {
    build(k, 3 + encoding.dim(), dout, Some(encoding), seed)
}

fn build(k: usize, dq: usize, dout: usize, encoding: Option<OrientationEncoding>, seed: u64) -> GmmModel {
    let d = dq + dout;
    let mut rng = SplitMix64::new(seed);
    let mut priors: Vec<f64> = (0..k).map(|_| 0.2 + rng.uniform()).collect();
    let total: f64 = priors.iter().sum();
    priors.iter_mut().for_each(|p| *p /= total);
    let means: Vec<f64> = (0..k * d).map(|_| 1.5 * rng.normal()).collect();
    let mut covariances = Vec::with_capacity(k * d * d);
    for _ in 0..k {
        // Σ = B Bᵀ / d + 0.05 I: correlated but comfortably positive definite.
        let b: Vec<f64> = (0..d * d).map(|_| 0.6 * rng.normal()).collect();
        for i in 0..d {
            for j in 0..d {
                let mut v: f64 = (0..d).map(|m| b[i * d + m] * b[j * d + m]).sum::<f64>() / d as f64;
                if i == j {
                    v += 0.05;
                }
                covariances.push(v);
            }
        }
    }
    let (mean, scale) = if encoding.is_some() {
        let mean = (0..d)
            .map(|i| if i < 3 { 0.0 } else { 0.1 * rng.normal() })
            .collect();
        let scale = (0..d).map(|i| if i < 3 { 0.08 } else { 0.6 }).collect();
        (mean, scale)
    } else {
        let mean = (0..d).map(|_| rng.normal()).collect();
        let scale = (0..d).map(|_| 0.5 + rng.uniform()).collect();
        (mean, scale)
    };
    GmmModel::new(
        priors,
        means,
        covariances,
        d,
        (0..dq).collect(),
        (dq..d).collect(),
        encoding,
        Normalization { mean, scale },
        Metadata {
            hand: Some("synthetic".into()),
            object: Some("synthetic".into()),
            training_size: None,
            planner_sigma: None,
            component_sigma: None,
            extra: Default::default(),
        },
    )
    .expect("synthetic models are valid by construction")
}

fn box_points(center: [f64; 3], half: [f64; 3]) -> Vec<[f64; 3]> {
    let mut v = Vec::with_capacity(8);
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                v.push([
                    center[0] + sx * half[0],
                    center[1] + sy * half[1],
                    center[2] + sz * half[2],
                ]);
            }
        }
    }
    v
}

/// `n` hand poses `(x, y, z, qx, qy, qz, qw)`: positions normal with standard deviation `spread`
/// (m) on each axis, orientations uniform on SO(3) (a normalized Gaussian quaternion).
pub fn random_hand_poses(n: usize, spread: f64, seed: u64) -> Vec<[f64; 7]> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            let q = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
            let m = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            let p = [
                spread * rng.normal(),
                spread * rng.normal(),
                spread * rng.normal(),
            ];
            [p[0], p[1], p[2], q[0] / m, q[1] / m, q[2] / m, q[3] / m]
        })
        .collect()
}

/// A three-fingered toy hand (box links, Barrett-like proportions, hand name `"synthetic"`)
/// and a 10 cm cube at the object origin, for a model with `dout ≥ 1` outputs: output 0 spreads
/// fingers 1 and 2 (finger 2 follows, mirrored), further outputs flex the fingers.
pub fn toy_geometry(dout: usize) -> GeometrySpec {
    let identity = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    let mut links = vec![LinkSpec {
        name: "palm".into(),
        hulls: vec![box_points([0.0, 0.0, -0.02], [0.04, 0.04, 0.02])],
        triangles: vec![],
    }];
    let mut joints = Vec::new();
    let mut fingertips = Vec::new();
    // sin(22.5°): the quaternion x of a 45° tilt about x, inwards for every finger.
    let tilt = [
        0.382_683_432_365_089_8,
        0.382_683_432_365_089_8,
        -0.382_683_432_365_089_8,
    ];
    for f in 0..3 {
        let base = links.len();
        let x = [-0.025, 0.025, 0.0][f];
        let y = [-0.02, -0.02, 0.03][f];
        links.push(LinkSpec {
            name: format!("f{f}_proximal"),
            hulls: vec![box_points([0.0, 0.0, 0.035], [0.01, 0.01, 0.035])],
            triangles: vec![],
        });
        links.push(LinkSpec {
            name: format!("f{f}_distal"),
            hulls: vec![box_points([0.0, 0.0, 0.025], [0.008, 0.008, 0.025])],
            triangles: vec![],
        });
        let spread = match f {
            0 => JointValue::Output(0),
            1 => JointValue::Follow {
                joint: 0,
                ratio: -1.0,
                offset: 0.0,
            },
            _ => JointValue::Constant(0.0),
        };
        let flex = if dout > 1 {
            JointValue::Output(1 + f % (dout - 1))
        } else {
            JointValue::Constant(0.2)
        };
        joints.push(JointSpec {
            name: format!("f{f}_spread"),
            kind: JointKind::Revolute,
            parent: 0,
            child: base,
            origin: [x, y, 0.0, 0.0, 0.0, 0.0, 1.0],
            axis: [0.0, 0.0, 1.0],
            lower: -3.2,
            upper: 3.2,
            value: spread,
        });
        joints.push(JointSpec {
            name: format!("f{f}_flex"),
            kind: JointKind::Revolute,
            parent: base,
            child: base + 1,
            // The distal link starts tilted inwards by 45°, like the Barrett's fixed offset.
            origin: [
                0.0,
                0.0,
                0.07,
                tilt[f],
                0.0,
                0.0,
                (1.0 - tilt[f] * tilt[f]).sqrt(),
            ],
            axis: [1.0, 0.0, 0.0],
            lower: -3.2,
            upper: 3.2,
            value: flex,
        });
        fingertips.push(FingertipSpec {
            name: format!("f{f}"),
            link: base + 1,
            point: [0.0, 0.0, 0.05],
        });
    }
    GeometrySpec {
        hand: HandSpec {
            name: "synthetic".into(),
            root_in_palm: identity,
            links,
            joints,
            fingertips,
        },
        object: ObjectSpec {
            name: "cube".into(),
            hulls: vec![box_points([0.0; 3], [0.05; 3])],
            triangles: vec![],
        },
    }
}
