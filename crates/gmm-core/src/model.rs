//! The learned grasp model: a Gaussian mixture over `[hand position, orientation, finger joints]`,
//! its normalization and metadata, and its JSON file format (`docs/model-format.md`).

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::encoding::OrientationEncoding;
use crate::error::ModelError;
use crate::geometry::GeometrySpec;
use crate::linalg;

/// The schema version this build writes and reads. Version 1 files (models fitted before the
/// selection by simulated success recorded its rounds and intervals) are refused: refit them.
pub const SCHEMA_VERSION: u32 = 2;

/// Relative tolerance on `|Σ_ij − Σ_ji|` before a covariance counts as asymmetric.
const SYMMETRY_TOLERANCE: f64 = 1e-8;
/// Tolerance on `|Σ p_k − 1|`.
const PRIOR_SUM_TOLERANCE: f64 = 1e-6;

/// Largest model file or JSON text [`GmmModel::load`] and [`GmmModel::from_json`] read: 64 MiB,
/// checked before reading. Models with geometry are a few MiB at most.
pub const MAX_MODEL_BYTES: u64 = 64 << 20;
/// Smallest normalization scale. Fitting never writes a smaller one (it gives a dimension with
/// less spread than 1e-12 the scale 1).
pub const MIN_SCALE: f64 = 1e-12;
/// Largest normalization scale.
pub const MAX_SCALE: f64 = 1e12;
/// Largest magnitude of a normalization mean (model units) and of a component mean (normalized
/// space).
pub const MAX_MEAN: f64 = 1e6;
/// Largest Mahalanobis distance a query within [`MAX_QUERY`](crate::MAX_QUERY) may reach: its
/// square, summed over components, stays far from overflow.
const MAX_DISTANCE_BOUND: f64 = 1e150;
/// Largest predicted joint or joint covariance entry a query within the bound may produce.
const MAX_OUTPUT_BOUND: f64 = 1e300;

/// Descriptive metadata that travels with a model. Free-form by design: keys other than the typed
/// ones are user data, kept as they are, so fitting can record BIC, cross-validation scores or
/// dataset hashes without a schema change. The typed keys must have their documented types.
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
    /// Per-component trust radii σ_k (one per component, positive): the largest Mahalanobis
    /// radius at which component `k`'s grasps were validated (`graspgmm fit --trust-samples`).
    /// A [`Planner`](crate::Planner) with [`PlannerConfig::trust_radii`](crate::PlannerConfig::trust_radii)
    /// projects onto them in place of one σ. `None`: every component uses the planner's σ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub component_sigma: Option<Vec<f64>>,
    /// Every other key.
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

