//! The geometry section of a model file (`docs/geometry-format.md`): the hand's kinematic chain,
//! its link collision hulls and the object's collision hulls.
//!
//! [`GeometrySpec`] is the file's layout, checked by [`GeometrySpec::validate`] when a model is
//! built or loaded; the planner compiles it into parry shapes ([`crate::collision`]).

use serde::{Deserialize, Serialize};

use crate::error::ModelError;
use crate::QUATERNION_NORM_TOLERANCE;

/// The hand and object geometry that travels with a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometrySpec {
    /// The hand's chain, link hulls and fingertips.
    pub hand: HandSpec,
    /// The object's hulls.
    pub object: ObjectSpec,
}

/// The hand: kinematic chain, link hulls and fingertip points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    /// Hand name; equals the model's `metadata.hand` when that is set.
    pub name: String,
    /// Pose of the root link frame in the palm frame, `(x, y, z, qx, qy, qz, qw)`.
    pub root_in_palm: [f64; 7],
    /// `links[0]` is the root.
    pub links: Vec<LinkSpec>,
    /// In topological order.
    pub joints: Vec<JointSpec>,
    /// Points whose distance to the object a check reports; none by default.
    #[serde(default)]
    pub fingertips: Vec<FingertipSpec>,
}

/// One link and its collision hulls (link frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSpec {
    /// Link name (the URDF's).
    pub name: String,
    /// Convex hulls, each at least 4 points `(x, y, z)` spanning a volume; none for a link that
    /// cannot touch the object.
    #[serde(default)]
    pub hulls: Vec<Vec<[f64; 3]>>,
    /// Optional: each hull's surface as outward triangles of point indices, one list per hull
    /// (no lists, or an empty one: the planner builds that hull itself). Checked on load; it
    /// saves the compile the hull search, most of a model's load time.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub triangles: Vec<Vec<[u32; 3]>>,
}

/// How a joint moves its child.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    /// Turns the child about `axis` by the joint value (rad).
    Revolute,
    /// Moves the child along `axis` by the joint value (m).
    Prismatic,
    /// Does not move: the child stays at `origin`.
    Fixed,
}

/// Where a joint's value comes from when the hand is placed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointValue {
    /// Output `i` of the model's regression.
    Output(usize),
    /// A fixed pre-grasp value.
    Constant(f64),
    /// `ratio · value(joint) + offset`, where `joint` is an `output` or `constant` joint.
    Follow {
        /// Index of the leading joint (an `output` or `constant` joint).
        joint: usize,
        /// Factor on the leader's value.
        ratio: f64,
        /// Added after the factor.
        offset: f64,
    },
}

// `{"follow": j, "ratio": r, "offset": o}` is a flat object, not `{"follow": {...}}`: serde's
// externally tagged enums cannot say that, so `JointValue` goes through this shape on the wire.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointValueWire {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    output: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    constant: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    follow: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ratio: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    offset: Option<f64>,
}

/// A joint of the chain (URDF conventions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// Joint name (the URDF's).
    pub name: String,
    /// How the joint moves its child.
    pub kind: JointKind,
    /// Index of the parent link: the root or an earlier joint's child.
    pub parent: usize,
    /// Index of the child link, placed by this joint only.
    pub child: usize,
    /// Child frame in the parent frame at value 0.
    pub origin: [f64; 7],
    /// Axis of motion in the child frame, normalized by validation; `z` by default.
    #[serde(default = "default_axis")]
    pub axis: [f64; 3],
    /// Lower limit: values are clamped into `lower..=upper` (not for fixed joints).
    #[serde(default)]
    pub lower: f64,
    /// Upper limit.
    #[serde(default)]
    pub upper: f64,
    /// Where the joint's value comes from.
    #[serde(with = "joint_value_wire")]
    pub value: JointValue,
}

fn default_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

