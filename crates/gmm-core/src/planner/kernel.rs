//! The query path's arithmetic: Mahalanobis distances, membership, projection and GMR over
//! blocks of components, compiled for the build target and for AVX2 + FMA.
//!
//! The kernels are compiled twice, for the build target and for AVX2 + FMA, and the planner picks
//! one at construction from what the CPU reports. Results of the two agree to rounding (about
//! 1e-15 relative), and each is bit-for-bit reproducible on its own.

// Lane loops index several arrays in lockstep; `for l in 0..LANES` says that more plainly than zips.
#![allow(clippy::needless_range_loop)]

use super::{tri, Planner, QueryPlan, Workspace, MAX_ATTEMPTS};
use crate::fastmath;

/// The instruction set of the query path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Simd {
    /// Whatever the build target guarantees (SSE2 on x86-64).
    Baseline,
    /// 256-bit vectors and fused multiply-add, detected at run time.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx2Fma,
}

impl Simd {
    pub(super) fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            return Self::Avx2Fma;
        }
        Self::Baseline
    }
}

/// Components are processed in blocks of this many lanes: one or two SIMD registers per
/// accumulator, no scalar remainder loop (the last block is padded with inert components).
pub(super) const LANES: usize = 8;
/// A padded component sits this far from every query (in whitened units), so that its
/// exponentials underflow to exactly 0 and it is never the nearest.
pub(super) const PAD_FAR: f64 = 1e100;

/// One entry of a block of [`LANES`] components.
pub(super) type Block = [f64; LANES];

#[cfg(target_arch = "x86_64")]
use crate::avx2;

/// Entry `e` (of `per` entries) of component `c` in a block-major buffer.
#[inline]
pub(super) fn blocked(buf: &mut [Block], c: usize, e: usize, per: usize) -> &mut f64 {
    &mut buf[(c / LANES) * per + e][c % LANES]
}

