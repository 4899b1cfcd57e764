//! Plan-time clearance: parry's GJK/EPA distance queries between the hand's link hulls, placed by
//! its kinematic chain ([`crate::kinematics`]), and the object's hulls ([`crate::hull`]).
//!
//! [`HandObjectGeometry`] is compiled once from a model's [`GeometrySpec`]; a query then runs in a
//! caller-owned [`CheckWorkspace`] (link poses, a GJK simplex and an EPA whose buffers are grown
//! once at construction), so a check allocates nothing.
//!
//! Cost control: a link hull is tested against an object hull only when their axis-aligned
//! boxes (object frame) come within the clearance horizon; only such pairs run GJK, and only
//! penetrating pairs run EPA. Clearances beyond the horizon are reported as the horizon.
//!
//! Work bound: every GJK and EPA run (a *narrow-phase call*, each capped by parry at 100
//! iterations) is counted in the workspace, and a scan starts no new pair once the budget set by
//! [`CheckWorkspace::set_budget`] is spent ([`CheckWorkspace::budget_exhausted`]). One pair costs
//! at most [`MAX_CALLS_PER_PAIR`] calls, so a budget of `B` allows at most
//! `B − 1 + MAX_CALLS_PER_PAIR` calls per scan sequence.

use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::query::epa::EPA;
use parry3d_f64::query::gjk::{self, ConstantPoint, CsoPoint, GJKResult, VoronoiSimplex};
use parry3d_f64::shape::{Ball, SupportMap};

use crate::error::ModelError;
use crate::geometry::GeometrySpec;
use crate::hull::{Hull, Warm};
use crate::kinematics::KinematicChain;

/// Flushes subnormal numbers to zero (x86-64's MXCSR FTZ and DAZ bits) on this thread while it
/// lives, then restores the caller's floating-point mode. GJK and EPA on near-touching hulls make
/// subnormal intermediates, and each costs a microcode assist of about a hundred cycles: on the
/// iCub models a checked plan took about a quarter longer without this. Values that small
/// (below 2.2e-308 m) cannot change a distance.
pub(crate) struct FlushSubnormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl FlushSubnormals {
    /// FTZ (bit 15) and DAZ (bit 6) of MXCSR.
    #[cfg(target_arch = "x86_64")]
    const BITS: u32 = 0x8040;

    #[inline]
    pub(crate) fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let mut saved = 0u32;
            // SAFETY: stmxcsr stores the 4-byte MXCSR register into `saved`, a valid u32.
            unsafe { std::arch::asm!("stmxcsr [{}]", in(reg) &mut saved, options(nostack, preserves_flags)) };
            let flushed = saved | Self::BITS;
            // SAFETY: ldmxcsr loads a valid MXCSR value (the current one with FTZ and DAZ set;
            // no reserved bit changes).
            unsafe {
                std::arch::asm!("ldmxcsr [{}]", in(reg) &flushed, options(nostack, readonly, preserves_flags))
            };
            Self { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Self {}
    }
}

impl Drop for FlushSubnormals {
    #[inline]
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: restores the MXCSR value read in `new`.
        unsafe {
            std::arch::asm!("ldmxcsr [{}]", in(reg) &self.saved, options(nostack, readonly, preserves_flags))
        };
    }
}

/// A hull scaled about an interior point: `support(d) = c + s (support_hull(d) − c)`.
struct Scaled<'a, S> {
    hull: &'a S,
    center: Vector,
    scale: f64,
}

impl<S: SupportMap> SupportMap for Scaled<'_, S> {
    #[inline]
    fn local_support_point(&self, dir: Vector) -> Vector {
        self.center + (self.hull.local_support_point(dir) - self.center) * self.scale
    }
}

/// Penetration levels, in multiples of the tolerance, tested with eroded link hulls: a colliding
/// placement's depth is known to exceed the deepest level whose eroded hull still intersects.
const DEPTH_LEVELS: [f64; 3] = [1.0, 4.0, 16.0];