mod joint_value_wire {
    use super::{JointValue, JointValueWire};
    use serde::{de::Error, Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &JointValue, s: S) -> Result<S::Ok, S::Error> {
        let mut w = JointValueWire {
            output: None,
            constant: None,
            follow: None,
            ratio: None,
            offset: None,
        };
        match *v {
            JointValue::Output(i) => w.output = Some(i),
            JointValue::Constant(c) => w.constant = Some(c),
            JointValue::Follow { joint, ratio, offset } => {
                w.follow = Some(joint);
                w.ratio = Some(ratio);
                w.offset = Some(offset);
            }
        }
        w.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<JointValue, D::Error> {
        let w = JointValueWire::deserialize(d)?;
        match (w.output, w.constant, w.follow) {
            (Some(i), None, None) if w.ratio.is_none() && w.offset.is_none() => Ok(JointValue::Output(i)),
            (None, Some(c), None) if w.ratio.is_none() && w.offset.is_none() => Ok(JointValue::Constant(c)),
            (None, None, Some(joint)) => Ok(JointValue::Follow {
                joint,
                ratio: w.ratio.ok_or_else(|| D::Error::missing_field("ratio"))?,
                offset: w.offset.unwrap_or(0.0),
            }),
            _ => Err(D::Error::custom(
                "expected exactly one of {\"output\": i}, {\"constant\": v} or {\"follow\": j, \"ratio\": r, \"offset\": o}",
            )),
        }
    }
}

/// A point on a link whose distance to the object is reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingertipSpec {
    /// Fingertip name.
    pub name: String,
    /// Index of the link it sits on.
    pub link: usize,
    /// The point in that link's frame (m).
    pub point: [f64; 3],
}

/// The object's collision shape: a union of convex hulls in the object frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Object name.
    pub name: String,
    /// Convex hulls in the object frame, at least one, each at least 4 points spanning a volume.
    pub hulls: Vec<Vec<[f64; 3]>>,
    /// Optional: each hull's outward triangles, as for [`LinkSpec::triangles`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub triangles: Vec<Vec<[u32; 3]>>,
}

fn err(field: impl Into<String>, reason: impl Into<String>) -> ModelError {
    ModelError::Geometry {
        field: field.into(),
        reason: reason.into(),
    }
}

/// Every number of the section (lengths in metres, joint values, ratios) is finite and at most
/// [`MAX_POSITION`](crate::MAX_POSITION) in magnitude, so that forward kinematics cannot overflow.
fn finite(field: &str, v: &[f64]) -> Result<(), ModelError> {
    if !v.iter().all(|x| x.is_finite()) {
        return Err(err(field, "contains NaN or infinity"));
    }
    match v.iter().find(|x| x.abs() > crate::MAX_POSITION) {
        Some(x) => Err(err(
            field,
            format!(
                "value {} is beyond the supported magnitude {:e}",
                crate::error::num(*x),
                crate::MAX_POSITION
            ),
        )),
        None => Ok(()),
    }
}

/// Checks a pose's numbers and normalizes its quaternion in place.
fn check_pose(field: &str, p: &mut [f64; 7]) -> Result<(), ModelError> {
    finite(field, p)?;
    let n = (p[3] * p[3] + p[4] * p[4] + p[5] * p[5] + p[6] * p[6]).sqrt();
    if (n - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(err(
            field,
            format!("quaternion has norm {n}, expected 1 (x, y, z, w)"),
        ));
    }
    for q in &mut p[3..] {
        *q /= n;
    }
    Ok(())
}

/// A hull needs four points that span a volume. Only the span is tested here: building the hull
/// took half of a model's load time, and the planner's compile builds it once (and reports the
/// rare point set that passes this test but that parry's builder still rejects).
fn check_hull(field: &str, pts: &[[f64; 3]]) -> Result<(), ModelError> {
    if pts.len() < 4 {
        return Err(err(
            field,
            format!("a hull needs at least 4 points, found {}", pts.len()),
        ));
    }
    for p in pts {
        finite(field, p)?;
    }
    if !crate::hull::points_span_volume(pts) {
        return Err(err(field, "the points are coplanar or degenerate (no volume)"));
    }
    Ok(())
}

