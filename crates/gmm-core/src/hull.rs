//! Convex hulls: parry's hull of a point set (with the check that it has a volume), and the
//! hull types the distance queries of [`crate::collision`] run on: a support function that
//! climbs the vertex graph, and a hull with its bounding box, ball and inradius.

use parry3d_f64::math::Vector;
use parry3d_f64::shape::{ConvexPolyhedron, SupportMap};

use crate::error::ModelError;

/// Whether the points span a volume: the farthest point from the plane through three spread-out
/// points must be off it by more than 1e-9 of the set's extent.
fn spans_volume(v: &[Vector]) -> bool {
    let Some(&a) = v.first() else { return false };
    let far = |score: &dyn Fn(Vector) -> f64| {
        v.iter().copied().fold((a, 0.0), |best, p| {
            let s = score(p);
            if s > best.1 {
                (p, s)
            } else {
                best
            }
        })
    };
    let (b, ab) = far(&|p| (p - a).length());
    if ab <= 0.0 {
        return false;
    }
    let u = (b - a) / ab;
    let (c, _) = far(&|p| (p - a).cross(u).length());
    let n = (c - a).cross(b - a);
    let Some(n) = n.try_normalize() else { return false };
    let (_, h) = far(&|p| (p - a).dot(n).abs());
    h > 1e-9 * ab
}

/// Whether the points span a volume ([`spans_volume`]); the cheap test a model's validation runs,
/// leaving the hull itself to the one compile that needs it.
pub(crate) fn points_span_volume(pts: &[[f64; 3]]) -> bool {
    let v: Vec<Vector> = pts.iter().map(|p| Vector::new(p[0], p[1], p[2])).collect();
    spans_volume(&v)
}