/// Most narrow-phase calls one link-object pair can cost in [`HandObjectGeometry::clearance_at_links`]:
/// GJK, then either the eroded-hull levels (up to 3 GJK, ending the scan) or one eroded GJK and EPA.
pub const MAX_CALLS_PER_PAIR: usize = 1 + DEPTH_LEVELS.len();

/// A hand's chain and hulls and an object's hulls, compiled for queries.
#[derive(Debug, Clone)]
pub struct HandObjectGeometry {
    chain: KinematicChain,
    /// `(link, hull)` for every link hull.
    link_hulls: Vec<(usize, Hull)>,
    object: Vec<Hull>,
    /// Box around all object hulls.
    object_center: Vector,
    object_half: Vector,
    fingertips: Vec<(usize, Vector)>,
    link_names: Vec<String>,
    fingertip_names: Vec<String>,
}

/// Scratch memory for geometry checks. Create it once per thread with [`CheckWorkspace::new`].
pub struct CheckWorkspace {
    values: Vec<f64>,
    links: Vec<Pose>,
    fingertips: Vec<f64>,
    simplex: VoronoiSimplex,
    /// For the eroded-hull tests, so that `simplex` still encloses the origin for EPA.
    erosion_simplex: VoronoiSimplex,
    epa: EPA,
    /// Candidate pairs `(score, link hull, object hull)` of one check; capacity for all pairs.
    pairs: Vec<(f64, u32, u32)>,
    /// Narrow-phase calls (GJK and EPA runs) since the last [`CheckWorkspace::set_budget`].
    narrow: usize,
    /// A scan starts no new pair once `narrow` reaches it.
    budget: usize,
    /// A scan stopped early because the budget was spent.
    exhausted: bool,
}

impl Clone for CheckWorkspace {
    /// A fresh EPA (parry's is not `Clone`), warmed up like a new workspace.
    fn clone(&self) -> Self {
        let mut ws = Self {
            values: self.values.clone(),
            links: self.links.clone(),
            fingertips: self.fingertips.clone(),
            simplex: self.simplex.clone(),
            erosion_simplex: self.erosion_simplex.clone(),
            epa: EPA::new(),
            pairs: Vec::with_capacity(self.pairs.capacity()),
            narrow: self.narrow,
            budget: self.budget,
            exhausted: self.exhausted,
        };
        ws.warm_up();
        ws
    }
}

impl std::fmt::Debug for CheckWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CheckWorkspace")
            .field("links", &self.links.len())
            .field("fingertips", &self.fingertips)
            .finish()
    }
}

impl CheckWorkspace {
    /// Scratch memory sized for `geometry`.
    pub fn new(geometry: &HandObjectGeometry) -> Self {
        let mut ws = Self {
            values: vec![0.0; geometry.chain.n_joints()],
            links: vec![Pose::IDENTITY; geometry.chain.n_links()],
            fingertips: vec![0.0; geometry.fingertips.len()],
            simplex: VoronoiSimplex::new(),
            erosion_simplex: VoronoiSimplex::new(),
            epa: EPA::new(),
            pairs: Vec::with_capacity(geometry.link_hulls.len() * geometry.object.len()),
            narrow: 0,
            budget: usize::MAX,
            exhausted: false,
        };
        ws.warm_up();
        ws
    }

    /// EPA keeps its vertex, face and heap buffers between calls; a deep penetration of two
    /// balls (smooth, so EPA runs to its iteration cap) grows them to their working size here, so
    /// that checks do not allocate later.
    fn warm_up(&mut self) {
        let ball = Ball::new(1.0);
        for offset in [0.0, 0.3, 1.0, 1.7] {
            let pos12 = Pose::from_translation(Vector::new(offset, 0.1 * offset, 0.0));
            let _ = signed_distance(
                &pos12,
                &ball,
                &ball,
                1.0,
                pos12.translation,
                &mut self.simplex,
                &mut self.epa,
            );
        }
    }

    /// Resets the narrow-phase count and lets the following scans start pairs until `budget`
    /// calls have run (`usize::MAX`, the default, for no limit).
    #[inline]
    pub fn set_budget(&mut self, budget: usize) {
        self.narrow = 0;
        self.budget = budget;
        self.exhausted = false;
    }