/// Per-dimension affine normalization: `x_normalized = (x − mean) / scale`. In a model file, any
/// key besides `mean` and `scale` is refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalization {
    /// Per-dimension shift, model units, magnitude at most [`MAX_MEAN`].
    pub mean: Vec<f64>,
    /// Per-dimension scale, in [`MIN_SCALE`]`..=`[`MAX_SCALE`].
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
/// a pose model has `3 + encoding.dim()` query dimensions; scales in
/// [`MIN_SCALE`]`..=`[`MAX_SCALE`], means at most [`MAX_MEAN`] in magnitude; and every quantity
/// the planner precomputes is finite, with no query within [`MAX_QUERY`](crate::MAX_QUERY) able
/// to overflow it.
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
    /// Errors: a [`ModelError`] naming the first offending field: [`ModelError::Shape`],
    /// [`ModelError::NonFinite`], [`ModelError::Priors`], [`ModelError::Dims`],
    /// [`ModelError::Scale`] (not positive), [`ModelError::OutOfRange`] (a scale or mean beyond
    /// its bound), [`ModelError::Covariance`] (not symmetric positive definite),
    /// [`ModelError::Unplannable`] (a precomputed quantity not finite, or overflowing for some
    /// query within the bound).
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
                reason: format!("priors[{i}] = {} is not positive", crate::error::num(priors[i])),
            });
        }
        let sum: f64 = priors.iter().sum();
        if (sum - 1.0).abs() > PRIOR_SUM_TOLERANCE {
            return Err(ModelError::Priors {
                reason: format!("they sum to {}, not 1", crate::error::num(sum)),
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
        let range = format!("{MIN_SCALE:e}..={MAX_SCALE:e}");
        check_range(
            "normalization.scale",
            &normalization.scale,
            &range,
            |i| format!("[{i}]"),
            |s| (MIN_SCALE..=MAX_SCALE).contains(&s),
        )?;
        let range = format!("-{MAX_MEAN:e}..={MAX_MEAN:e}");
        let in_mean = |m: f64| m.abs() <= MAX_MEAN;
        check_range(
            "normalization.mean",
            &normalization.mean,
            &range,
            |i| format!("[{i}]"),
            in_mean,
        )?;
        check_range(
            "means",
            &means,
            &range,
            |i| format!("[{}][{}]", i / d, i % d),
            in_mean,
        )?;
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
        if let Some(radii) = &metadata.component_sigma {
            if radii.len() != k {
                return Err(ModelError::Dims {
                    field: "metadata.component_sigma".into(),
                    reason: format!("must have one radius per component ({k}), found {}", radii.len()),
                });
            }
            if let Some((c, r)) = radii
                .iter()
                .enumerate()
                .find(|(_, r)| !(r.is_finite() && **r > 0.0))
            {
                return Err(ModelError::Dims {
                    field: format!("metadata.component_sigma[{c}]"),
                    reason: format!("must be a positive number, found {r}"),
                });
            }
        }
        let model = Self {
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
        };
        model.check_plannable()?;
        Ok(model)
    }

    /// Refuses a model whose planner precomputations are not finite, or would overflow for some
    /// query within [`MAX_QUERY`](crate::MAX_QUERY): bounds every Mahalanobis distance and every
    /// regressed output over that box (the projected query lies between the query and a mean, so
    /// it stays in the box widened by the largest mean).
    fn check_plannable(&self) -> Result<(), ModelError> {
        let (qd, od) = (&self.query_dims, &self.output_dims);
        let norm = &self.normalization;
        let log_2pi = (2.0 * std::f64::consts::PI).ln();
        // |q_j| (normalized) for any query or projected query within the bound.
        let q_bound: Vec<f64> = qd
            .iter()
            .map(|&i| {
                let widest_mean = (0..self.k).map(|c| self.mean(c)[i].abs()).fold(0.0, f64::max);
                (crate::MAX_QUERY + norm.mean[i].abs()) / norm.scale[i] + widest_mean
            })
            .collect();
        for c in 0..self.k {
            let field = || format!("covariances[{c}]");
            let unplannable = |reason: String| ModelError::Unplannable {
                field: field(),
                reason,
            };
            let cond = linalg::condition(self.covariance(c), self.d, qd, od)
                .map_err(|reason| ModelError::Covariance { component: c, reason })?;
            let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
            if !finite(&cond.whitening) {
                return Err(unplannable(
                    "the inverse Cholesky factor of its query block is not finite".into(),
                ));
            }
            if !cond.log_det.is_finite() {
                return Err(unplannable(
                    "the log-determinant of its query block is not finite".into(),
                ));
            }
            if !finite(&cond.regression) || !finite(&cond.conditional_cov) {
                return Err(unplannable(
                    "its regression of the outputs on the query is not finite".into(),
                ));
            }
            let log_weight = self.priors[c].ln() - 0.5 * (qd.len() as f64 * log_2pi + cond.log_det);
            if !log_weight.is_finite() {
                return Err(ModelError::Unplannable {
                    field: format!("priors[{c}]"),
                    reason: "its log-weight is not finite".into(),
                });
            }
            let mu = self.mean(c);
            let dq = qd.len();
            // |q_j − μ_j| over the box.
            let offset: Vec<f64> = (0..dq).map(|j| q_bound[j] + mu[qd[j]].abs()).collect();
            let distance: f64 = (0..dq)
                .map(|i| {
                    (0..=i)
                        .map(|j| cond.whitening[i * dq + j].abs() * offset[j])
                        .sum::<f64>()
                })
                .sum();
            // NaN (from an infinite factor) fails this too.
            if distance.is_nan() || distance > MAX_DISTANCE_BOUND {
                return Err(unplannable(format!(
                    "a query within ±{:e} may be {distance:e} standard deviations from it, beyond {MAX_DISTANCE_BOUND:e}",
                    crate::MAX_QUERY
                )));
            }
            let dout = od.len();
            for o in 0..dout {
                let a = &cond.regression[o * dq..(o + 1) * dq];
                let reach: f64 = a.iter().zip(&offset).map(|(x, y)| x.abs() * y).sum();
                let s = norm.scale[od[o]];
                let joint = (mu[od[o]].abs() + reach) * s + norm.mean[od[o]].abs();
                let spread = (0..dout)
                    .map(|p| cond.conditional_cov[o * dout + p].abs() * s * norm.scale[od[p]])
                    .fold(0.0, f64::max);
                if joint.is_nan() || spread.is_nan() || joint.max(spread) > MAX_OUTPUT_BOUND {
                    return Err(unplannable(format!(
                        "output {o} regressed at a query within ±{:e} may reach {:e}, beyond {MAX_OUTPUT_BOUND:e}",
                        crate::MAX_QUERY,
                        joint.max(spread)
                    )));
                }
            }
        }
        Ok(())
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
    ///
    /// Errors: [`ModelError::TooLarge`] for text longer than [`MAX_MODEL_BYTES`] (checked first),
    /// [`ModelError::Json`] for malformed JSON, a wrong type or an unknown key (at the top level,
    /// in `normalization` and in `geometry`), [`ModelError::UnsupportedSchema`], then the errors of
    /// [`new`](Self::new) and [`with_geometry`](Self::with_geometry).
    pub fn from_json(text: &str) -> Result<Self, ModelError> {
        check_size(text.len() as u64)?;
        // The plain parser first; only a file that fails is parsed again to name the field
        // (tracking the path costs about as much as the parse itself).
        let file: ModelFile = match serde_json::from_str(text) {
            Ok(file) => file,
            Err(_) => {
                let de = &mut serde_json::Deserializer::from_str(text);
                serde_path_to_error::deserialize(de).map_err(|e| ModelError::Json {
                    field: e.path().to_string(),
                    message: e.inner().to_string(),
                })?
            }
        };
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
    ///
    /// Errors: [`ModelError::Io`] when the file cannot be read, [`ModelError::TooLarge`] when it
    /// is larger than [`MAX_MODEL_BYTES`] (checked before reading, and again while reading, for
    /// files whose size the file system does not report), [`ModelError::Json`] when it is not
    /// UTF-8 text, then the errors of [`from_json`](Self::from_json).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        use std::io::Read;
        let path = path.as_ref();
        let io = |source| ModelError::Io {
            path: path.display().to_string(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        check_size(file.metadata().map_err(io)?.len())?;
        let mut bytes = Vec::new();
        file.take(MAX_MODEL_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        check_size(bytes.len() as u64)?;
        let text = String::from_utf8(bytes).map_err(|e| ModelError::Json {
            field: ".".into(),
            message: format!(
                "the file is not UTF-8 text (invalid byte at offset {}): not a model file",
                e.utf8_error().valid_up_to()
            ),
        })?;
        Self::from_json(&text)
    }

    /// Writes the model file atomically: to a new temporary file with a unique name in the
    /// target's folder, then renamed over the target, so that a crash mid-write never leaves a
    /// truncated model behind and concurrent saves to one path never share a temporary file.
    /// The temporary file is removed when the write or the rename fails; no folder is created.
    ///
    /// Errors: [`ModelError::Io`] when the folder does not exist or is not writable, or the
    /// target cannot be replaced (it is a folder, say).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ModelError> {
        use std::io::Write;
        let path = path.as_ref();
        let io = |source| ModelError::Io {
            path: path.display().to_string(),
            source,
        };
        let (tmp, mut file) = create_temp_beside(path).map_err(io)?;
        let written = file
            .write_all(self.to_json().as_bytes())
            .and_then(|()| file.sync_all())
            .and_then(|()| {
                drop(file);
                std::fs::rename(&tmp, path)
            });
        if let Err(e) = written {
            // Best effort: the error that matters is the write's or the rename's.
            let _ = std::fs::remove_file(&tmp);
            return Err(io(e));
        }
        Ok(())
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

fn check_size(size: u64) -> Result<(), ModelError> {
    if size > MAX_MODEL_BYTES {
        return Err(ModelError::TooLarge {
            size,
            limit: MAX_MODEL_BYTES,
        });
    }
    Ok(())
}

fn check_range(
    field: &str,
    values: &[f64],
    range: &str,
    index: impl Fn(usize) -> String,
    ok: impl Fn(f64) -> bool,
) -> Result<(), ModelError> {
    match values.iter().position(|&v| !ok(v)) {
        Some(i) => Err(ModelError::OutOfRange {
            field: field.to_string(),
            index: index(i),
            value: values[i],
            range: range.to_string(),
        }),
        None => Ok(()),
    }
}

/// Creates `.<name>.<pid>-<n>.tmp` beside `path`, with a name no other save of this process (`n`
/// counts them) or of another process (`pid`) uses; `create_new` refuses a leftover of the same
/// name, and the next `n` is tried.
fn create_temp_beside(path: &Path) -> std::io::Result<(std::path::PathBuf, std::fs::File)> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "the path names no file"))?;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".{}-{n}.tmp", std::process::id()));
        let tmp = dir.join(tmp_name);
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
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
                    reason: format!(
                        "entry ({i}, {j}) = {} but ({j}, {i}) = {}",
                        crate::error::num(a),
                        crate::error::num(b)
                    ),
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
    fn component_sigma_travels_with_the_model_one_positive_radius_per_component() {
        let mut m = crate::synthetic::random_pose_model(3, OrientationEncoding::Rot6, 1, 5);
        m.metadata.component_sigma = Some(vec![0.2, 1.0, 0.5]);
        let back = GmmModel::from_json(&m.to_json()).unwrap();
        assert_eq!(back.metadata().component_sigma, Some(vec![0.2, 1.0, 0.5]));
        for (radii, field) in [
            (Value::from(vec![0.2, 1.0]), "metadata.component_sigma"),
            (Value::from(vec![0.2, 0.0, 1.0]), "metadata.component_sigma[1]"),
            (serde_json::json!([0.2, 1.0, -3.0]), "metadata.component_sigma[2]"),
        ] {
            let mut v: Value = serde_json::from_str(&m.to_json()).unwrap();
            v["metadata"]["component_sigma"] = radii;
            let e = GmmModel::from_json(&v.to_string()).unwrap_err().to_string();
            assert!(e.contains(&format!("`{field}`")), "{e}");
        }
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
        // The previous format is refused with what to do about it.
        let e = tweak(|v| v["schema_version"] = Value::from(1)).unwrap_err();
        assert!(
            matches!(
                e,
                ModelError::UnsupportedSchema {
                    found: 1,
                    supported: 2
                }
            ),
            "{e}"
        );
        assert!(
            e.to_string().contains("refit the dataset with `graspgmm fit`"),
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