/// A link's or the object's hulls and their optional triangles (`field` is the owner's path).
fn check_hulls(field: &str, hulls: &[Vec<[f64; 3]>], triangles: &[Vec<[u32; 3]>]) -> Result<(), ModelError> {
    for (j, hull) in hulls.iter().enumerate() {
        check_hull(&format!("{field}.hulls[{j}]"), hull)?;
    }
    if triangles.is_empty() {
        return Ok(());
    }
    if triangles.len() != hulls.len() {
        return Err(err(
            format!("{field}.triangles"),
            format!("{} lists for {} hulls", triangles.len(), hulls.len()),
        ));
    }
    for (j, (hull, tris)) in hulls
        .iter()
        .zip(triangles)
        .enumerate()
        .filter(|(_, (_, t))| !t.is_empty())
    {
        crate::hull::check_triangles(hull, tris).map_err(|r| err(format!("{field}.triangles[{j}]"), r))?;
    }
    Ok(())
}

impl GeometrySpec {
    /// Parses the section from JSON text (not yet validated against a model: see
    /// [`GmmModel::with_geometry`](crate::GmmModel::with_geometry)). Errors with
    /// [`ModelError::Json`] naming the path of the malformed field.
    pub fn from_json(text: &str) -> Result<Self, ModelError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        serde_path_to_error::deserialize(de).map_err(|e| ModelError::Json {
            field: format!("geometry.{}", e.path()),
            message: e.inner().to_string(),
        })
    }

    /// The section as JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Validates the section against a model with `n_outputs` regressed joints and (if set) the
    /// hand name of its metadata; normalizes quaternions and axes. Errors with
    /// [`ModelError::Geometry`] naming the field (also for a number beyond
    /// [`MAX_POSITION`](crate::MAX_POSITION) in magnitude).
    pub fn validate(&mut self, n_outputs: usize, hand_name: Option<&str>) -> Result<(), ModelError> {
        let h = &mut self.hand;
        if let Some(name) = hand_name {
            if name != h.name {
                return Err(err(
                    "geometry.hand.name",
                    format!("is {:?} but the model's metadata says hand {:?}", h.name, name),
                ));
            }
        }
        check_pose("geometry.hand.root_in_palm", &mut h.root_in_palm)?;
        let nl = h.links.len();
        if nl == 0 {
            return Err(err("geometry.hand.links", "needs at least the root link"));
        }
        for (i, l) in h.links.iter().enumerate() {
            let field = format!("geometry.hand.links[{i}]");
            check_hulls(&field, &l.hulls, &l.triangles)?;
        }
        if h.joints.len() != nl - 1 {
            return Err(err(
                "geometry.hand.joints",
                format!("{} links need {} joints, found {}", nl, nl - 1, h.joints.len()),
            ));
        }
        // Topological order: a joint's parent is the root or an earlier joint's child.
        let mut placed = vec![false; nl];
        placed[0] = true;
        let kinds: Vec<_> = h.joints.iter().map(|j| j.value).collect();
        for (i, j) in h.joints.iter_mut().enumerate() {
            let f = |s: &str| format!("geometry.hand.joints[{i}].{s}");
            if j.parent >= nl || !placed[j.parent] {
                return Err(err(
                    f("parent"),
                    format!("link {} is not the root or an earlier joint's child", j.parent),
                ));
            }
            if j.child >= nl || placed[j.child] {
                return Err(err(
                    f("child"),
                    format!("link {} is out of range or already placed", j.child),
                ));
            }
            placed[j.child] = true;
            check_pose(&f("origin"), &mut j.origin)?;
            finite(&f("axis"), &j.axis)?;
            finite(&f("lower"), &[j.lower, j.upper])?;
            if j.kind != JointKind::Fixed {
                let n = (j.axis[0] * j.axis[0] + j.axis[1] * j.axis[1] + j.axis[2] * j.axis[2]).sqrt();
                if n < 1e-9 {
                    return Err(err(f("axis"), "is zero"));
                }
                for a in &mut j.axis {
                    *a /= n;
                }
                if j.lower > j.upper {
                    return Err(err(f("lower"), format!("lower {} > upper {}", j.lower, j.upper)));
                }
            }
            match j.value {
                JointValue::Output(o) if o >= n_outputs => {
                    return Err(err(
                        f("value"),
                        format!("output {o} but the model has {n_outputs} outputs"),
                    ));
                }
                JointValue::Constant(c) if !c.is_finite() => {
                    return Err(err(f("value"), "constant is not finite"))
                }
                JointValue::Constant(c) => finite(&f("value"), &[c])?,
                JointValue::Follow { joint, ratio, offset } => {
                    if joint >= kinds.len() || matches!(kinds[joint], JointValue::Follow { .. }) {
                        return Err(err(
                            f("value"),
                            format!("follows joint {joint}, which is not an output or constant joint"),
                        ));
                    }
                    finite(&f("value"), &[ratio, offset])?;
                }
                _ => {}
            }
        }
        for (i, t) in h.fingertips.iter().enumerate() {
            if t.link >= nl {
                return Err(err(
                    format!("geometry.hand.fingertips[{i}].link"),
                    format!("no link {}", t.link),
                ));
            }
            finite(&format!("geometry.hand.fingertips[{i}].point"), &t.point)?;
        }
        if self.object.hulls.is_empty() {
            return Err(err("geometry.object.hulls", "needs at least one hull"));
        }
        check_hulls("geometry.object", &self.object.hulls, &self.object.triangles)?;
        Ok(())
    }
}