    /// Narrow-phase calls (GJK and EPA runs, each at most 100 iterations) since the last
    /// [`set_budget`](Self::set_budget), fingertip distances included.
    #[inline]
    pub fn narrow_phase_calls(&self) -> usize {
        self.narrow
    }

    /// Whether a scan since the last [`set_budget`](Self::set_budget) stopped before testing
    /// every pair: its clearance is then an upper bound, not a verdict.
    #[inline]
    pub fn budget_exhausted(&self) -> bool {
        self.exhausted
    }

    /// Whether this workspace was made for `geometry` (same numbers of joints, links, fingertips).
    #[inline]
    pub fn fits(&self, geometry: &HandObjectGeometry) -> bool {
        self.values.len() == geometry.chain.n_joints()
            && self.links.len() == geometry.chain.n_links()
            && self.fingertips.len() == geometry.fingertips.len()
    }

    /// Signed distances (m) from each fingertip point to the object after the last check:
    /// positive outside, negative inside (the depth in the deepest hull).
    #[inline]
    pub fn fingertip_distances(&self) -> &[f64] {
        &self.fingertips
    }

    /// Link poses (object frame) of the last check, in the geometry's link order.
    #[inline]
    pub fn link_poses(&self) -> &[Pose] {
        &self.links
    }
}

/// GJK between `g1` and `g2` (pose of `g2` in `g1`'s frame: `pos12`), started along `dir`:
/// closest points within `max_dist` (`exact`), or intersection, or neither.
#[inline]
fn gjk<G1: SupportMap + ?Sized, G2: SupportMap + ?Sized>(
    pos12: &Pose,
    g1: &G1,
    g2: &G2,
    max_dist: f64,
    exact: bool,
    dir: Vector,
    simplex: &mut VoronoiSimplex,
) -> GJKResult {
    let dir = dir.try_normalize().unwrap_or(Vector::X);
    simplex.reset(CsoPoint::from_shapes(pos12, g1, g2, dir));
    gjk::closest_points(pos12, g1, g2, max_dist, exact, simplex)
}

/// Penetration depth (≤ 0) by EPA from the simplex of a GJK that found an intersection.
#[inline]
fn epa_depth<G1: SupportMap + ?Sized, G2: SupportMap + ?Sized>(
    pos12: &Pose,
    g1: &G1,
    g2: &G2,
    simplex: &VoronoiSimplex,
    epa: &mut EPA,
) -> f64 {
    // Same convention as parry's own contact query: EPA's points and normal are in g1's frame.
    match epa.closest_points(pos12, g1, g2, simplex) {
        Some((p1, p2, n)) => (p2 - p1).dot(n).min(0.0),
        // EPA gives up only on degenerate, grazing configurations: depth zero.
        None => 0.0,
    }
}

/// Signed distance between `g1` and `g2` (pose of `g2` in `g1`'s frame: `pos12`), or `None` when
/// it exceeds `max_dist`. Negative: penetration depth by EPA. Also the narrow-phase calls run
/// (1, or 2 with EPA).
#[inline]
fn signed_distance<G1: SupportMap + ?Sized, G2: SupportMap + ?Sized>(
    pos12: &Pose,
    g1: &G1,
    g2: &G2,
    max_dist: f64,
    init_dir: Vector,
    simplex: &mut VoronoiSimplex,
    epa: &mut EPA,
) -> (Option<f64>, usize) {
    match gjk(pos12, g1, g2, max_dist, true, init_dir, simplex) {
        GJKResult::ClosestPoints(p1, p2, n) => (Some((p2 - p1).dot(n)), 1),
        GJKResult::Intersection => (Some(epa_depth(pos12, g1, g2, simplex, epa)), 2),
        GJKResult::Proximity(_) | GJKResult::NoIntersection(_) => (None, 1),
    }
}

/// Whether two boxes (centre, half extents) come within `gap` of each other.
#[inline(always)]
fn boxes_near(c1: Vector, h1: Vector, c2: Vector, h2: Vector, gap: f64) -> bool {
    let d = (c1 - c2).abs() - h1 - h2;
    d.max_element() <= gap
}

