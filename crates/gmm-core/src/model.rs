//! The learned grasp model: a Gaussian mixture over `[hand position, orientation, finger joints]`,
//! its normalization and metadata, and its JSON file format (`docs/model-format.md`).

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::encoding::OrientationEncoding;
use crate::error::ModelError;
use crate::geometry::GeometrySpec;
use crate::linalg;

/// The schema version this build writes and reads.
pub const SCHEMA_VERSION: u32 = 1;

/// Relative tolerance on `|Σ_ij − Σ_ji|` before a covariance counts as asymmetric.
const SYMMETRY_TOLERANCE: f64 = 1e-8;
/// Tolerance on `|Σ p_k − 1|`.
const PRIOR_SUM_TOLERANCE: f64 = 1e-6;

/// Descriptive metadata that travels with a model. Unknown keys are kept as they are, so fitting
/// can record BIC, cross-validation scores or dataset hashes without a schema change.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    /// Hand name, as the Python hand registry knows it (`"barrett"`, `"icub"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand: Option<String>,
    /// Object name or path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object: Option<String>,
    /// Number of grasps the model was fitted on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training_size: Option<u64>,
    /// The membership threshold σ the model was validated with (`graspgmm fit`'s success
    /// rule chooses it): [`Planner::new`](crate::Planner::new) plans with it. `None`: the
    /// paper's σ = 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner_sigma: Option<f64>,
    /// Every other key.
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

/// Per-dimension affine normalization: `x_normalized = (x − mean) / scale`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    pub mean: Vec<f64>,
    pub scale: Vec<f64>,
}

/// The on-disk layout. Kept apart from [`GmmModel`] so that every file goes through validation.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    schema_version: u32,
    priors: Vec<f64>,
    means: Vec<Vec<f64>>,
    covariances: Vec<Vec<Vec<f64>>>,
    query_dims: Vec<usize>,
    output_dims: Vec<usize>,
    orientation_encoding: Option<OrientationEncoding>,
    normalization: Normalization,
    #[serde(default)]
    metadata: Metadata,
    /// Hand chain and hulls, object hulls (`docs/geometry-format.md`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    geometry: Option<GeometrySpec>,
}

/// A validated Gaussian mixture model of grasps, in normalized space.
///
/// The `D` dimensions split into *query* dimensions (hand position then the encoded orientation,
/// for a pose model; anything, for a plain-vector model) and *output* dimensions (finger joints),
/// predicted by GMR. Dimensions in neither list are marginalized out.
///
/// Invariants, checked by [`GmmModel::new`]: all numbers finite; priors positive and summing to 1;
/// covariances symmetric positive definite; query and output dimensions disjoint and in range;
/// a pose model has `3 + encoding.dim()` query dimensions; scales positive.
#[derive(Debug, Clone, PartialEq)]
pub struct GmmModel {
    k: usize,
    d: usize,
    priors: Vec<f64>,
    /// Row-major `K × D`.
    means: Vec<f64>,
    /// Row-major `K × D × D`.
    covariances: Vec<f64>,
    query_dims: Vec<usize>,
    output_dims: Vec<usize>,
    orientation_encoding: Option<OrientationEncoding>,
    normalization: Normalization,
    metadata: Metadata,
    geometry: Option<GeometrySpec>,
}

fn shape_err(field: &str, expected: impl ToString, found: impl ToString) -> ModelError {
    ModelError::Shape {
        field: field.to_string(),
        expected: expected.to_string(),
        found: found.to_string(),
    }
}

fn check_finite(field: &str, values: &[f64], index: impl Fn(usize) -> String) -> Result<(), ModelError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(ModelError::NonFinite {
            field: field.to_string(),
            index: index(i),
        }),
        None => Ok(()),
    }
}