impl Planner {
    /// The query path proper, on a query known to be finite and of the right length; runs the
    /// kernel compiled for the best instruction set found at construction.
    #[inline]
    pub(super) fn plan_checked(&self, query: &[f64], ws: &mut Workspace) -> QueryPlan {
        #[cfg(target_arch = "x86_64")]
        if self.simd == Simd::Avx2Fma {
            // SAFETY: `Simd::detect` found AVX2 and FMA on this CPU.
            return unsafe { self.plan_avx2_fma(query, ws) };
        }
        self.plan_kernel::<false>(query, ws)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn plan_avx2_fma(&self, query: &[f64], ws: &mut Workspace) -> QueryPlan {
        self.plan_kernel::<true>(query, ws)
    }

    /// Squared Mahalanobis distances (and whitened residuals) with the best kernel available.
    #[inline(always)]
    fn mahalanobis_sq_fast<const FMA: bool>(&self, q: &[f64], d2: &mut [Block], resid: &mut [Block]) {
        #[cfg(target_arch = "x86_64")]
        if FMA {
            // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
            return unsafe { avx2::mahalanobis_sq(&self.whitening, &self.neg_white_mean, q, d2, resid) };
        }
        self.mahalanobis_sq::<FMA>(q, d2, resid)
    }

    /// Squared Mahalanobis distances of `μ_b + a (q − μ_b)` (normalized space) to every
    /// component, from the whitened residuals `resid` of `q`:
    /// `W_k (μ_b + a (q − μ_b) − μ_k) = a W_k (q − μ_k) + (1 − a) W_k (μ_b − μ_k)`, the last
    /// factor precomputed per pair, so `dq` multiply-adds per component replace a triangular
    /// product.
    #[inline(always)]
    fn segment_sq_fast<const FMA: bool>(&self, a: f64, b: usize, resid: &[Block], d2: &mut [Block]) {
        let row = self.kp / LANES * self.dq;
        let pair = &self.pair_white[b * row..(b + 1) * row];
        #[cfg(target_arch = "x86_64")]
        if FMA {
            // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
            return unsafe { avx2::segment_sq(a, resid, pair, self.dq, d2) };
        }
        let dq = self.dq;
        for (out, (r, u)) in d2
            .iter_mut()
            .zip(resid.chunks_exact(dq).zip(pair.chunks_exact(dq)))
        {
            let mut sum = [0.0f64; LANES];
            for (ri, ui) in r.iter().zip(u) {
                for l in 0..LANES {
                    let x = fastmath::fmadd::<FMA>(a, ri[l], (1.0 - a) * ui[l]);
                    sum[l] = fastmath::fmadd::<FMA>(x, x, sum[l]);
                }
            }
            *out = sum;
        }
    }

    /// GMR mean and covariance with the best kernel available.
    #[inline(always)]
    fn regress_fast<const FMA: bool>(
        &self,
        q: &[f64],
        beta: &[Block],
        beta2: &[Block],
        joints: &mut [f64],
        joints_cov: &mut [f64],
        cov_tri: &mut [f64],
    ) {
        #[cfg(target_arch = "x86_64")]
        if FMA {
            let dout = self.dout;
            // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
            unsafe {
                avx2::regress(
                    &self.regression,
                    &self.offset,
                    &self.cond_cov,
                    q,
                    beta,
                    beta2,
                    joints,
                    cov_tri,
                )
            };
            for o in 0..dout {
                joints[o] = joints[o] * self.o_scale[o] + self.o_shift[o];
            }
            let mut t = 0;
            for o in 0..dout {
                for p in 0..=o {
                    let v = cov_tri[t] * self.o_scale[o] * self.o_scale[p];
                    joints_cov[o * dout + p] = v;
                    joints_cov[p * dout + o] = v;
                    t += 1;
                }
            }
            return;
        }
        let _ = cov_tri;
        self.regress::<FMA>(q, beta, beta2, joints, joints_cov)
    }

    #[inline(always)]
    fn plan_kernel<const FMA: bool>(&self, query: &[f64], ws: &mut Workspace) -> QueryPlan {
        let Workspace {
            d2,
            resid,
            acc,
            beta,
            beta2,
            q,
            q0,
            q_star,
            joints,
            joints_cov,
            cov_tri,
            order,
            order_d2,
            ..
        } = ws;
        let dq = self.dq;
        self.normalize_query(query, q);

        // Membership (eq. 6–7) and the nearest component.
        self.mahalanobis_sq_fast::<FMA>(q, d2, resid);
        // The nearest component by d_k / σ_k: d_k² / σ_k² (rank_scale is 1 for one σ).
        let (mut nearest, mut best) = (0, f64::INFINITY);
        for (c, (&v, &r)) in d2.as_flattened()[..self.k]
            .iter()
            .zip(&self.rank_scale)
            .enumerate()
        {
            let key = v * r;
            if key < best {
                best = key;
                nearest = c;
            }
        }
        let best = d2.as_flattened()[nearest];
        if self.n_order > 0 {
            self.record_order(d2, nearest, q, q0, order, order_d2);
        }
        exp_neg_half::<FMA>(beta, d2);
        let membership = block_sum::<FMA>(beta);
        let distance = best.sqrt();
        let sigma = self.radius[nearest];

        // Projection (eq. 8–10): on the segment from the component mean to q, at distance sigma.
        let projected = distance > sigma;
        if projected {
            let ratio = sigma / distance;
            let mu = &self.mean_q[nearest * dq..(nearest + 1) * dq];
            for (qi, &m) in q.iter_mut().zip(mu) {
                *qi = m + ratio * (*qi - m);
            }
            self.segment_sq_fast::<FMA>(ratio, nearest, resid, d2);
            exp_neg_half::<FMA>(beta, d2);
            for ((s, &x), (&m, &sc)) in q_star
                .iter_mut()
                .zip(q.iter())
                .zip(self.q_shift.iter().zip(&self.q_scale))
            {
                *s = x * sc + m;
            }
        } else {
            for (s, &x) in q_star.iter_mut().zip(query) {
                *s = x;
            }
        }

        self.gmr_at::<FMA>(d2, acc, beta, beta2, q, joints, joints_cov, cov_tri);
        QueryPlan {
            projected,
            nearest_component: nearest,
            mahalanobis: distance,
            membership,
        }
    }

    /// GMR at the normalized query `q`, with `beta` holding `exp(−½ d_k²)` at `q` and `d2` the
    /// squared distances.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn gmr_at<const FMA: bool>(
        &self,
        d2: &[Block],
        acc: &mut [Block],
        beta: &mut [Block],
        beta2: &mut [Block],
        q: &[f64],
        joints: &mut [f64],
        joints_cov: &mut [f64],
        cov_tri: &mut [f64],
    ) {
        // GMR weights (eq. 16): β_k ∝ p_k N(q*; μ_q,k, Σ_qq,k) = weight_k · exp(−½ d_k²) up to a
        // common factor; `beta` holds exp(−½ d_k²) at q*.
        let mut total = weigh::<FMA>(beta, &self.weight);
        if total.is_nan() || total <= 1e-280 {
            // Every term underflowed (only far beyond sigma = 37): log-sum-exp,
            // β_k = exp(l_k − m) / Σ_j exp(l_j − m), l_k = log weight_k − ½ d_k², m = max_k l_k.
            let mut max_l = f64::NEG_INFINITY;
            for (a, (lw, v)) in acc.iter_mut().zip(self.log_weight.iter().zip(d2.iter())) {
                for l in 0..LANES {
                    a[l] = lw[l] - 0.5 * v[l];
                    max_l = max_l.max(a[l]);
                }
            }
            for (e, a) in beta.iter_mut().zip(acc.iter()) {
                for l in 0..LANES {
                    e[l] = fastmath::exp::<false>(a[l] - max_l);
                }
            }
            total = fastmath::sum(beta.as_flattened());
        }
        normalize::<FMA>(beta, beta2, 1.0 / total);

        self.regress_fast::<FMA>(q, beta, beta2, joints, joints_cov, cov_tri);
    }