/// Small geometry sections for the tests of the modules that compile them.
#[cfg(test)]
pub(crate) mod fixtures {
    use super::*;

    pub(crate) fn cube(c: [f64; 3], h: f64) -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    v.push([c[0] + sx * h, c[1] + sy * h, c[2] + sz * h]);
                }
            }
        }
        v
    }

    /// A one-finger "hand": a 2 cm palm cube and a 1 cm fingertip cube on a revolute joint.
    pub(crate) fn toy_spec() -> GeometrySpec {
        GeometrySpec {
            hand: HandSpec {
                name: "toy".into(),
                root_in_palm: [0.0, 0.0, -0.01, 0.0, 0.0, 0.0, 1.0],
                links: vec![
                    LinkSpec {
                        name: "palm".into(),
                        hulls: vec![cube([0.0; 3], 0.01)],
                        triangles: vec![],
                    },
                    LinkSpec {
                        name: "tip".into(),
                        hulls: vec![cube([0.05, 0.0, 0.0], 0.005)],
                        triangles: vec![],
                    },
                ],
                joints: vec![JointSpec {
                    name: "j".into(),
                    kind: JointKind::Revolute,
                    parent: 0,
                    child: 1,
                    origin: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                    axis: [0.0, 0.0, 1.0],
                    lower: -1.0,
                    upper: 1.0,
                    value: JointValue::Output(0),
                }],
                fingertips: vec![FingertipSpec {
                    name: "tip".into(),
                    link: 1,
                    point: [0.055, 0.0, 0.0],
                }],
            },
            object: ObjectSpec {
                name: "cube".into(),
                hulls: vec![cube([0.0, 0.0, 0.1], 0.05)],
                triangles: vec![],
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::fixtures::toy_spec;

    #[test]
    fn triangles_must_match_their_hulls() {
        let mut s = toy_spec();
        s.object.triangles = vec![vec![]; 2];
        let e = s.validate(1, None).unwrap_err().to_string();
        assert!(
            e.contains("geometry.object.triangles") && e.contains("2 lists for 1 hulls"),
            "{e}"
        );
        // A cube's 12 outward triangles, then one of them turned over.
        let cube = [
            [0, 1, 2],
            [1, 3, 2],
            [4, 6, 5],
            [5, 6, 7],
            [0, 4, 1],
            [1, 4, 5],
            [2, 3, 6],
            [3, 7, 6],
            [0, 2, 4],
            [2, 6, 4],
            [1, 5, 3],
            [3, 5, 7],
        ];
        let mut s = toy_spec();
        s.hand.links[1].triangles = vec![cube.to_vec()];
        s.validate(1, None).unwrap();
        s.hand.links[1].triangles[0][4] = [0, 1, 4];
        let e = s.validate(1, None).unwrap_err().to_string();
        assert!(e.contains("geometry.hand.links[1].triangles[0]"), "{e}");
    }

    #[test]
    fn degenerate_hull_is_an_error() {
        let mut s = toy_spec();
        s.object.hulls[0] = vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]];
        let e = s.validate(1, None).unwrap_err().to_string();
        assert!(e.contains("geometry.object.hulls[0]"), "{e}");
    }
}