impl GmmModel {
    /// Builds and validates a model.
    ///
    /// * `priors`: `K` mixture weights.
    /// * `means`: `K × D`, row-major.
    /// * `covariances`: `K × D × D`, row-major; symmetrized after the symmetry check.
    /// * `query_dims`, `output_dims`: indices into the `D` dimensions.
    /// * `normalization`: `mean` and `scale`, each of length `D`.
    ///
    /// Errors: a [`ModelError`] naming the first offending field.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        priors: Vec<f64>,
        means: Vec<f64>,
        mut covariances: Vec<f64>,
        d: usize,
        query_dims: Vec<usize>,
        output_dims: Vec<usize>,
        orientation_encoding: Option<OrientationEncoding>,
        normalization: Normalization,
        metadata: Metadata,
    ) -> Result<Self, ModelError> {
        let k = priors.len();
        if k == 0 {
            return Err(shape_err("priors", "at least one component", "0"));
        }
        if d == 0 {
            return Err(shape_err("means", "at least one dimension", "0"));
        }
        if means.len() != k * d {
            return Err(shape_err(
                "means",
                format!("{k} x {d}"),
                format!("{} values", means.len()),
            ));
        }
        if covariances.len() != k * d * d {
            return Err(shape_err(
                "covariances",
                format!("{k} x {d} x {d}"),
                format!("{} values", covariances.len()),
            ));
        }
        check_finite("priors", &priors, |i| format!("[{i}]"))?;
        check_finite("means", &means, |i| format!("[{}][{}]", i / d, i % d))?;
        check_finite("covariances", &covariances, |i| {
            format!("[{}][{}][{}]", i / (d * d), (i / d) % d, i % d)
        })?;
        if let Some(i) = priors.iter().position(|&p| p <= 0.0) {
            return Err(ModelError::Priors {
                reason: format!("priors[{i}] = {} is not positive", priors[i]),
            });
        }
        let sum: f64 = priors.iter().sum();
        if (sum - 1.0).abs() > PRIOR_SUM_TOLERANCE {
            return Err(ModelError::Priors {
                reason: format!("they sum to {sum}, not 1"),
            });
        }
        validate_dims(d, &query_dims, &output_dims, orientation_encoding)?;
        if normalization.mean.len() != d {
            return Err(shape_err("normalization.mean", d, normalization.mean.len()));
        }
        if normalization.scale.len() != d {
            return Err(shape_err("normalization.scale", d, normalization.scale.len()));
        }
        check_finite("normalization.mean", &normalization.mean, |i| format!("[{i}]"))?;
        check_finite("normalization.scale", &normalization.scale, |i| format!("[{i}]"))?;
        if let Some(i) = normalization.scale.iter().position(|&s| s <= 0.0) {
            return Err(ModelError::Scale {
                index: i,
                value: normalization.scale[i],
            });
        }
        for c in 0..k {
            let cov = &mut covariances[c * d * d..(c + 1) * d * d];
            symmetrize_checked(c, d, cov)?;
            if let Err(reason) = linalg::cholesky_lower(cov, d) {
                return Err(ModelError::Covariance { component: c, reason });
            }
        }
        if let Some(s) = metadata.planner_sigma {
            if !(s.is_finite() && s > 0.0) {
                return Err(ModelError::Dims {
                    field: "metadata.planner_sigma".into(),
                    reason: format!("must be a positive number, found {s}"),
                });
            }
        }
        Ok(Self {
            k,
            d,
            priors,
            means,
            covariances,
            query_dims,
            output_dims,
            orientation_encoding,
            normalization,
            metadata,
            geometry: None,
        })
    }

    /// Attaches (or with `None` removes) the hand and object geometry, validated against this
    /// model: `ModelError::Geometry` names the offending field (`docs/geometry-format.md`).
    pub fn with_geometry(mut self, geometry: Option<GeometrySpec>) -> Result<Self, ModelError> {
        self.geometry = match geometry {
            Some(mut g) => {
                g.validate(self.output_dims.len(), self.metadata.hand.as_deref())?;
                Some(g)
            }
            None => None,
        };
        Ok(self)
    }

    /// The hand and object geometry, when the model carries it.
    #[inline]
    pub fn geometry(&self) -> Option<&GeometrySpec> {
        self.geometry.as_ref()
    }

    /// Parses and validates a model from JSON text.
    pub fn from_json(text: &str) -> Result<Self, ModelError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let file: ModelFile = serde_path_to_error::deserialize(de).map_err(|e| ModelError::Json {
            field: e.path().to_string(),
            message: e.inner().to_string(),
        })?;
        if file.schema_version != SCHEMA_VERSION {
            return Err(ModelError::UnsupportedSchema {
                found: file.schema_version,
                supported: SCHEMA_VERSION,
            });
        }
        let k = file.priors.len();
        let d = file.means.first().map_or(0, Vec::len);
        if file.means.len() != k {
            return Err(shape_err(
                "means",
                format!("{k} rows (one per prior)"),
                file.means.len(),
            ));
        }
        let mut means = Vec::with_capacity(k * d);
        for (i, row) in file.means.iter().enumerate() {
            if row.len() != d {
                return Err(shape_err(&format!("means[{i}]"), d, row.len()));
            }
            means.extend_from_slice(row);
        }
        if file.covariances.len() != k {
            return Err(shape_err(
                "covariances",
                format!("{k} matrices"),
                file.covariances.len(),
            ));
        }
        let mut covs = Vec::with_capacity(k * d * d);
        for (c, m) in file.covariances.iter().enumerate() {
            if m.len() != d {
                return Err(shape_err(
                    &format!("covariances[{c}]"),
                    format!("{d} rows"),
                    m.len(),
                ));
            }
            for (i, row) in m.iter().enumerate() {
                if row.len() != d {
                    return Err(shape_err(&format!("covariances[{c}][{i}]"), d, row.len()));
                }
                covs.extend_from_slice(row);
            }
        }
        Self::new(
            file.priors,
            means,
            covs,
            d,
            file.query_dims,
            file.output_dims,
            file.orientation_encoding,
            file.normalization,
            file.metadata,
        )?
        .with_geometry(file.geometry)
    }

    /// Serializes to pretty JSON. Floats are written in shortest round-trip form, so
    /// `from_json(to_json(m)) == m` bit for bit.
    pub fn to_json(&self) -> String {
        let (k, d) = (self.k, self.d);
        let file = ModelFile {
            schema_version: SCHEMA_VERSION,
            priors: self.priors.clone(),
            means: self.means.chunks(d).map(<[f64]>::to_vec).collect(),
            covariances: (0..k)
                .map(|c| self.covariance(c).chunks(d).map(<[f64]>::to_vec).collect())
                .collect(),
            query_dims: self.query_dims.clone(),
            output_dims: self.output_dims.clone(),
            orientation_encoding: self.orientation_encoding,
            normalization: self.normalization.clone(),
            metadata: self.metadata.clone(),
            geometry: self.geometry.clone(),
        };
        // Serializing plain vectors, strings and finite floats cannot fail.
        serde_json::to_string_pretty(&file).unwrap_or_default()
    }

    /// Reads and validates a model file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json(&text)
    }

    /// Writes the model file atomically (a temporary file renamed over the target), so that a
    /// crash mid-write never leaves a truncated model behind.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ModelError> {
        let path = path.as_ref();
        let io = |source| ModelError::Io {
            path: path.display().to_string(),
            source,
        };
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        std::fs::write(&tmp, self.to_json()).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }

    /// Number of components `K`.
    #[inline]
    pub fn n_components(&self) -> usize {
        self.k
    }
    /// Number of dimensions `D`.
    #[inline]
    pub fn n_dims(&self) -> usize {
        self.d
    }
    /// Mixture weights, `K`.
    #[inline]
    pub fn priors(&self) -> &[f64] {
        &self.priors
    }
    /// Means, row-major `K × D`, normalized space.
    #[inline]
    pub fn means(&self) -> &[f64] {
        &self.means
    }
    /// Mean of component `c`, `D`.
    #[inline]
    pub fn mean(&self, c: usize) -> &[f64] {
        &self.means[c * self.d..(c + 1) * self.d]
    }
    /// Covariances, row-major `K × D × D`, normalized space.
    #[inline]
    pub fn covariances(&self) -> &[f64] {
        &self.covariances
    }
    /// Covariance of component `c`, row-major `D × D`.
    #[inline]
    pub fn covariance(&self, c: usize) -> &[f64] {
        let s = self.d * self.d;
        &self.covariances[c * s..(c + 1) * s]
    }
    /// Indices of the query dimensions (position then encoded orientation for a pose model).
    #[inline]
    pub fn query_dims(&self) -> &[usize] {
        &self.query_dims
    }
    /// Indices of the output dimensions (finger joints).
    #[inline]
    pub fn output_dims(&self) -> &[usize] {
        &self.output_dims
    }
    /// The orientation encoding of a pose model; `None` for a plain-vector model.
    #[inline]
    pub fn orientation_encoding(&self) -> Option<OrientationEncoding> {
        self.orientation_encoding
    }
    /// The per-dimension normalization.
    #[inline]
    pub fn normalization(&self) -> &Normalization {
        &self.normalization
    }
    /// Descriptive metadata.
    #[inline]
    pub fn metadata(&self) -> &Metadata {
        &self.metadata
    }
}