    /// Fallback try: the query (kept normalized in `ws.q0`) projected onto the `sigma`-boundary
    /// of component `c` (squared distance `d2c`), or onto its mean when it is already inside,
    /// then regressed. Writes `ws.q_star`, `ws.joints` and `ws.joints_cov`.
    #[inline]
    pub(super) fn plan_component(&self, c: usize, d2c: f64, ws: &mut Workspace) {
        #[cfg(target_arch = "x86_64")]
        if self.simd == Simd::Avx2Fma {
            // SAFETY: `Simd::detect` found AVX2 and FMA on this CPU.
            return unsafe { self.plan_component_avx2_fma(c, d2c, ws) };
        }
        self.plan_component_kernel::<false>(c, d2c, ws)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn plan_component_avx2_fma(&self, c: usize, d2c: f64, ws: &mut Workspace) {
        self.plan_component_kernel::<true>(c, d2c, ws)
    }

    #[inline(always)]
    fn plan_component_kernel<const FMA: bool>(&self, c: usize, d2c: f64, ws: &mut Workspace) {
        let Workspace {
            d2,
            resid,
            acc,
            beta,
            beta2,
            q,
            q0,
            q_star,
            joints,
            joints_cov,
            cov_tri,
            ..
        } = ws;
        let dq = self.dq;
        let mu = &self.mean_q[c * dq..(c + 1) * dq];
        let distance = d2c.sqrt();
        // Inside the sigma-ball already (only possible when try 1 kept the query): the mean.
        let sigma = self.radius[c];
        let ratio = if distance > sigma { sigma / distance } else { 0.0 };
        for ((qi, &x), &m) in q.iter_mut().zip(q0.iter()).zip(mu) {
            *qi = m + ratio * (x - m);
        }
        // `resid` still holds the residuals of `q0`, from try 1's membership pass.
        self.segment_sq_fast::<FMA>(ratio, c, resid, d2);
        exp_neg_half::<FMA>(beta, d2);
        for ((s, &x), (&m, &sc)) in q_star
            .iter_mut()
            .zip(q.iter())
            .zip(self.q_shift.iter().zip(&self.q_scale))
        {
            *s = x * sc + m;
        }
        self.gmr_at::<FMA>(d2, acc, beta, beta2, q, joints, joints_cov, cov_tri);
    }

    /// Records the tries' components: the nearest first (the paper's plan), then the next-nearest
    /// in Mahalanobis order among components whose own mean placement is collision-free, then
    /// (only to fill the tries) the others; insertion into a sorted array of at most
    /// [`MAX_ATTEMPTS`]. Keeps the normalized query for the fallback tries.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn record_order(
        &self,
        d2: &[Block],
        nearest: usize,
        q: &[f64],
        q0: &mut [f64],
        order: &mut [usize; MAX_ATTEMPTS],
        order_d2: &mut [f64; MAX_ATTEMPTS],
    ) {
        let m = self.n_order;
        let d = d2.as_flattened();
        order[0] = nearest;
        order_d2[0] = d[nearest];
        if m < 2 {
            // No fallback tries: nothing else is read, and slot 0 must stay the nearest.
            return;
        }
        q0.copy_from_slice(q);
        let mut key = [f64::INFINITY; MAX_ATTEMPTS];
        let ranked = d[..self.k].iter().zip(&self.rank_scale);
        for (c, ((&v, &r), &penalty)) in ranked.zip(&self.fallback_penalty).enumerate() {
            let kv = v * r + penalty;
            if c == nearest || kv >= key[m - 1] {
                continue;
            }
            let mut i = m - 1;
            while i > 1 && key[i - 1] > kv {
                key[i] = key[i - 1];
                order_d2[i] = order_d2[i - 1];
                order[i] = order[i - 1];
                i -= 1;
            }
            key[i] = kv;
            order_d2[i] = v;
            order[i] = c;
        }
    }

