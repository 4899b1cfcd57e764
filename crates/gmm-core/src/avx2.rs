//! Hand-vectorized AVX2 + FMA versions of the query path's kernels. LLVM does not vectorize
//! their loop-carried accumulators, nor the exponential, on its own (measured with callgrind:
//! the portable kernels ran scalar FMAs), so a block of 8 components is held in two 256-bit
//! registers explicitly. The portable kernels in planner.rs and fastmath.rs remain the
//! reference; a test checks that both agree.

// Index loops with a constant trip count unroll fully (no iterator bookkeeping); see mahalanobis_sq.
#![allow(clippy::needless_range_loop)]

use std::arch::x86_64::{
    __m256d, _mm256_add_epi64, _mm256_add_pd, _mm256_andnot_pd, _mm256_castpd_si256, _mm256_castsi256_pd,
    _mm256_cmp_pd, _mm256_fmadd_pd, _mm256_fnmadd_pd, _mm256_loadu_pd, _mm256_max_pd, _mm256_min_pd,
    _mm256_mul_pd, _mm256_set1_epi64x, _mm256_set1_pd, _mm256_setzero_pd, _mm256_slli_epi64,
    _mm256_storeu_pd, _mm256_sub_epi64, _mm256_sub_pd, _CMP_LT_OQ,
};

/// Eight components' values of one entry, as stored by the planner.
pub(crate) type Block = [f64; 8];

#[inline(always)]
unsafe fn load(b: &Block) -> (__m256d, __m256d) {
    // SAFETY: a Block is 8 contiguous f64; unaligned loads need no alignment.
    unsafe { (_mm256_loadu_pd(b.as_ptr()), _mm256_loadu_pd(b.as_ptr().add(4))) }
}

#[inline(always)]
unsafe fn store(b: &mut Block, v: (__m256d, __m256d)) {
    // SAFETY: as in `load`.
    unsafe {
        _mm256_storeu_pd(b.as_mut_ptr(), v.0);
        _mm256_storeu_pd(b.as_mut_ptr().add(4), v.1);
    }
}

/// `d2[b] = Σ_i (m[b·dq + i] + Σ_{j≤i} w[b·tri + t(i,j)] q_j)²` for every block `b`: the squared
/// whitened distance `|W_k q − W_k μ_k|²` of eight components at once; the whitened residuals
/// `W_k q − W_k μ_k` go to `resid` (`dq` entries per block).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn mahalanobis_sq(
    whitening: &[Block],
    neg_white_mean: &[Block],
    q: &[f64],
    d2: &mut [Block],
    resid: &mut [Block],
) {
    // The common query sizes get fully unrolled loops: 3 + 3 (Euler), 3 + 4 (axis-angle), 3 + 6 (rot6).
    // SAFETY: forwarded under the same contract.
    unsafe {
        match q.len() {
            6 => mahalanobis_sq_n::<6>(whitening, neg_white_mean, q, d2, resid),
            7 => mahalanobis_sq_n::<7>(whitening, neg_white_mean, q, d2, resid),
            9 => mahalanobis_sq_n::<9>(whitening, neg_white_mean, q, d2, resid),
            _ => mahalanobis_sq_n::<0>(whitening, neg_white_mean, q, d2, resid),
        }
    }
}

/// `d2[b] = Σ_i (a · resid[b·dq + i] + (1 − a) · pair[b·dq + i])²` for every block `b`: the
/// squared whitened distance of the point `μ + a (q − μ)` on a segment, from the residuals of `q`
/// and the residuals `W_k (μ − μ_k)` of the segment's end.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn segment_sq(a: f64, resid: &[Block], pair: &[Block], dq: usize, d2: &mut [Block]) {
    // SAFETY: forwarded under the same contract.
    unsafe {
        match dq {
            6 => segment_sq_n::<6>(a, resid, pair, dq, d2),
            7 => segment_sq_n::<7>(a, resid, pair, dq, d2),
            9 => segment_sq_n::<9>(a, resid, pair, dq, d2),
            _ => segment_sq_n::<0>(a, resid, pair, dq, d2),
        }
    }
}

