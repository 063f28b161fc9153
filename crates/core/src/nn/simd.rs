//! The one place unsafe code is allowed: the GEMM calls of the kernel's
//! layers (the `gemm` crate natively, matrixmultiply on wasm32) and the
//! AVX2 build of the branch-free `tanh`. Every block carries its SAFETY
//! comment; the kernel (`nn::kernel`) calls these safe wrappers.

/// `C = α·A·B + β·C` on strided row/column layouts, with the extents checked
/// so the unsafe call cannot read out of bounds. Natively the `gemm` crate
/// (1.6–2× faster than matrixmultiply on these tall 20-wide products); on
/// wasm32 matrixmultiply (7.4–8.6 against 10.0 ms per pendulum step at
/// N = 1024 in Chromium, measured).
#[expect(
    clippy::too_many_arguments,
    reason = "the BLAS shape: sizes, scalars and strided operands"
)]
pub(crate) fn gemm(
    m: usize,
    k: usize,
    n: usize,
    alpha: f64,
    a: &[f64],
    (rsa, csa): (usize, usize),
    b: &[f64],
    (rsb, csb): (usize, usize),
    beta: f64,
    c: &mut [f64],
    (rsc, csc): (usize, usize),
) {
    if m == 0 || n == 0 {
        return;
    }
    let extent = |rows: usize, cols: usize, rs: usize, cs: usize| {
        if rows == 0 || cols == 0 {
            0
        } else {
            (rows - 1) * rs + (cols - 1) * cs + 1
        }
    };
    assert!(extent(m, k, rsa, csa) <= a.len(), "GEMM: A is too short");
    assert!(extent(k, n, rsb, csb) <= b.len(), "GEMM: B is too short");
    assert!(extent(m, n, rsc, csc) <= c.len(), "GEMM: C is too short");
    // SAFETY: every index the kernel touches lies inside the extents checked
    // above; `c` does not alias `a` or `b` (distinct borrows).
    #[cfg(not(target_arch = "wasm32"))]
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            csc as isize,
            rsc as isize,
            beta != 0.0,
            a.as_ptr(),
            csa as isize,
            rsa as isize,
            b.as_ptr(),
            csb as isize,
            rsb as isize,
            beta,
            alpha,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
    // On wasm32 gemm has no SIMD kernel; matrixmultiply's portable kernel
    // vectorises with simd128 (measured faster there).
    // SAFETY: as above.
    #[cfg(target_arch = "wasm32")]
    unsafe {
        matrixmultiply::dgemm(
            m,
            k,
            n,
            alpha,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            rsc as isize,
            csc as isize,
        );
    }
}

/// `tanh` of every element of `z` into `t`.
///
/// glibc's scalar `tanh` (through `expm1`) was 40 % of a training step
/// (perf). This one is branch-free, so the compiler vectorises the loop, and
/// is the same arithmetic on every target (no libm difference between the
/// native and the wasm build). Accurate to a few ulp (tested against `std`).
pub(crate) fn tanh_into(z: &[f64], t: &mut [f64]) {
    // The default x86-64 target has only SSE2; the same loop compiled for
    // AVX2 runs on 4 lanes. No FMA contraction either way (Rust never
    // fuses), so both paths give bit-identical results.
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is present (checked just above).
        unsafe { tanh_into_avx2(z, t) };
        return;
    }
    tanh_into_portable(z, t);
}

fn tanh_into_portable(z: &[f64], t: &mut [f64]) {
    for (t, &z) in t.iter_mut().zip(z) {
        *t = tanh_branch_free(z);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn tanh_into_avx2(z: &[f64], t: &mut [f64]) {
    for (t, &z) in t.iter_mut().zip(z) {
        *t = tanh_branch_free(z);
    }
}

/// `tanh z = sign(z)·e/(e + 2)` with `e = expm1(2|z|)`; `expm1` by
/// Cody–Waite range reduction `2|z| = n ln2 + r`, `|r| ≤ ln2/2`, and a
/// degree-13 Taylor polynomial (truncation below 1e-17 relative).
#[inline(always)]
pub(crate) fn tanh_branch_free(z: f64) -> f64 {
    // tanh(20) rounds to 1; the comparison keeps NaN a NaN.
    let a = z.abs();
    let a = if a > 20.0 { 20.0 } else { a };
    let x = 2.0 * a;
    // Round-to-nearest n by the 1.5·2⁵² trick; its low bits are n itself.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    // fdlibm's split of ln 2: n·LN2_HI is exact for the n used here.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    let shifted = x * std::f64::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    // expm1(r) = r + r²(1/2! + r(1/3! + … r/13!)).
    const C: [f64; 12] = [
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5_040.0,
        1.0 / 40_320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
        1.0 / 6_227_020_800.0,
    ];
    let mut poly = C[11];
    for c in C[..11].iter().rev() {
        poly = poly * r + c;
    }
    let expm1_r = r + r * r * poly;
    // 2ⁿ from the integer n (0 ≤ n ≤ 58) in the low bits of `shifted`.
    let n_int = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    let scale = f64::from_bits((n_int << 52).wrapping_add(1.0f64.to_bits()));
    let expm1_x = scale * expm1_r + (scale - 1.0);
    (expm1_x / (expm1_x + 2.0)).copysign(z)
}
