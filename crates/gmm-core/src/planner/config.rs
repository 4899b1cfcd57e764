//! Planner settings and their documented ranges.

use crate::error::ConfigError;
use crate::model::GmmModel;

/// Most tries the geometry check may take per query ([`PlannerConfig::max_attempts`]).
pub const MAX_ATTEMPTS: usize = 16;
/// Most back-off repairs per try ([`PlannerConfig::backoff_steps`]).
pub const MAX_BACKOFF_STEPS: usize = 8;
/// Largest [`PlannerConfig::max_narrow_phase`].
pub const MAX_NARROW_PHASE: usize = 1 << 20;
/// Default [`PlannerConfig::max_narrow_phase`].
pub const DEFAULT_NARROW_PHASE: usize = 96;
/// Largest value (m) of the distance settings [`PlannerConfig::max_penetration`],
/// [`PlannerConfig::clearance_horizon`] and [`PlannerConfig::backoff_margin`].
pub const MAX_DISTANCE_SETTING: f64 = 1e6;
/// Largest magnitude of a [`Planner::plan_query`] value, in the model's units (metres and the
/// encoding's numbers for a pose model). Pose queries built by [`Planner::plan`] always stay
/// within it ([`MAX_POSITION`]); a model that loads is checked to plan any query within it
/// without overflow.
pub const MAX_QUERY: f64 = 1e6;

/// Planner settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    /// A query is *valid* (left where it is) when its Mahalanobis distance to some component is at
    /// most `sigma`; otherwise it is projected onto the `sigma`-boundary of the nearest component.
    /// The paper uses 1. Unused when [`trust_radii`](Self::trust_radii) applies.
    pub sigma: f64,
    /// Plan with the model's per-component trust radii
    /// ([`Metadata::component_sigma`](crate::model::Metadata::component_sigma)) in place of one
    /// `sigma`, when the model has them: a query is kept when `d_k ≤ σ_k` for some component,
    /// else projected onto the `σ_b`-boundary of the component `b` of least `d_k / σ_k`, and the
    /// fallback tries follow that order. No effect on a model without them. Default `true`.
    pub trust_radii: bool,
    /// Check every planned grasp against the model's hand and object geometry and fall back when
    /// it collides. No effect for a model without geometry. Default `true`.
    pub check_geometry: bool,
    /// Tries per query, `1..=MAX_ATTEMPTS`: the paper's plan, then projections onto the
    /// next-nearest components in Mahalanobis order. Default 4.
    pub max_attempts: usize,
    /// Penetration (m) up to which a placement still counts as collision-free. Default 0.5 mm:
    /// half the evaluator's 1 mm, leaving room for the exported hulls, which may lie up to
    /// about 0.5 mm inside the true shapes (`docs/geometry-format.md`).
    pub max_penetration: f64,
    /// Clearances are measured exactly up to this distance (m) and reported as this value beyond
    /// it; a larger horizon costs more distance queries. Default 5 mm.
    pub clearance_horizon: f64,
    /// Back-off repairs per try, `0..=MAX_BACKOFF_STEPS`: a colliding palm is moved back along
    /// its approach axis (palm −z) by the penetration depth plus `backoff_margin` and checked
    /// again. Default 0.
    pub backoff_steps: usize,
    /// Extra distance (m) of each back-off step. Default 2 mm.
    pub backoff_margin: f64,
    /// Narrow-phase budget of one checked plan, `1..=MAX_NARROW_PHASE`: GJK and EPA runs (each
    /// at most 100 iterations) over all its tries. Once spent, no further link-object pair is
    /// tested and the plan returns the least-penetrating fully checked try so far, flagged
    /// [`CheckOutcome::budget_exhausted`](super::CheckOutcome::budget_exhausted) and not
    /// collision-free. Default [`DEFAULT_NARROW_PHASE`].
    pub max_narrow_phase: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            sigma: 1.0,
            trust_radii: true,
            check_geometry: true,
            max_attempts: 4,
            max_penetration: 5e-4,
            clearance_horizon: 5e-3,
            backoff_steps: 0,
            backoff_margin: 2e-3,
            max_narrow_phase: DEFAULT_NARROW_PHASE,
        }
    }
}

impl PlannerConfig {
    /// The default configuration with the σ `model` was validated with
    /// ([`Metadata::planner_sigma`](crate::model::Metadata::planner_sigma)), else the paper's 1:
    /// what [`Planner::new`] uses.
    pub fn for_model(model: &GmmModel) -> Self {
        Self {
            sigma: model.metadata().planner_sigma.unwrap_or(1.0),
            ..Self::default()
        }
    }

    /// Checks every setting against its documented range.
    ///
    /// Errors: [`ConfigError::OutOfRange`] naming the first setting out of range, with the whole
    /// valid range: `sigma` positive and finite, `max_attempts` an integer from 1 to
    /// [`MAX_ATTEMPTS`], `backoff_steps` from 0 to [`MAX_BACKOFF_STEPS`], `max_narrow_phase`
    /// from 1 to [`MAX_NARROW_PHASE`], the distances from 0 to
    /// [`MAX_DISTANCE_SETTING`] metres.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field: &'static str, range: String, found: String| {
            Err(ConfigError::OutOfRange { field, range, found })
        };
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return bad(
                "sigma",
                "a positive finite number".into(),
                crate::error::num(self.sigma),
            );
        }
        if !(1..=MAX_ATTEMPTS).contains(&self.max_attempts) {
            return bad(
                "max_attempts",
                format!("an integer from 1 to {MAX_ATTEMPTS}"),
                self.max_attempts.to_string(),
            );
        }
        if self.backoff_steps > MAX_BACKOFF_STEPS {
            return bad(
                "backoff_steps",
                format!("an integer from 0 to {MAX_BACKOFF_STEPS}"),
                self.backoff_steps.to_string(),
            );
        }
        if !(1..=MAX_NARROW_PHASE).contains(&self.max_narrow_phase) {
            return bad(
                "max_narrow_phase",
                format!("an integer from 1 to {MAX_NARROW_PHASE}"),
                self.max_narrow_phase.to_string(),
            );
        }
        for (name, v) in [
            ("max_penetration", self.max_penetration),
            ("clearance_horizon", self.clearance_horizon),
            ("backoff_margin", self.backoff_margin),
        ] {
            if !(v.is_finite() && (0.0..=MAX_DISTANCE_SETTING).contains(&v)) {
                return bad(
                    name,
                    format!("a distance from 0 to {MAX_DISTANCE_SETTING:e} m"),
                    crate::error::num(v),
                );
            }
        }
        Ok(())
    }
}