fn validate_dims(
    d: usize,
    query_dims: &[usize],
    output_dims: &[usize],
    encoding: Option<OrientationEncoding>,
) -> Result<(), ModelError> {
    let err = |field: &str, reason: String| ModelError::Dims {
        field: field.to_string(),
        reason,
    };
    if query_dims.is_empty() {
        return Err(err("query_dims", "must not be empty".into()));
    }
    let mut seen = vec![false; d];
    for (field, dims) in [("query_dims", query_dims), ("output_dims", output_dims)] {
        for &i in dims {
            if i >= d {
                return Err(err(
                    field,
                    format!("index {i} is out of range for {d} dimensions"),
                ));
            }
            if seen[i] {
                return Err(err(field, format!("dimension {i} is listed twice")));
            }
            seen[i] = true;
        }
    }
    if let Some(e) = encoding {
        let expected = 3 + e.dim();
        if query_dims.len() != expected {
            return Err(err(
                "query_dims",
                format!(
                    "a pose model with {} orientations needs 3 position + {} orientation = {expected} query dimensions, found {}",
                    e.name(),
                    e.dim(),
                    query_dims.len()
                ),
            ));
        }
    }
    Ok(())
}

/// Checks symmetry to a relative tolerance, then makes the matrix exactly symmetric so that the
/// factorizations downstream see one matrix.
fn symmetrize_checked(component: usize, d: usize, m: &mut [f64]) -> Result<(), ModelError> {
    for i in 0..d {
        for j in (i + 1)..d {
            let (a, b) = (m[i * d + j], m[j * d + i]);
            let scale = m[i * d + i].abs().max(m[j * d + j].abs()).max(f64::MIN_POSITIVE);
            if (a - b).abs() > SYMMETRY_TOLERANCE * scale {
                return Err(ModelError::Covariance {
                    component,
                    reason: format!("entry ({i}, {j}) = {a} but ({j}, {i}) = {b}"),
                });
            }
            let avg = 0.5 * (a + b);
            m[i * d + j] = avg;
            m[j * d + i] = avg;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::random_pose_model;

    #[test]
    fn json_round_trip_is_exact() {
        let m = random_pose_model(7, OrientationEncoding::Rot6, 1, 42);
        let back = GmmModel::from_json(&m.to_json()).unwrap();
        assert_eq!(m, back);
    }

    #[test]
    fn planner_sigma_travels_with_the_model_and_must_be_positive() {
        let mut m = crate::synthetic::random_pose_model(4, OrientationEncoding::Rot6, 1, 3);
        assert_eq!(crate::Planner::new(m.clone()).unwrap().config().sigma, 1.0);
        m.metadata.planner_sigma = Some(0.25);
        let back = GmmModel::from_json(&m.to_json()).unwrap();
        assert_eq!(back.metadata().planner_sigma, Some(0.25));
        assert_eq!(crate::Planner::new(back).unwrap().config().sigma, 0.25);
        let mut v: Value = serde_json::from_str(&m.to_json()).unwrap();
        v["metadata"]["planner_sigma"] = Value::from(-1.0);
        let bad = v.to_string();
        let e = GmmModel::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("metadata.planner_sigma"), "{e}");
    }

    #[test]
    fn metadata_extra_keys_survive() {
        let mut m = random_pose_model(3, OrientationEncoding::AxisAngle, 1, 1);
        m.metadata.extra.insert("bic".into(), Value::from(-123.5));
        m.metadata.hand = Some("barrett".into());
        let back = GmmModel::from_json(&m.to_json()).unwrap();
        assert_eq!(back.metadata().extra["bic"], Value::from(-123.5));
        assert_eq!(back.metadata().hand.as_deref(), Some("barrett"));
    }

    fn tweak(f: impl FnOnce(&mut Value)) -> Result<GmmModel, ModelError> {
        let m = random_pose_model(2, OrientationEncoding::AxisAngle, 1, 3);
        let mut v: Value = serde_json::from_str(&m.to_json()).unwrap();
        f(&mut v);
        GmmModel::from_json(&v.to_string())
    }

    #[test]
    fn errors_name_the_field() {
        let e = tweak(|v| v["priors"][0] = Value::Null).unwrap_err();
        assert!(e.to_string().contains("priors[0]"), "{e}");
        let e = tweak(|v| v["priors"][0] = Value::from(0.9)).unwrap_err();
        assert!(matches!(e, ModelError::Priors { .. }), "{e}");
        let e = tweak(|v| v["means"][1] = Value::from(vec![0.0; 3])).unwrap_err();
        assert!(e.to_string().contains("means[1]"), "{e}");
        let e = tweak(|v| v["covariances"][1][0][1] = Value::from(5.0)).unwrap_err();
        assert!(matches!(e, ModelError::Covariance { component: 1, .. }), "{e}");
        let e = tweak(|v| {
            v["covariances"][0][2][2] = Value::from(-1.0);
        })
        .unwrap_err();
        assert!(matches!(e, ModelError::Covariance { component: 0, .. }), "{e}");
        let e = tweak(|v| v["query_dims"] = Value::from(vec![0, 1, 2])).unwrap_err();
        assert!(e.to_string().contains("query_dims"), "{e}");
        let e = tweak(|v| v["output_dims"] = Value::from(vec![1])).unwrap_err();
        assert!(e.to_string().contains("listed twice"), "{e}");
        let e = tweak(|v| v["normalization"]["scale"][0] = Value::from(0.0)).unwrap_err();
        assert!(matches!(e, ModelError::Scale { index: 0, .. }), "{e}");
        let e = tweak(|v| v["schema_version"] = Value::from(99)).unwrap_err();
        assert!(
            matches!(e, ModelError::UnsupportedSchema { found: 99, .. }),
            "{e}"
        );
        let e = tweak(|v| v["orientation_encoding"] = Value::from("quaternion")).unwrap_err();
        assert!(e.to_string().contains("orientation_encoding"), "{e}");
        let e = GmmModel::from_json("{ not json").unwrap_err();
        assert!(matches!(e, ModelError::Json { .. }), "{e}");
        let e = GmmModel::from_json("").unwrap_err();
        assert!(matches!(e, ModelError::Json { .. }), "{e}");
    }

    #[test]
    fn save_and_load() {
        let dir = std::env::temp_dir().join(format!("gmm-core-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("model.json");
        let m = random_pose_model(5, OrientationEncoding::Euler, 8, 9);
        m.save(&path).unwrap();
        assert_eq!(GmmModel::load(&path).unwrap(), m);
        let e = GmmModel::load(dir.join("missing.json")).unwrap_err();
        assert!(matches!(e, ModelError::Io { .. }));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