/// Checks a hull's triangles from a model file against its points: every index in range, every
/// point a vertex, a closed surface wound one way (each directed edge once, its reverse once),
/// no triangle of zero area, and every point on or behind every triangle's plane (within 1e-9
/// of the extent), which makes the surface convex and outward. `O(triangles · points)`.
pub(crate) fn check_triangles(pts: &[[f64; 3]], tris: &[[u32; 3]]) -> Result<(), String> {
    let n = pts.len();
    let v: Vec<Vector> = pts.iter().map(|p| Vector::new(p[0], p[1], p[2])).collect();
    // Euler's formula for a closed triangulated sphere: F = 2V − 4.
    if tris.len() != 2 * n.saturating_sub(2) {
        return Err(format!(
            "{} points need {} triangles on a closed hull, found {}",
            n,
            2 * n.saturating_sub(2),
            tris.len()
        ));
    }
    let mut used = vec![false; n];
    let mut edges = Vec::with_capacity(3 * tris.len());
    for (t, tri) in tris.iter().enumerate() {
        if let Some(&i) = tri.iter().find(|&&i| i as usize >= n) {
            return Err(format!("triangle {t} names point {i} of {n}"));
        }
        for k in 0..3 {
            used[tri[k] as usize] = true;
            edges.push((tri[k], tri[(k + 1) % 3]));
        }
    }
    if let Some(i) = used.iter().position(|u| !u) {
        return Err(format!("point {i} is on no triangle"));
    }
    edges.sort_unstable();
    if edges.windows(2).any(|w| w[0] == w[1]) {
        return Err("an edge is wound the same way twice (not a closed surface wound one way)".into());
    }
    if edges.iter().any(|&(a, b)| edges.binary_search(&(b, a)).is_err()) {
        return Err("an edge has no reverse (the surface is open or wound both ways)".into());
    }
    let (lo, hi) = v.iter().fold((v[0], v[0]), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let extent = (hi - lo).length();
    // Coordinates in three columns, so that the height scan below vectorizes.
    let (xs, ys, zs): (Vec<f64>, Vec<f64>, Vec<f64>) = pts.iter().map(|p| (p[0], p[1], p[2])).collect();
    for (t, tri) in tris.iter().enumerate() {
        let [a, b, c] = tri.map(|i| v[i as usize]);
        let normal = (b - a).cross(c - a);
        let area2 = normal.length();
        if area2 <= 1e-12 * extent * extent {
            return Err(format!("triangle {t} has no area"));
        }
        let normal = normal / area2;
        // Highest point over the triangle's plane: max_p n·p − n·a.
        let top = xs
            .iter()
            .zip(&ys)
            .zip(&zs)
            .map(|((x, y), z)| normal.x * x + normal.y * y + normal.z * z)
            .fold(f64::NEG_INFINITY, f64::max);
        if top - normal.dot(a) > 1e-9 * extent {
            return Err(format!(
                "a point lies in front of triangle {t} (the hull is not convex, or the triangle faces inward)"
            ));
        }
    }
    Ok(())
}

/// parry's hull from checked triangles ([`check_triangles`]): the adjacency only, no hull search.
fn hull_from_triangles(pts: &[[f64; 3]], tris: &[[u32; 3]]) -> Option<ConvexPolyhedron> {
    let v: Vec<Vector> = pts.iter().map(|p| Vector::new(p[0], p[1], p[2])).collect();
    // As for the hull builder: parry asserts on some meshes; a model file must not panic.
    std::panic::catch_unwind(|| ConvexPolyhedron::from_convex_mesh(v, tris))
        .ok()
        .flatten()
}

/// parry's convex hull of a point set; `None` when the points span no volume.
pub(crate) fn convex_hull(pts: &[[f64; 3]]) -> Option<ConvexPolyhedron> {
    let v: Vec<Vector> = pts.iter().map(|p| Vector::new(p[0], p[1], p[2])).collect();
    if !spans_volume(&v) {
        return None;
    }
    // parry's hull builder panics on some degenerate inputs rather than returning None; a model
    // file must never take the process down, so the panic is contained here (load time only).
    std::panic::catch_unwind(|| ConvexPolyhedron::from_convex_hull(&v))
        .ok()
        .flatten()
}

/// A convex hull whose support function climbs the vertex graph instead of scanning every vertex.
///
/// parry's `ConvexPolyhedron` scans all `n` points per support call, and GJK and EPA make tens of
/// calls per pair: for hulls of 100–160 points that dominated the check. On a convex polytope a
/// vertex that no neighbour beats along `dir` is the global maximum of `p · dir` (the simplex
/// method's argument), so climbing from a good start visits a handful of vertices. Each step
/// strictly increases `p · dir`, so the climb ends after at most `n` steps.
#[derive(Debug, Clone)]
pub(crate) struct ClimbingHull {
    points: Vec<Vector>,
    /// Neighbours of vertex `i`: `neighbours[offsets[i]..offsets[i + 1]]`.
    offsets: Vec<u32>,
    neighbours: Vec<u32>,
    /// Start vertices: the extreme points along the 26 directions of [`start_cell`]'s cells
    /// (27 entries; the centre cell is never used).
    starts: [u32; 27],
}

/// The cell of `dir` in a 3 × 3 × 3 grid of directions: each coordinate is −1, 0 or 1 as the
/// component is below −½, within ±½ or above ½ of the largest magnitude, giving cells
/// `Σ 3^k (c_k + 1)` (never the centre, 13, for a non-zero `dir`).
#[inline]
fn start_cell(dir: Vector) -> usize {
    let h = 0.5 * dir.abs().max_element();
    let c = |x: f64| (x > h) as usize + (x >= -h) as usize;
    c(dir.x) + 3 * c(dir.y) + 9 * c(dir.z)
}

/// Below this many points a plain scan is as fast as climbing.
const SCAN_BELOW: usize = 16;

impl ClimbingHull {
    pub(crate) fn new(hull: &ConvexPolyhedron) -> Self {
        let points = hull.points().to_vec();
        let n = points.len();
        // The edge list in compressed rows, sorted and deduplicated per vertex: one count pass,
        // one fill pass, no per-vertex vectors (this runs for every hull of every model loaded).
        let edges = || {
            hull.edges().iter().filter_map(|e| {
                let [a, b] = e.vertices;
                ((a as usize) < n && (b as usize) < n && a != b).then_some((a as usize, b as usize))
            })
        };
        let mut start = vec![0u32; n + 1];
        for (a, b) in edges() {
            start[a + 1] += 1;
            start[b + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut raw = vec![0u32; start[n] as usize];
        for (a, b) in edges() {
            raw[fill[a] as usize] = b as u32;
            fill[a] += 1;
            raw[fill[b] as usize] = a as u32;
            fill[b] += 1;
        }
        let mut offsets = Vec::with_capacity(n + 1);
        let mut neighbours = Vec::with_capacity(raw.len());
        offsets.push(0);
        for i in 0..n {
            let row = &mut raw[start[i] as usize..start[i + 1] as usize];
            row.sort_unstable();
            let mut last = u32::MAX;
            for &v in row.iter() {
                if v != last {
                    neighbours.push(v);
                    last = v;
                }
            }
            offsets.push(neighbours.len() as u32);
        }
        let scan = |dir: Vector| {
            (0..n)
                .max_by(|&i, &j| points[i].dot(dir).total_cmp(&points[j].dot(dir)))
                .unwrap_or(0) as u32
        };
        let mut starts = [0u32; 27];
        for (cell, start) in starts.iter_mut().enumerate() {
            let c = |k: usize| ((cell / 3usize.pow(k as u32)) % 3) as f64 - 1.0;
            *start = scan(Vector::new(c(0), c(1), c(2)));
        }
        Self {
            points,
            offsets,
            neighbours,
            starts,
        }
    }
}

impl ClimbingHull {
    /// The precomputed extreme vertex along the nearest of 26 directions (the cube's faces, edges
    /// and corners) to `dir`.
    #[inline]
    fn start(&self, dir: Vector) -> usize {
        self.starts[start_cell(dir)] as usize
    }

    /// Climbs from vertex `from` to a vertex maximizing `p · dir` and returns its index.
    #[inline]
    fn climb(&self, from: usize, dir: Vector) -> usize {
        let pts = &self.points;
        let mut best = from;
        let mut best_d = pts[best].dot(dir);
        loop {
            let mut next = best;
            let (lo, hi) = (self.offsets[best] as usize, self.offsets[best + 1] as usize);
            for &nb in &self.neighbours[lo..hi] {
                let d = pts[nb as usize].dot(dir);
                if d > best_d {
                    best_d = d;
                    next = nb as usize;
                }
            }
            if next == best {
                return best;
            }
            best = next;
        }
    }

    #[inline]
    fn scan(&self, dir: Vector) -> Vector {
        let pts = &self.points;
        let mut best = pts[0];
        let mut best_d = best.dot(dir);
        for &p in &pts[1..] {
            let d = p.dot(dir);
            if d > best_d {
                best = p;
                best_d = d;
            }
        }
        best
    }
}

impl SupportMap for ClimbingHull {
    #[inline]
    fn local_support_point(&self, dir: Vector) -> Vector {
        if self.points.len() < SCAN_BELOW {
            return self.scan(dir);
        }
        self.points[self.climb(self.start(dir), dir)]
    }
}

/// A [`ClimbingHull`] that starts each climb at the previous call's answer. GJK and EPA ask for
/// support points along slowly turning directions, so the last vertex is usually the answer or
/// one step from it. One is made per pair query: the memory is local to that query.
pub(crate) struct Warm<'a> {
    hull: &'a ClimbingHull,
    last: std::cell::Cell<u32>,
}

impl<'a> Warm<'a> {
    #[inline]
    pub(crate) fn new(hull: &'a ClimbingHull) -> Self {
        Self {
            hull,
            last: std::cell::Cell::new(u32::MAX),
        }
    }
}

impl SupportMap for Warm<'_> {
    #[inline]
    fn local_support_point(&self, dir: Vector) -> Vector {
        let h = self.hull;
        if h.points.len() < SCAN_BELOW {
            return h.scan(dir);
        }
        let last = self.last.get();
        let from = if last == u32::MAX {
            h.start(dir)
        } else {
            last as usize
        };
        let i = h.climb(from, dir);
        self.last.set(i as u32);
        h.points[i]
    }
}

/// A convex hull and its axis-aligned box in its own frame.
#[derive(Debug, Clone)]
pub(crate) struct Hull {
    pub(crate) shape: ClimbingHull,
    pub(crate) center: Vector,
    pub(crate) half: Vector,
    /// Radius of the ball about `center` that holds the hull.
    pub(crate) radius: f64,
    /// The vertex centroid (inside the hull) and its distance to the nearest face plane: the hull
    /// scaled about `centroid` by `1 − t / inradius` lies inside its erosion by `t`.
    pub(crate) centroid: Vector,
    pub(crate) inradius: f64,
}

impl Hull {
    /// The hull of `pts`, from its triangles when the model file gives them (checked by
    /// validation; building the hull from scratch is most of a model's load time), else by
    /// parry's hull builder. Errors with [`ModelError::Geometry`] naming `field` when the points
    /// span no volume or parry rejects the triangles.
    pub(crate) fn new(
        field: &str,
        pts: &[[f64; 3]],
        triangles: Option<&[[u32; 3]]>,
    ) -> Result<Self, ModelError> {
        let hull = match triangles {
            Some(t) => hull_from_triangles(pts, t),
            None => convex_hull(pts),
        };
        let hull = hull.ok_or_else(|| ModelError::Geometry {
            field: field.into(),
            reason: "the points are coplanar or degenerate (no volume)".into(),
        })?;
        let aabb = hull.local_aabb();
        let center = aabb.center();
        let radius = hull
            .points()
            .iter()
            .map(|p| (*p - center).length())
            .fold(0.0, f64::max);
        let pts = hull.points();
        let centroid = pts.iter().fold(Vector::ZERO, |a, &p| a + p) / pts.len() as f64;
        let ids = hull.vertices_adj_to_face();
        let inradius = hull
            .faces()
            .iter()
            .map(|f| {
                f.normal
                    .dot(pts[ids[f.first_vertex_or_edge as usize] as usize] - centroid)
            })
            .fold(f64::INFINITY, f64::min)
            .max(0.0);
        Ok(Self {
            center,
            half: aabb.half_extents(),
            radius,
            centroid,
            inradius,
            shape: ClimbingHull::new(&hull),
        })
    }
}

/// Points on and inside an ellipsoid with half axes `a` (every other one a hull vertex).
#[cfg(test)]
pub(crate) fn ellipsoid_points(
    rng: &mut crate::synthetic::SplitMix64,
    n: usize,
    a: [f64; 3],
) -> Vec<[f64; 3]> {
    (0..n)
        .map(|i| {
            let v = [rng.normal(), rng.normal(), rng.normal()];
            let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let r = if i % 2 == 0 { 1.0 } else { 0.5 * rng.uniform() };
            [
                a[0] * r * v[0] / len,
                a[1] * r * v[1] / len,
                a[2] * r * v[2] / len,
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hull's vertices and parry's own outward triangles of them.
    fn points_and_triangles(seed: u64, n: usize) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let mut rng = crate::synthetic::SplitMix64::new(seed);
        let pts = ellipsoid_points(&mut rng, n, [0.04, 0.02, 0.03]);
        let v: Vec<Vector> = pts.iter().map(|p| Vector::new(p[0], p[1], p[2])).collect();
        let (verts, tris) = parry3d_f64::transformation::convex_hull(&v);
        (verts.iter().map(|p| [p.x, p.y, p.z]).collect(), tris)
    }

    #[test]
    fn a_hull_from_its_triangles_equals_the_built_one() {
        let (pts, tris) = points_and_triangles(11, 120);
        assert_eq!(check_triangles(&pts, &tris), Ok(()));
        let built = Hull::new("h", &pts, None).unwrap();
        let given = Hull::new("h", &pts, Some(&tris)).unwrap();
        assert_eq!(built.shape.points, given.shape.points);
        assert_eq!(built.shape.neighbours, given.shape.neighbours);
        assert_eq!((built.radius, built.inradius), (given.radius, given.inradius));
    }

    #[test]
    fn bad_triangles_are_named() {
        let (pts, tris) = points_and_triangles(12, 60);
        let fails = |p: &[[f64; 3]], t: &[[u32; 3]], says: &str| {
            let e = check_triangles(p, t).unwrap_err();
            assert!(e.contains(says), "{e:?} should say {says:?}");
        };
        fails(&pts, &tris[1..], "triangles on a closed hull");
        let mut t = tris.clone();
        t[0] = [t[0][0], t[0][2], t[0][1]];
        fails(&pts, &t, "edge");
        let mut t = tris.clone();
        t[3][1] = pts.len() as u32;
        fails(&pts, &t, "names point");
        // Every triangle flipped: closed and wound one way, but inward.
        let t: Vec<[u32; 3]> = tris.iter().map(|t| [t[0], t[2], t[1]]).collect();
        fails(&pts, &t, "in front of triangle");
        // A vertex pulled inside: the surface is no longer convex.
        let mut p = pts.clone();
        p[0] = [0.0; 3];
        fails(&p, &tris, "in front of triangle");
        // Two triangles swapped for two others over the same four points keep the count but
        // leave edges without their reverse.
        let mut t = tris.clone();
        t.swap_remove(0);
        t.push([tris[1][0], tris[1][2], tris[1][1]]);
        fails(&pts, &t, "edge");
    }

    #[test]
    fn climbing_support_equals_a_full_scan() {
        let mut rng = crate::synthetic::SplitMix64::new(3);
        // Points on an ellipsoid (all hull vertices) and inside it (not).
        let pts: Vec<[f64; 3]> = (0..400)
            .map(|i| {
                let v = [rng.normal(), rng.normal(), rng.normal()];
                let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                let r = if i % 2 == 0 { 1.0 } else { 0.5 * rng.uniform() };
                [0.05 * r * v[0] / n, 0.03 * r * v[1] / n, 0.02 * r * v[2] / n]
            })
            .collect();
        let hull = convex_hull(&pts).unwrap();
        let climbing = ClimbingHull::new(&hull);
        for _ in 0..2000 {
            let d = Vector::new(rng.normal(), rng.normal(), rng.normal());
            let scan = hull.local_support_point(d).dot(d);
            let climb = climbing.local_support_point(d).dot(d);
            assert!((scan - climb).abs() <= 1e-15, "{scan} vs {climb}");
        }
    }

    #[test]
    fn warm_climbing_equals_a_full_scan_from_any_previous_vertex() {
        let mut rng = crate::synthetic::SplitMix64::new(5);
        let hull = convex_hull(&ellipsoid_points(&mut rng, 300, [0.04, 0.02, 0.03])).unwrap();
        let climbing = ClimbingHull::new(&hull);
        let warm = Warm::new(&climbing);
        // Directions that jump (random) and that turn slowly (GJK's pattern), interleaved.
        let mut d = Vector::X;
        for i in 0..4000 {
            d = if i % 3 == 0 {
                Vector::new(rng.normal(), rng.normal(), rng.normal())
            } else {
                (d + 0.05 * Vector::new(rng.normal(), rng.normal(), rng.normal())).normalize()
            };
            let scan = hull.local_support_point(d).dot(d);
            let climb = warm.local_support_point(d).dot(d);
            assert!((scan - climb).abs() <= 1e-15, "{scan} vs {climb}");
        }
    }
}