    /// Squared Mahalanobis distance of the normalized query `q` to every component,
    /// `d_k² = |W_k q − W_k μ_k|²`, one block of components at a time; the residuals
    /// `W_k q − W_k μ_k` go to `resid`.
    #[inline(always)]
    pub(super) fn mahalanobis_sq<const FMA: bool>(&self, q: &[f64], d2: &mut [Block], resid: &mut [Block]) {
        let dq = self.dq;
        let blocks = self
            .whitening
            .chunks_exact(tri(dq))
            .zip(self.neg_white_mean.chunks_exact(dq));
        for ((out, res), (w, m)) in d2.iter_mut().zip(resid.chunks_exact_mut(dq)).zip(blocks) {
            let mut sum = [0.0f64; LANES];
            let mut rows = w.iter();
            for (i, shift) in m.iter().enumerate() {
                let mut acc = *shift;
                for (&qj, row) in q[..=i].iter().zip(&mut rows) {
                    for l in 0..LANES {
                        acc[l] = fastmath::fmadd::<FMA>(row[l], qj, acc[l]);
                    }
                }
                res[i] = acc;
                for l in 0..LANES {
                    sum[l] = fastmath::fmadd::<FMA>(acc[l], acc[l], sum[l]);
                }
            }
            *out = sum;
        }
    }

    /// GMR mean (eq. 12, 14) `Σ_k β_k (c_k + A_k q*)` and covariance (eq. 13, 15)
    /// `Σ_k β_k² Σ̂_θθ,k`, denormalized into `joints` and `joints_cov`.
    #[inline(always)]
    fn regress<const FMA: bool>(
        &self,
        q: &[f64],
        beta: &[Block],
        beta2: &[Block],
        joints: &mut [f64],
        joints_cov: &mut [f64],
    ) {
        let (dq, dout) = (self.dq, self.dout);
        for o in 0..dout {
            let mut lanes = [0.0f64; LANES];
            let blocks = self
                .regression
                .chunks_exact(dout * dq)
                .zip(self.offset.chunks_exact(dout))
                .zip(beta);
            for ((a, c), b) in blocks {
                let mut acc = c[o];
                for (&qj, row) in q.iter().zip(&a[o * dq..(o + 1) * dq]) {
                    for l in 0..LANES {
                        acc[l] = fastmath::fmadd::<FMA>(row[l], qj, acc[l]);
                    }
                }
                for l in 0..LANES {
                    lanes[l] = fastmath::fmadd::<FMA>(b[l], acc[l], lanes[l]);
                }
            }
            joints[o] = fastmath::sum(&lanes) * self.o_scale[o] + self.o_shift[o];
        }
        let to = tri(dout);
        let mut t = 0;
        for o in 0..dout {
            for p in 0..=o {
                let mut lanes = [0.0f64; LANES];
                for (s, b2) in self.cond_cov.chunks_exact(to).zip(beta2) {
                    let sv = &s[t];
                    for l in 0..LANES {
                        lanes[l] = fastmath::fmadd::<FMA>(b2[l], sv[l], lanes[l]);
                    }
                }
                let v = fastmath::sum(&lanes) * self.o_scale[o] * self.o_scale[p];
                joints_cov[o * dout + p] = v;
                joints_cov[p * dout + o] = v;
                t += 1;
            }
        }
    }
}