/// Distance from a point to a box (0 inside).
#[inline(always)]
fn box_distance(p: Vector, c: Vector, h: Vector) -> f64 {
    ((p - c).abs() - h).max(Vector::ZERO).length()
}

impl HandObjectGeometry {
    /// Compiles a validated spec. Errors with [`ModelError::Geometry`] when a hull has no volume.
    pub fn new(spec: &GeometrySpec) -> Result<Self, ModelError> {
        let h = &spec.hand;
        let mut link_hulls = Vec::new();
        for (i, l) in h.links.iter().enumerate() {
            for (k, pts) in l.hulls.iter().enumerate() {
                link_hulls.push((
                    i,
                    Hull::new(
                        &format!("geometry.hand.links[{i}].hulls[{k}]"),
                        pts,
                        l.triangles.get(k).filter(|t| !t.is_empty()).map(Vec::as_slice),
                    )?,
                ));
            }
        }
        let object = spec
            .object
            .hulls
            .iter()
            .enumerate()
            .map(|(k, pts)| {
                let tris = spec
                    .object
                    .triangles
                    .get(k)
                    .filter(|t| !t.is_empty())
                    .map(Vec::as_slice);
                Hull::new(&format!("geometry.object.hulls[{k}]"), pts, tris)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let (mut lo, mut hi) = (Vector::splat(f64::INFINITY), Vector::splat(f64::NEG_INFINITY));
        for o in &object {
            lo = lo.min(o.center - o.half);
            hi = hi.max(o.center + o.half);
        }
        Ok(Self {
            chain: KinematicChain::new(h),
            link_hulls,
            object,
            object_center: (lo + hi) * 0.5,
            object_half: (hi - lo) * 0.5,
            fingertips: h
                .fingertips
                .iter()
                .map(|t| (t.link, Vector::new(t.point[0], t.point[1], t.point[2])))
                .collect(),
            link_names: h.links.iter().map(|l| l.name.clone()).collect(),
            fingertip_names: h.fingertips.iter().map(|t| t.name.clone()).collect(),
        })
    }

    /// Number of links of the chain.
    #[inline]
    pub fn n_links(&self) -> usize {
        self.chain.n_links()
    }
    /// Link names, in link order.
    pub fn link_names(&self) -> &[String] {
        &self.link_names
    }
    /// Fingertip names, in the order of [`CheckWorkspace::fingertip_distances`].
    pub fn fingertip_names(&self) -> &[String] {
        &self.fingertip_names
    }
    /// Number of object hulls.
    pub fn n_object_hulls(&self) -> usize {
        self.object.len()
    }
    /// Number of link hulls.
    pub fn n_link_hulls(&self) -> usize {
        self.link_hulls.len()
    }

    /// Forward kinematics: link poses in the object frame for the palm at `palm` (object frame)
    /// and the model outputs `outputs`, into `ws.link_poses()`.
    #[inline]
    pub fn link_poses(&self, palm: &Pose, outputs: &[f64], ws: &mut CheckWorkspace) {
        let CheckWorkspace { values, links, .. } = ws;
        self.chain.link_poses(palm, outputs, values, links);
    }

    /// Smallest signed distance between any link hull and the object at the link poses in `ws`
    /// (from [`link_poses`](Self::link_poses)), capped above at `horizon`.
    ///
    /// While no pair penetrates deeper than `tolerance`, the result is exact (GJK, and EPA for
    /// shallow penetrations). The scan stops at the first pair known to penetrate deeper:
    /// GJK first tests the link hull eroded by `tolerance` (scaled about its centroid, which keeps
    /// it inside the erosion: if it still meets the object hull, the depth exceeds `tolerance`,
    /// no EPA needed), then by 4 and 16 times the tolerance, and the result is minus the deepest
    /// level that still meets it, a lower bound on the depth. This bounds the cost of colliding
    /// placements, which the fallback meets most.
    ///
    /// Once the workspace's budget is spent ([`CheckWorkspace::set_budget`]) no further pair is
    /// started and [`CheckWorkspace::budget_exhausted`] is set; the result is then the smallest
    /// distance among the pairs tested.
    pub fn clearance_at_links(&self, horizon: f64, tolerance: f64, ws: &mut CheckWorkspace) -> f64 {
        let CheckWorkspace {
            links,
            simplex,
            erosion_simplex,
            epa,
            pairs,
            narrow,
            budget,
            exhausted,
            ..
        } = ws;
        // Broad phase: pairs whose boxes and balls come within the horizon, the most overlapping
        // balls first, so that a colliding placement meets a deep pair early and stops.
        pairs.clear();
        for (li, (link, hull)) in self.link_hulls.iter().enumerate() {
            let pose = &links[*link];
            let m = pose.rotation;
            // World box of the link hull: centre moved, half extents through |R|.
            let c = pose.transform_point(hull.center);
            let (cx, cy, cz) = (m * Vector::X, m * Vector::Y, m * Vector::Z);
            let h = cx.abs() * hull.half.x + cy.abs() * hull.half.y + cz.abs() * hull.half.z;
            if !boxes_near(c, h, self.object_center, self.object_half, horizon) {
                continue;
            }
            for (oi, o) in self.object.iter().enumerate() {
                let gap = (c - o.center).length() - hull.radius - o.radius;
                if gap <= horizon
                    && boxes_near(c, h, o.center, o.half, horizon)
                    && pairs.len() < pairs.capacity()
                {
                    pairs.push((gap, li as u32, oi as u32));
                }
            }
        }
        pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let mut best = horizon;
        for &(gap, li, oi) in pairs.iter() {
            if gap > best {
                continue;
            }
            if *narrow >= *budget {
                *exhausted = true;
                return best;
            }
            let (link, hull) = &self.link_hulls[li as usize];
            let o = &self.object[oi as usize];
            let pos12 = links[*link].inverse();
            // Start GJK along the line between the two hulls' centres (link frame).
            let dir = pos12.transform_point(o.center) - hull.center;
            let (g1, g2) = (Warm::new(&hull.shape), Warm::new(&o.shape));
            *narrow += 1;
            match gjk(&pos12, &g1, &g2, best, true, dir, simplex) {
                GJKResult::ClosestPoints(p1, p2, n) => best = best.min((p2 - p1).dot(n)),
                GJKResult::Intersection => {
                    let (depth, calls) =
                        Self::depth_level(hull, &pos12, &g1, &g2, tolerance, simplex, erosion_simplex);
                    *narrow += calls;
                    if depth > 0.0 {
                        // At least `depth` deep: reported a hair beyond it, so that a level
                        // equal to the tolerance still reads as colliding.
                        return -depth * (1.0 + 1e-9) - 1e-12;
                    }
                    // Shallow: EPA says whether it is within the tolerance.
                    *narrow += 1;
                    best = best.min(epa_depth(&pos12, &g1, &g2, simplex, epa));
                    if best < -tolerance {
                        return best;
                    }
                }
                GJKResult::Proximity(_) | GJKResult::NoIntersection(_) => {}
            }
        }
        best
    }

    /// The deepest of [`DEPTH_LEVELS`] (times `tolerance`) at which the eroded link hull still
    /// meets the object hull, or 0 when even the first does not; and the GJK runs it took.
    #[inline]
    fn depth_level(
        hull: &Hull,
        pos12: &Pose,
        link: &Warm<'_>,
        object: &Warm<'_>,
        tolerance: f64,
        intersection: &VoronoiSimplex,
        simplex: &mut VoronoiSimplex,
    ) -> (f64, usize) {
        // Warm start: the simplex that proved the hulls intersect, its link-hull points scaled
        // like the hull (a scaled support point is the scaled hull's support point along the
        // same direction). While it still encloses the origin, GJK stops at its first projection.
        simplex.clone_from(intersection);
        let mut prev_scale = 1.0;
        let mut level = 0.0;
        let mut calls = 0;
        for k in DEPTH_LEVELS {
            let t = k * tolerance.max(1e-6);
            let scale = 1.0 - t / hull.inradius;
            if scale.is_nan() || scale <= 0.0 {
                break;
            }
            let eroded = Scaled {
                hull: link,
                center: hull.centroid,
                scale,
            };
            let (c, f) = (hull.centroid, scale / prev_scale);
            simplex.modify_pnts(&|p: &mut CsoPoint| {
                p.orig1 = c + (p.orig1 - c) * f;
                p.point = p.orig1 - p.orig2;
            });
            prev_scale = scale;
            calls += 1;
            if gjk::closest_points(pos12, &eroded, object, 0.0, false, simplex) != GJKResult::Intersection {
                break;
            }
            level = t;
        }
        (level, calls)
    }

    /// Signed distance of each fingertip point to the object at the link poses in `ws`, into
    /// `ws.fingertip_distances()`: exact outside (branch and bound over the hulls' boxes),
    /// and inside the depth in the deepest hull.
    pub fn fingertip_distances_at_links(&self, ws: &mut CheckWorkspace) {
        let CheckWorkspace {
            links,
            fingertips,
            simplex,
            epa,
            narrow,
            ..
        } = ws;
        for (out, (link, point)) in fingertips.iter_mut().zip(&self.fingertips) {
            let p = links[*link].transform_point(*point);
            let tip = ConstantPoint(p);
            // Lower bound on the distance from p to a hull: its box's and its ball's.
            let bound = |o: &Hull| box_distance(p, o.center, o.half).max((p - o.center).length() - o.radius);
            // The hull with the nearest box first, so that the bound prunes the rest early.
            let first = self
                .object
                .iter()
                .enumerate()
                .map(|(i, o)| (bound(o), i))
                .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a })
                .1;
            let mut best = f64::INFINITY;
            let order = std::iter::once(first).chain((0..self.object.len()).filter(|&i| i != first));
            for o in order.map(|i| &self.object[i]) {
                if bound(o) >= best.max(0.0) {
                    continue;
                }
                let max = if best.is_finite() { best.max(0.0) } else { f64::MAX };
                let dir = p - o.center;
                let hull = Warm::new(&o.shape);
                let (d, calls) = signed_distance(&Pose::IDENTITY, &hull, &tip, max, dir, simplex, epa);
                *narrow += calls;
                if let Some(d) = d {
                    best = best.min(d);
                }
            }
            *out = best;
        }
    }