#[inline(always)]
unsafe fn segment_sq_n<const DQ: usize>(
    a: f64,
    resid: &[Block],
    pair: &[Block],
    dq: usize,
    d2: &mut [Block],
) {
    let dq = if DQ == 0 { dq } else { DQ };
    // SAFETY: the caller guarantees AVX2 + FMA.
    let (av, bv) = unsafe { (_mm256_set1_pd(a), _mm256_set1_pd(1.0 - a)) };
    let blocks = resid.chunks_exact(dq).zip(pair.chunks_exact(dq));
    for (out, (r, u)) in d2.iter_mut().zip(blocks) {
        // SAFETY: the caller guarantees AVX2 + FMA; loads and stores stay inside Blocks.
        unsafe {
            let (mut s0, mut s1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
            for i in 0..dq {
                let (r0, r1) = load(&r[i]);
                let (u0, u1) = load(&u[i]);
                let x0 = _mm256_fmadd_pd(av, r0, _mm256_mul_pd(bv, u0));
                let x1 = _mm256_fmadd_pd(av, r1, _mm256_mul_pd(bv, u1));
                s0 = _mm256_fmadd_pd(x0, x0, s0);
                s1 = _mm256_fmadd_pd(x1, x1, s1);
            }
            store(out, (s0, s1));
        }
    }
}

/// [`mahalanobis_sq`] for `DQ` query dimensions (`0`: any number, read from `q`).
#[inline(always)]
unsafe fn mahalanobis_sq_n<const DQ: usize>(
    whitening: &[Block],
    neg_white_mean: &[Block],
    q: &[f64],
    d2: &mut [Block],
    resid: &mut [Block],
) {
    let dq = if DQ == 0 { q.len() } else { DQ };
    let q = &q[..dq];
    let tq = dq * (dq + 1) / 2;
    let blocks = whitening.chunks_exact(tq).zip(neg_white_mean.chunks_exact(dq));
    for ((out, res), (w, m)) in d2.iter_mut().zip(resid.chunks_exact_mut(dq)).zip(blocks) {
        // SAFETY: the caller guarantees AVX2 + FMA; loads and stores stay inside Blocks.
        unsafe {
            let (mut s0, mut s1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
            let mut t = 0;
            for i in 0..dq {
                let (mut a0, mut a1) = load(&m[i]);
                for j in 0..=i {
                    let qv = _mm256_set1_pd(q[j]);
                    let (r0, r1) = load(&w[t]);
                    a0 = _mm256_fmadd_pd(r0, qv, a0);
                    a1 = _mm256_fmadd_pd(r1, qv, a1);
                    t += 1;
                }
                store(&mut res[i], (a0, a1));
                s0 = _mm256_fmadd_pd(a0, a0, s0);
                s1 = _mm256_fmadd_pd(a1, a1, s1);
            }
            store(out, (s0, s1));
        }
    }
}

/// Lane sums of the GMR mean and covariance before denormalization:
/// `mean[o] = Σ_k β_k (c_ok + Σ_j A_ojk q_j)` and `cov[t] = Σ_k β_k² S_tk` (see
/// `Planner::regress`).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn regress(
    regression: &[Block],
    offset: &[Block],
    cond_cov: &[Block],
    q: &[f64],
    beta: &[Block],
    beta2: &[Block],
    mean: &mut [f64],
    cov_tri: &mut [f64],
) {
    // SAFETY: forwarded under the same contract.
    unsafe {
        match q.len() {
            6 => regress_n::<6>(regression, offset, cond_cov, q, beta, beta2, mean, cov_tri),
            7 => regress_n::<7>(regression, offset, cond_cov, q, beta, beta2, mean, cov_tri),
            9 => regress_n::<9>(regression, offset, cond_cov, q, beta, beta2, mean, cov_tri),
            _ => regress_n::<0>(regression, offset, cond_cov, q, beta, beta2, mean, cov_tri),
        }
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn regress_n<const DQ: usize>(
    regression: &[Block],
    offset: &[Block],
    cond_cov: &[Block],
    q: &[f64],
    beta: &[Block],
    beta2: &[Block],
    mean: &mut [f64],
    cov_tri: &mut [f64],
) {
    let dq = if DQ == 0 { q.len() } else { DQ };
    let q = &q[..dq];
    let dout = mean.len();
    let to = cov_tri.len();
    // SAFETY: the caller guarantees AVX2 + FMA; loads and stores stay inside Blocks.
    unsafe {
        for (o, m) in mean.iter_mut().enumerate() {
            let (mut l0, mut l1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
            let blocks = regression
                .chunks_exact(dout * dq)
                .zip(offset.chunks_exact(dout))
                .zip(beta);
            for ((a, c), b) in blocks {
                let a = &a[o * dq..(o + 1) * dq];
                let (mut a0, mut a1) = load(&c[o]);
                for j in 0..dq {
                    let qv = _mm256_set1_pd(q[j]);
                    let (r0, r1) = load(&a[j]);
                    a0 = _mm256_fmadd_pd(r0, qv, a0);
                    a1 = _mm256_fmadd_pd(r1, qv, a1);
                }
                let (b0, b1) = load(b);
                l0 = _mm256_fmadd_pd(b0, a0, l0);
                l1 = _mm256_fmadd_pd(b1, a1, l1);
            }
            *m = horizontal_sum(_mm256_add_pd(l0, l1));
        }
        for (t, v) in cov_tri.iter_mut().enumerate() {
            let (mut l0, mut l1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
            for (s, b2) in cond_cov.chunks_exact(to).zip(beta2) {
                let (s0, s1) = load(&s[t]);
                let (b0, b1) = load(b2);
                l0 = _mm256_fmadd_pd(b0, s0, l0);
                l1 = _mm256_fmadd_pd(b1, s1, l1);
            }
            *v = horizontal_sum(_mm256_add_pd(l0, l1));
        }
    }
}

#[inline(always)]
unsafe fn horizontal_sum(v: __m256d) -> f64 {
    let mut lanes = [0.0f64; 4];
    // SAFETY: four f64 into a four-element array.
    unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), v) };
    (lanes[0] + lanes[2]) + (lanes[1] + lanes[3])
}

/// Four lanes of [`fastmath::exp`](crate::fastmath::exp): the same reduction, polynomial and
/// exponent-bit construction, so both give the same values to rounding.
#[inline(always)]
unsafe fn exp4(x: __m256d) -> __m256d {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    const COEFFS: [f64; 12] = [
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ];
    // SAFETY: register-only intrinsics; the caller guarantees AVX2 + FMA.
    unsafe {
        let xc = _mm256_max_pd(_mm256_min_pd(x, _mm256_set1_pd(709.0)), _mm256_set1_pd(-708.0));
        let shifter = _mm256_set1_pd(SHIFTER);
        let t = _mm256_fmadd_pd(xc, _mm256_set1_pd(LOG2E), shifter);
        let n = _mm256_sub_pd(t, shifter);
        let r = _mm256_fnmadd_pd(
            n,
            _mm256_set1_pd(LN2_LO),
            _mm256_fnmadd_pd(n, _mm256_set1_pd(LN2_HI), xc),
        );
        let mut p = _mm256_set1_pd(1.0 / 479_001_600.0);
        for c in COEFFS {
            p = _mm256_fmadd_pd(p, r, _mm256_set1_pd(c));
        }
        let n_int = _mm256_sub_epi64(_mm256_castpd_si256(t), _mm256_castpd_si256(shifter));
        let bits = _mm256_slli_epi64::<52>(_mm256_add_epi64(n_int, _mm256_set1_epi64x(1023)));
        let v = _mm256_mul_pd(p, _mm256_castsi256_pd(bits));
        let underflow = _mm256_cmp_pd::<_CMP_LT_OQ>(x, _mm256_set1_pd(-708.0));
        _mm256_andnot_pd(underflow, v)
    }
}

/// `e = exp(−½ d²)` for every lane (membership terms, eq. 7).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn exp_neg_half(e: &mut [Block], d2: &[Block]) {
    // SAFETY: the caller guarantees AVX2 + FMA; loads and stores stay inside Blocks.
    unsafe {
        let half = _mm256_set1_pd(-0.5);
        for (eb, db) in e.iter_mut().zip(d2) {
            let (d0, d1) = load(db);
            store(eb, (exp4(_mm256_mul_pd(d0, half)), exp4(_mm256_mul_pd(d1, half))));
        }
    }
}

/// `β_k ← β_k w_k`; returns `Σ_k β_k`.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn weigh(beta: &mut [Block], weight: &[Block]) -> f64 {
    // SAFETY: the caller guarantees AVX2 + FMA; loads and stores stay inside Blocks.
    unsafe {
        let (mut s0, mut s1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        for (b, w) in beta.iter_mut().zip(weight) {
            let (b0, b1) = load(b);
            let (w0, w1) = load(w);
            let (p0, p1) = (_mm256_mul_pd(b0, w0), _mm256_mul_pd(b1, w1));
            s0 = _mm256_add_pd(s0, p0);
            s1 = _mm256_add_pd(s1, p1);
            store(b, (p0, p1));
        }
        horizontal_sum(_mm256_add_pd(s0, s1))
    }
}

/// `β_k ← β_k · scale`, `β²_k ← β_k²`.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn normalize(beta: &mut [Block], beta2: &mut [Block], scale: f64) {
    // SAFETY: the caller guarantees AVX2 + FMA; loads and stores stay inside Blocks.
    unsafe {
        let s = _mm256_set1_pd(scale);
        for (b, b2) in beta.iter_mut().zip(beta2.iter_mut()) {
            let (b0, b1) = load(b);
            let (n0, n1) = (_mm256_mul_pd(b0, s), _mm256_mul_pd(b1, s));
            store(b, (n0, n1));
            store(b2, (_mm256_mul_pd(n0, n0), _mm256_mul_pd(n1, n1)));
        }
    }
}

/// `Σ` of every lane of every block.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn sum(v: &[Block]) -> f64 {
    // SAFETY: the caller guarantees AVX2 + FMA; loads stay inside Blocks.
    unsafe {
        let (mut s0, mut s1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        for b in v {
            let (b0, b1) = load(b);
            s0 = _mm256_add_pd(s0, b0);
            s1 = _mm256_add_pd(s1, b1);
        }
        horizontal_sum(_mm256_add_pd(s0, s1))
    }
}