/// `e = exp(−½ d²)` lane by lane (membership terms, eq. 7).
#[inline(always)]
fn exp_neg_half<const FMA: bool>(e: &mut [Block], d2: &[Block]) {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
        return unsafe { avx2::exp_neg_half(e, d2) };
    }
    for (eb, db) in e.iter_mut().zip(d2) {
        for l in 0..LANES {
            eb[l] = fastmath::exp::<FMA>(-0.5 * db[l]);
        }
    }
}

/// `Σ` of all lanes.
#[inline(always)]
fn block_sum<const FMA: bool>(v: &[Block]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
        return unsafe { avx2::sum(v) };
    }
    fastmath::sum(v.as_flattened())
}

/// `β_k ← β_k w_k`, returning `Σ_k β_k`.
#[inline(always)]
fn weigh<const FMA: bool>(beta: &mut [Block], weight: &[Block]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
        return unsafe { avx2::weigh(beta, weight) };
    }
    for (b, w) in beta.iter_mut().zip(weight) {
        for l in 0..LANES {
            b[l] *= w[l];
        }
    }
    fastmath::sum(beta.as_flattened())
}

/// `β_k ← β_k · scale`, `β²_k ← β_k²`.
#[inline(always)]
fn normalize<const FMA: bool>(beta: &mut [Block], beta2: &mut [Block], scale: f64) {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
        return unsafe { avx2::normalize(beta, beta2, scale) };
    }
    for (b, b2) in beta.iter_mut().zip(beta2.iter_mut()) {
        for l in 0..LANES {
            b[l] *= scale;
            b2[l] = b[l] * b[l];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{random_plain_model, random_pose_model, SplitMix64};
    use crate::{GmmModel, OrientationEncoding, PlannerConfig};
    use proptest::prelude::*;

    fn planner(k: usize, enc: OrientationEncoding, seed: u64) -> Planner {
        Planner::new(random_pose_model(k, enc, 2, seed)).unwrap()
    }

    /// Squared Mahalanobis distance computed the slow way: solve Σ x = (q − μ) by Gaussian
    /// elimination and take (q − μ)ᵀ x.
    fn naive_mahalanobis(model: &GmmModel, c: usize, qn: &[f64]) -> f64 {
        let qd = model.query_dims();
        let d = model.n_dims();
        let n = qd.len();
        let cov = model.covariance(c);
        let mu = model.mean(c);
        let mut a: Vec<Vec<f64>> = (0..n)
            .map(|i| (0..n).map(|j| cov[qd[i] * d + qd[j]]).collect())
            .collect();
        let r: Vec<f64> = (0..n).map(|i| qn[i] - mu[qd[i]]).collect();
        let mut b = r.clone();
        for col in 0..n {
            let piv = (col..n)
                .max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))
                .unwrap();
            a.swap(col, piv);
            b.swap(col, piv);
            for row in col + 1..n {
                let f = a[row][col] / a[col][col];
                for j in col..n {
                    a[row][j] -= f * a[col][j];
                }
                b[row] -= f * b[col];
            }
        }
        let mut x = vec![0.0; n];
        for i in (0..n).rev() {
            let s: f64 = (i + 1..n).map(|j| a[i][j] * x[j]).sum();
            x[i] = (b[i] - s) / a[i][i];
        }
        r.iter().zip(&x).map(|(u, v)| u * v).sum()
    }

    #[test]
    fn mahalanobis_matches_direct_solve() {
        let p = planner(6, OrientationEncoding::AxisAngle, 5);
        let mut ws = Workspace::new(&p);
        let mut rng = SplitMix64::new(7);
        let mut out = vec![0.0; 6];
        for _ in 0..20 {
            let q: Vec<f64> = (0..7).map(|_| 0.3 * rng.normal()).collect();
            p.mahalanobis_all(&q, &mut ws, &mut out).unwrap();
            let norm = p.model().normalization();
            let qn: Vec<f64> = (0..7).map(|i| (q[i] - norm.mean[i]) / norm.scale[i]).collect();
            for c in 0..6 {
                let direct = naive_mahalanobis(p.model(), c, &qn).sqrt();
                assert!(
                    (out[c] - direct).abs() < 1e-9 * direct.max(1.0),
                    "{} vs {}",
                    out[c],
                    direct
                );
            }
        }
    }

    #[test]
    fn simd_and_baseline_kernels_agree() {
        for enc in OrientationEncoding::ALL {
            let fast = Planner::new(random_pose_model(21, enc, 3, 8)).unwrap();
            let mut slow = fast.clone();
            slow.simd = Simd::Baseline;
            let (mut w1, mut w2) = (Workspace::new(&fast), Workspace::new(&slow));
            let mut rng = SplitMix64::new(1);
            for _ in 0..200 {
                let q: Vec<f64> = (0..fast.n_query()).map(|_| rng.normal()).collect();
                let a = fast.plan_query(&q, &mut w1).unwrap();
                let b = slow.plan_query(&q, &mut w2).unwrap();
                assert_eq!(a.nearest_component, b.nearest_component);
                assert_eq!(a.projected, b.projected);
                assert!((a.membership - b.membership).abs() <= 1e-12 * a.membership.max(1e-300));
                for (x, y) in w1
                    .joints()
                    .iter()
                    .chain(w1.joints_cov())
                    .zip(w2.joints().iter().chain(w2.joints_cov()))
                {
                    assert!((x - y).abs() <= 1e-11 * x.abs().max(1.0), "{x} vs {y}");
                }
            }
        }
    }

    /// The segment pass (eq. 8's point from the membership pass's residuals and the pair table)
    /// equals a full pass at the projected point, for the projection and for fallback tries.
    #[test]
    fn segment_pass_equals_a_full_pass_at_the_projected_point() {
        for enc in OrientationEncoding::ALL {
            let k = 21;
            let p = Planner::new(random_pose_model(k, enc, 3, 4)).unwrap();
            let mut ws = Workspace::new(&p);
            let mut rng = SplitMix64::new(2);
            let mut projected = 0;
            let close = |seg: &[Block], full: &[Block]| {
                for (a, b) in seg.as_flattened()[..k].iter().zip(&full.as_flattened()[..k]) {
                    assert!((a - b).abs() <= 1e-12 * b.max(1.0), "{a} vs {b}");
                }
            };
            for i in 0..300 {
                let q: Vec<f64> = (0..p.n_query()).map(|_| 3.0 * rng.normal()).collect();
                let plan = p.plan_query(&q, &mut ws).unwrap();
                let (mut full, mut r) = (ws.d2.clone(), ws.resid.clone());
                if plan.projected {
                    projected += 1;
                    p.mahalanobis_sq::<false>(&ws.q.clone(), &mut full, &mut r);
                    close(&ws.d2, &full);
                }
                // A fallback try onto component c, from the query's own residuals.
                let mut q0 = vec![0.0; p.n_query()];
                p.normalize_query(&q, &mut q0);
                p.mahalanobis_sq::<false>(&q0, &mut full, &mut ws.resid);
                ws.q0.copy_from_slice(&q0);
                let c = i % k;
                p.plan_component(c, full.as_flattened()[c], &mut ws);
                p.mahalanobis_sq::<false>(&ws.q.clone(), &mut full, &mut r);
                close(&ws.d2, &full);
            }
            assert!(projected > 100, "{projected}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// A projected point lies on the σ-boundary of its component, on the segment from the
        /// query to the component's mean.
        #[test]
        fn projection_lands_on_sigma_boundary(seed in 0u64..1000, sigma in 0.3..3.0f64, scale in 0.5..20.0f64) {
            let model = random_plain_model(5, 4, 2, seed);
            let p = Planner::with_config(model, PlannerConfig { sigma, ..Default::default() }).unwrap();
            let mut ws = Workspace::new(&p);
            let mut rng = SplitMix64::new(seed ^ 0xABCD);
            let q: Vec<f64> = (0..4).map(|_| scale * rng.normal()).collect();
            let plan = p.plan_query(&q, &mut ws).unwrap();
            let q_star = ws.query_star().to_vec();
            let mut d = vec![0.0; 5];
            p.mahalanobis_all(&q_star, &mut ws, &mut d).unwrap();
            if plan.projected {
                prop_assert!(plan.mahalanobis > sigma);
                prop_assert!((d[plan.nearest_component] - sigma).abs() < 1e-9 * sigma.max(1.0));
                // On the segment: q* − μ = t (q − μ) with the same t in every coordinate, 0 < t < 1.
                let norm = p.model().normalization();
                let mu = p.model().mean(plan.nearest_component);
                let phys_mu: Vec<f64> = (0..4).map(|i| mu[i] * norm.scale[i] + norm.mean[i]).collect();
                let t = sigma / plan.mahalanobis;
                for i in 0..4 {
                    let expect = phys_mu[i] + t * (q[i] - phys_mu[i]);
                    prop_assert!((q_star[i] - expect).abs() < 1e-9 * (1.0 + q[i].abs()));
                }
            } else {
                prop_assert!(plan.mahalanobis <= sigma);
                prop_assert_eq!(&q_star, &q);
            }
            let min = d.iter().cloned().fold(f64::INFINITY, f64::min);
            prop_assert!(min <= sigma * (1.0 + 1e-9));
        }

        /// With trust radii a query inside some component's radius is kept; otherwise it lands
        /// on the radius of the component of least d_k / σ_k, on the segment to its mean.
        #[test]
        fn trust_radii_project_onto_each_components_radius(seed in 0u64..1000, scale in 0.5..20.0f64) {
            let mut rng = SplitMix64::new(seed ^ 0x7157);
            let radii: Vec<f64> = (0..5).map(|_| 0.1 + 2.9 * rng.uniform()).collect();
            let p = Planner::new(with_radii(random_plain_model(5, 4, 2, seed), &radii)).unwrap();
            prop_assert!(p.uses_trust_radii());
            prop_assert_eq!(p.radii(), &radii[..]);
            let mut ws = Workspace::new(&p);
            let q: Vec<f64> = (0..4).map(|_| scale * rng.normal()).collect();
            let mut d = vec![0.0; 5];
            p.mahalanobis_all(&q, &mut ws, &mut d).unwrap();
            let b = (0..5).min_by(|&i, &j| (d[i] / radii[i]).total_cmp(&(d[j] / radii[j]))).unwrap();
            let plan = p.plan_query(&q, &mut ws).unwrap();
            let q_star = ws.query_star().to_vec();
            prop_assert_eq!(plan.nearest_component, b);
            prop_assert!((plan.mahalanobis - d[b]).abs() < 1e-9 * d[b].max(1.0));
            prop_assert_eq!(plan.projected, d[b] > radii[b]);
            let mut d_star = vec![0.0; 5];
            p.mahalanobis_all(&q_star, &mut ws, &mut d_star).unwrap();
            if plan.projected {
                prop_assert!((d_star[b] - radii[b]).abs() < 1e-9 * radii[b].max(1.0));
            } else {
                prop_assert_eq!(&q_star, &q);
            }
        }
    }

    /// `model` with `metadata.component_sigma = radii`, through its JSON as a user's file.
    fn with_radii(model: GmmModel, radii: &[f64]) -> GmmModel {
        let mut v: serde_json::Value = serde_json::from_str(&model.to_json()).unwrap();
        v["metadata"]["component_sigma"] = serde_json::json!(radii);
        GmmModel::from_json(&v.to_string()).unwrap()
    }

    #[test]
    fn equal_trust_radii_plan_as_one_sigma_and_can_be_switched_off() {
        for (seed, enc) in [
            (3, OrientationEncoding::AxisAngle),
            (4, OrientationEncoding::Rot6),
        ] {
            let model = random_pose_model(7, enc, 2, seed);
            let one = Planner::with_config(
                model.clone(),
                PlannerConfig {
                    sigma: 0.4,
                    ..Default::default()
                },
            )
            .unwrap();
            let radii = with_radii(model, &[0.4; 7]);
            let trusted = Planner::new(radii.clone()).unwrap();
            let off = Planner::with_config(
                with_radii(radii, &[2.0, 0.1, 0.3, 1.0, 0.2, 0.5, 0.7]),
                PlannerConfig {
                    sigma: 0.4,
                    trust_radii: false,
                    ..Default::default()
                },
            )
            .unwrap();
            assert!(!off.uses_trust_radii() && off.radii() == [0.4; 7]);
            let (mut w1, mut w2, mut w3) = (
                Workspace::new(&one),
                Workspace::new(&trusted),
                Workspace::new(&off),
            );
            let mut rng = SplitMix64::new(seed);
            for _ in 0..200 {
                let q: Vec<f64> = (0..one.n_query()).map(|_| 3.0 * rng.normal()).collect();
                let a = one.plan_query(&q, &mut w1).unwrap();
                for (p, w) in [(&trusted, &mut w2), (&off, &mut w3)] {
                    assert_eq!(p.plan_query(&q, w).unwrap(), a);
                    assert_eq!(w.query_star(), w1.query_star());
                    assert_eq!(w.joints(), w1.joints());
                }
            }
        }
    }
}