    /// Places the hand (`palm` in the object frame, `outputs` from the model) and returns its
    /// clearance (see [`clearance_at_links`](Self::clearance_at_links)).
    #[inline]
    pub fn clearance(
        &self,
        palm: &Pose,
        outputs: &[f64],
        horizon: f64,
        tolerance: f64,
        ws: &mut CheckWorkspace,
    ) -> f64 {
        self.link_poses(palm, outputs, ws);
        self.clearance_at_links(horizon, tolerance, ws)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fixtures::toy_spec as spec;
    use crate::hull::ellipsoid_points;
    use parry3d_f64::math::Rotation;

    #[test]
    fn clearance_of_separated_and_penetrating_cubes() {
        let mut s = spec();
        s.validate(1, Some("toy")).unwrap();
        let g = HandObjectGeometry::new(&s).unwrap();
        let mut ws = CheckWorkspace::new(&g);
        // Palm cube spans z in [-0.02, 0]; object face at z = 0.05: gap 0.05 (beyond horizon).
        let palm = Pose::IDENTITY;
        assert_eq!(g.clearance(&palm, &[0.0], 0.01, 1.0, &mut ws), 0.01);
        assert!((g.clearance(&palm, &[0.0], 1.0, 1.0, &mut ws) - 0.05).abs() < 1e-9);
        // Palm raised by 0.053: the palm's top face 3 mm inside the object.
        let up = Pose::from_translation(Vector::new(0.0, 0.0, 0.053));
        assert!((g.clearance(&up, &[0.0], 0.01, 1.0, &mut ws) + 0.003).abs() < 1e-9);
        g.fingertip_distances_at_links(&mut ws);
        // Fingertip point at (0.055, 0, 0.043): 7 mm below the face z = 0.05, 5 mm outside x.
        let d = ws.fingertip_distances()[0];
        assert!((d - 0.005f64.hypot(0.007)).abs() < 1e-9, "{d}");
    }

    #[test]
    fn deep_penetrations_are_bounded_without_epa_and_never_overstated() {
        let mut s = spec();
        s.validate(1, None).unwrap();
        let g = HandObjectGeometry::new(&s).unwrap();
        let mut ws = CheckWorkspace::new(&g);
        // The palm's top face (z = 0 in the palm frame) reaches depth `d` into the object's
        // bottom face at z = 0.05.
        for d in [0.0005, 0.002, 0.005, 0.012, 0.03] {
            let palm = Pose::from_translation(Vector::new(0.0, 0.0, 0.05 + d));
            let c = g.clearance(&palm, &[0.0], 0.005, 1e-3, &mut ws);
            assert!(
                c >= -d - 1e-12,
                "depth {d}: reported {c} is deeper than the truth"
            );
            if d <= 1e-3 {
                assert!((c + d).abs() < 1e-9, "shallow contacts are exact: {c} vs {d}");
            } else {
                assert!(c < -1e-3, "depth {d} beyond the tolerance must collide: {c}");
            }
        }
    }

    /// The eroded-hull levels by cold-started GJK, the definition the warm start must reproduce.
    fn cold_depth_level(hull: &Hull, pos12: &Pose, o: &Hull, tolerance: f64) -> f64 {
        let mut simplex = VoronoiSimplex::new();
        let mut level = 0.0;
        for k in DEPTH_LEVELS {
            let t = k * tolerance;
            let scale = 1.0 - t / hull.inradius;
            if scale <= 0.0 {
                break;
            }
            let eroded = Scaled {
                hull: &hull.shape,
                center: hull.centroid,
                scale,
            };
            let dir = pos12.transform_point(o.center) - hull.center;
            if gjk(pos12, &eroded, &o.shape, 0.0, false, dir, &mut simplex) != GJKResult::Intersection {
                break;
            }
            level = t;
        }
        level
    }

    #[test]
    fn warm_started_depth_levels_equal_cold_ones() {
        let mut rng = crate::synthetic::SplitMix64::new(9);
        let (mut simplex, mut erosion) = (VoronoiSimplex::new(), VoronoiSimplex::new());
        let mut intersecting = 0;
        let mut levels = [0usize; 4];
        for _ in 0..3000 {
            let link = Hull::new("link", &ellipsoid_points(&mut rng, 80, [0.03, 0.02, 0.025]), None).unwrap();
            let object = Hull::new(
                "object",
                &ellipsoid_points(&mut rng, 160, [0.05, 0.03, 0.04]),
                None,
            )
            .unwrap();
            // The link's centre within 7 cm of the object's: separated, grazing and deep pairs.
            let q = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
            let pose = Pose::from_parts(
                Vector::new(0.03 * rng.normal(), 0.03 * rng.normal(), 0.03 * rng.normal()),
                Rotation::from_xyzw(q[0], q[1], q[2], q[3]).normalize(),
            );
            let pos12 = pose.inverse();
            let dir = pos12.transform_point(object.center) - link.center;
            let (g1, g2) = (Warm::new(&link.shape), Warm::new(&object.shape));
            if gjk(&pos12, &g1, &g2, 0.0, false, dir, &mut simplex) != GJKResult::Intersection {
                continue;
            }
            intersecting += 1;
            let tolerance = 5e-4;
            let (warm, _) =
                HandObjectGeometry::depth_level(&link, &pos12, &g1, &g2, tolerance, &simplex, &mut erosion);
            let cold = cold_depth_level(&link, &pos12, &object, tolerance);
            assert_eq!(warm, cold, "warm {warm} vs cold {cold}");
            levels[DEPTH_LEVELS.iter().filter(|&&k| k * tolerance <= warm).count()] += 1;
        }
        // Every outcome occurs, so that the comparison covers each branch.
        assert!(
            intersecting > 500 && levels.iter().all(|&n| n > 20),
            "{intersecting} {levels:?}"
        );
    }
}
