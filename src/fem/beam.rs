//! The planar Euler-Bernoulli beam element (paper, eq. 1–5).
//!
//! Two nodes, three displacements each. In the element frame ξη the nodal
//! vector is δ = [p₁, v₁, θ₁, p₂, v₂, θ₂] (eq. 2); in the global frame
//! s = [u₁, w₁, θ₁, u₂, w₂, θ₂] (eq. 1), with δ = T(α) s (eq. 3, 4).
//! The shape functions (eq. 5, ξ ∈ [0, 1]) are linear in the axial and cubic
//! Hermite in the transverse direction:
//!
//! ```text
//! p(ξ) = (1−ξ) p₁ + ξ p₂
//! v(ξ) = (1−3ξ²+2ξ³) v₁ + L(ξ−2ξ²+ξ³) θ₁ + (3ξ²−2ξ³) v₂ + L(ξ³−ξ²) θ₂
//! ```
//!
//! Strain energy ½∫(EA p′² + EI v″²) and kinetic energy ½∫ρA(ṗ² + v̇²) give
//! the stiffness and the consistent mass matrices
//!
//! ```text
//! K_axial = EA/L [1 −1; −1 1]
//! K_bend  = EI/L³ [12 6L −12 6L; 6L 4L² −6L 2L²; −12 −6L 12 −6L; 6L 2L² −6L 4L²]
//! M_axial = ρAL/6 [2 1; 1 2]
//! M_bend  = ρAL/420 [156 22L 54 −13L; 22L 4L² 13L −3L²;
//!                    54 13L 156 −22L; −13L −3L² −22L 4L²]
//! ```
//!
//! and the global matrices are Tᵀ K T and Tᵀ M T. Rotary inertia of the
//! section is not included (Euler-Bernoulli).

/// A 6×6 element matrix, row-major.
pub type Mat6 = [[f64; 6]; 6];

/// A 6-vector of element nodal quantities.
pub type Vec6 = [f64; 6];

/// Section and material of a uniform beam (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamProps {
    /// Cross-section area A, m².
    pub area: f64,
    /// Second moment of area I, m⁴.
    pub second_moment: f64,
    /// Young's modulus E, Pa.
    pub youngs_modulus: f64,
    /// Density ρ, kg/m³.
    pub density: f64,
}

impl BeamProps {
    /// Mass per unit length ρA, kg/m.
    pub fn line_mass(&self) -> f64 {
        self.density * self.area
    }
}

/// The 5-point Gauss-Legendre rule on [0, 1] as (ξ, weight): exact to
/// degree 9, so exact for every product of eq. 5's shape functions and
/// their derivatives.
pub const GAUSS_5: [(f64, f64); 5] = [
    (0.046_910_077_030_668, 0.118_463_442_528_095),
    (0.230_765_344_947_158, 0.239_314_335_249_683),
    (0.5, 0.284_444_444_444_444),
    (0.769_234_655_052_842, 0.239_314_335_249_683),
    (0.953_089_922_969_332, 0.118_463_442_528_095),
];

/// The shape functions of eq. 5 at ξ for an element of length h: axial
/// row N_a and transverse row N_t, over (p₁, v₁, θ₁, p₂, v₂, θ₂).
pub fn shape(xi: f64, h: f64) -> (Vec6, Vec6) {
    let (x2, x3) = (xi * xi, xi * xi * xi);
    (
        [1.0 - xi, 0.0, 0.0, xi, 0.0, 0.0],
        [
            0.0,
            1.0 - 3.0 * x2 + 2.0 * x3,
            h * (xi - 2.0 * x2 + x3),
            0.0,
            3.0 * x2 - 2.0 * x3,
            h * (x3 - x2),
        ],
    )
}

/// The transverse shape functions' first derivatives dN_t/ds at ξ for an
/// element of length h (the slope v′ = N_t′ · δ), over the same six DOFs.
pub fn slope_row(xi: f64, h: f64) -> Vec6 {
    let x2 = xi * xi;
    [
        0.0,
        6.0 * (x2 - xi) / h,
        1.0 - 4.0 * xi + 3.0 * x2,
        0.0,
        6.0 * (xi - x2) / h,
        3.0 * x2 - 2.0 * xi,
    ]
}

/// The transverse shape functions' second derivatives d²N_t/ds² at ξ for
/// an element of length h (the curvature v″ = N_t″ · δ), over the same
/// six DOFs.
pub fn curvature_row(xi: f64, h: f64) -> Vec6 {
    let h2 = h * h;
    [
        0.0,
        (12.0 * xi - 6.0) / h2,
        (6.0 * xi - 4.0) / h,
        0.0,
        (6.0 - 12.0 * xi) / h2,
        (6.0 * xi - 2.0) / h,
    ]
}

/// Local (element-frame) stiffness matrix of an element of length `len`.
pub fn local_stiffness(p: &BeamProps, len: f64) -> Mat6 {
    let ea = p.youngs_modulus * p.area / len;
    let ei = p.youngs_modulus * p.second_moment / len.powi(3);
    let l = len;
    let mut k = [[0.0; 6]; 6];
    k[0][0] = ea;
    k[0][3] = -ea;
    k[3][0] = -ea;
    k[3][3] = ea;
    let b = [
        [12.0, 6.0 * l, -12.0, 6.0 * l],
        [6.0 * l, 4.0 * l * l, -6.0 * l, 2.0 * l * l],
        [-12.0, -6.0 * l, 12.0, -6.0 * l],
        [6.0 * l, 2.0 * l * l, -6.0 * l, 4.0 * l * l],
    ];
    scatter_bending(&mut k, &b, ei);
    k
}

/// Local (element-frame) consistent mass matrix of an element of length `len`.
pub fn local_mass(p: &BeamProps, len: f64) -> Mat6 {
    let m = p.line_mass() * len;
    let l = len;
    let mut mm = [[0.0; 6]; 6];
    mm[0][0] = m / 3.0;
    mm[0][3] = m / 6.0;
    mm[3][0] = m / 6.0;
    mm[3][3] = m / 3.0;
    let b = [
        [156.0, 22.0 * l, 54.0, -13.0 * l],
        [22.0 * l, 4.0 * l * l, 13.0 * l, -3.0 * l * l],
        [54.0, 13.0 * l, 156.0, -22.0 * l],
        [-13.0 * l, -3.0 * l * l, -22.0 * l, 4.0 * l * l],
    ];
    scatter_bending(&mut mm, &b, m / 420.0);
    mm
}

/// Element-frame indices of the bending DOFs v₁, θ₁, v₂, θ₂.
const BEND: [usize; 4] = [1, 2, 4, 5];

fn scatter_bending(target: &mut Mat6, b: &[[f64; 4]; 4], factor: f64) {
    for (i, row) in b.iter().enumerate() {
        for (j, &v) in row.iter().enumerate() {
            target[BEND[i]][BEND[j]] = factor * v;
        }
    }
}

/// Tᵀ A T for the transformation of eq. 4 with `c = cos α`, `s = sin α`,
/// for an element-frame matrix in which axial and bending DOFs do not
/// couple (A[p][v] = A[p][θ] = 0, true of [`local_stiffness`] and
/// [`local_mass`]).
///
/// Per pair of nodes (I, J), with the node block of A
/// [a_pp 0 0; 0 a_vv a_vθ; 0 a_θv a_θθ] and Q = [c s 0; −s c 0; 0 0 1]:
///
/// ```text
/// Qᵀ B Q = [c²a_pp + s²a_vv   cs(a_pp − a_vv)   −s a_vθ;
///           cs(a_pp − a_vv)   s²a_pp + c²a_vv    c a_vθ;
///           −s a_θv            c a_θv             a_θθ ]
/// ```
///
/// about 40 multiplications instead of the ~430 of the dense product.
pub fn rotate_to_global(a: &Mat6, c: f64, s: f64) -> Mat6 {
    debug_assert!([0, 3].iter().all(|&i| [1, 2, 4, 5]
        .iter()
        .all(|&j| a[i][j] == 0.0 && a[j][i] == 0.0)));
    let (cc, ss, cs) = (c * c, s * s, c * s);
    let mut g = [[0.0; 6]; 6];
    for i in [0, 3] {
        for j in [0, 3] {
            let (pp, vv) = (a[i][j], a[i + 1][j + 1]);
            let (vt, tv, tt) = (a[i + 1][j + 2], a[i + 2][j + 1], a[i + 2][j + 2]);
            g[i][j] = cc * pp + ss * vv;
            g[i][j + 1] = cs * (pp - vv);
            g[i + 1][j] = cs * (pp - vv);
            g[i + 1][j + 1] = ss * pp + cc * vv;
            g[i][j + 2] = -s * vt;
            g[i + 1][j + 2] = c * vt;
            g[i + 2][j] = -s * tv;
            g[i + 2][j + 1] = c * tv;
            g[i + 2][j + 2] = tt;
        }
    }
    g
}

/// T x: a global nodal vector to the element frame.
pub fn vec_to_local(x: &Vec6, c: f64, s: f64) -> Vec6 {
    let mut y = *x;
    for n in [0, 3] {
        y[n] = c * x[n] + s * x[n + 1];
        y[n + 1] = -s * x[n] + c * x[n + 1];
    }
    y
}

/// Tᵀ y: an element-frame nodal vector to the global frame.
pub fn vec_to_global(y: &Vec6, c: f64, s: f64) -> Vec6 {
    let mut x = *y;
    for n in [0, 3] {
        x[n] = c * y[n] - s * y[n + 1];
        x[n + 1] = s * y[n] + c * y[n + 1];
    }
    x
}

/// The effective matrix c_M M + c_K K of an element (Newmark's
/// (1 + γΔtα) M + (γΔtβ + β_NΔt²) K for Rayleigh damping).
pub fn effective(m: &Mat6, k: &Mat6, cm: f64, ck: f64) -> Mat6 {
    let mut s = [[0.0; 6]; 6];
    for ((sr, mr), kr) in s.iter_mut().zip(m).zip(k) {
        for ((sv, mv), kv) in sr.iter_mut().zip(mr).zip(kr) {
            *sv = cm * mv + ck * kv;
        }
    }
    s
}

/// A x for an element-frame matrix whose axial and bending DOFs do not
/// couple (as [`local_stiffness`] and [`local_mass`]): 20 multiplications.
pub fn mul_decoupled(a: &Mat6, x: &Vec6) -> Vec6 {
    let mut y = [0.0; 6];
    y[0] = a[0][0] * x[0] + a[0][3] * x[3];
    y[3] = a[3][0] * x[0] + a[3][3] * x[3];
    for i in BEND {
        y[i] = a[i][1] * x[1] + a[i][2] * x[2] + a[i][4] * x[4] + a[i][5] * x[5];
    }
    y
}

/// A x for a 6×6 matrix.
pub fn mat6_mul_vec(a: &Mat6, x: &Vec6) -> Vec6 {
    let mut y = [0.0; 6];
    for (yi, row) in y.iter_mut().zip(a) {
        *yi = row.iter().zip(x).map(|(aij, xj)| aij * xj).sum();
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix6, SymmetricEigen};

    fn rod() -> BeamProps {
        // Paper Table 1, connecting rod at maximal stiffness.
        BeamProps {
            area: 1.225e-4,
            second_moment: 2.726e-9,
            youngs_modulus: 0.71e11,
            density: 2710.0,
        }
    }

    fn to_na(a: &Mat6) -> Matrix6<f64> {
        Matrix6::from_fn(|i, j| a[i][j])
    }

    fn rigid_modes(alpha: f64, len: f64) -> [Vec6; 3] {
        let (c, s) = (alpha.cos(), alpha.sin());
        // x translation, y translation, rotation about node 1.
        [
            [1.0, 0.0, 0.0, 1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0, -len * s, len * c, 1.0],
        ]
    }

    /// ∫ EI N_t″ᵀ N_t″ ds with the curvature rows (3-point Gauss, exact for
    /// the quadratic integrand) is the bending part of eq. 5's K, and the
    /// rows are the second difference of the shape functions.
    #[test]
    fn curvature_rows_give_the_bending_stiffness() {
        let (p, h) = (rod(), 0.2);
        let k = local_stiffness(&p, h);
        let ei = p.youngs_modulus * p.second_moment;
        let r = (0.6f64).sqrt();
        let gauss = [
            (0.5 * (1.0 - r), 5.0 / 18.0),
            (0.5, 8.0 / 18.0),
            (0.5 * (1.0 + r), 5.0 / 18.0),
        ];
        for i in [1, 2, 4, 5] {
            for j in [1, 2, 4, 5] {
                let kij: f64 = gauss
                    .iter()
                    .map(|&(xi, w)| {
                        let c = curvature_row(xi, h);
                        w * h * ei * c[i] * c[j]
                    })
                    .sum();
                assert!((kij - k[i][j]).abs() <= 1e-12 * k[1][1], "{i} {j}");
            }
        }
        // Central second difference in s, step d·h: error O(d²).
        let (xi, d) = (0.37, 1e-4);
        let c = curvature_row(xi, h);
        for (m, cm) in c.iter().enumerate() {
            let n = |x: f64| shape(x, h).1[m];
            let fd = (n(xi + d) - 2.0 * n(xi) + n(xi - d)) / (d * h).powi(2);
            assert!((fd - cm).abs() <= 1e-5 * (1.0 + cm.abs()), "{m}");
        }
    }

    /// The slope rows are the shape functions' first difference, and
    /// the curvature rows' integral: N_t′(1) − N_t′(0) = ∫ N_t″ ds
    /// (3-point Gauss, exact for the linear N_t″).
    #[test]
    fn slope_rows_are_the_shape_functions_derivative() {
        let (h, d) = (0.2, 1e-6);
        for xi in [0.0, 0.37, 1.0] {
            let s = slope_row(xi, h);
            for (m, sm) in s.iter().enumerate() {
                let n = |x: f64| shape(x, h).1[m];
                let fd = (n(xi + d) - n(xi - d)) / (2.0 * d * h);
                assert!((fd - sm).abs() <= 1e-8 * (1.0 + sm.abs()), "{xi} {m}");
            }
        }
        let (a, b) = (slope_row(0.0, h), slope_row(1.0, h));
        let r = (0.6f64).sqrt();
        for m in 0..6 {
            let integral: f64 = [(0.5 * (1.0 - r), 5.0), (0.5, 8.0), (0.5 * (1.0 + r), 5.0)]
                .iter()
                .map(|&(xi, w)| w / 18.0 * h * curvature_row(xi, h)[m])
                .sum();
            assert!((b[m] - a[m] - integral).abs() <= 1e-12, "{m}");
        }
    }

    #[test]
    fn matrices_are_symmetric() {
        for alpha in [0.0, 0.4, 2.0, -1.3] {
            let (c, s) = (f64::cos(alpha), f64::sin(alpha));
            for a in [local_stiffness(&rod(), 0.2), local_mass(&rod(), 0.2)] {
                let g = rotate_to_global(&a, c, s);
                for i in 0..6 {
                    for j in 0..6 {
                        let scale = g[i][i].abs().max(g[j][j].abs());
                        assert!((g[i][j] - g[j][i]).abs() <= 1e-14 * scale);
                    }
                }
            }
        }
    }

    /// Stiffness is PSD with exactly three zero eigenvalues, and the rigid
    /// motions (two translations, one rotation) are its null space.
    #[test]
    fn stiffness_has_exactly_three_rigid_body_modes() {
        let len = 0.2;
        for alpha in [0.0f64, 0.7, -2.5] {
            let k = rotate_to_global(&local_stiffness(&rod(), len), alpha.cos(), alpha.sin());
            let eig = SymmetricEigen::new(to_na(&k));
            let max = eig.eigenvalues.max();
            let mut zero = 0;
            for &l in eig.eigenvalues.iter() {
                // Round-off of a matrix with entries up to EA/L ~ 4e7:
                // zero eigenvalues come out at ~1e-16 · max.
                assert!(l > -1e-12 * max, "negative eigenvalue {l}");
                if l.abs() < 1e-12 * max {
                    zero += 1;
                }
            }
            assert_eq!(zero, 3);
            for mode in rigid_modes(alpha, len) {
                let f = mat6_mul_vec(&k, &mode);
                let norm: f64 = f.iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!(norm < 1e-12 * max, "rigid mode loads the element: {f:?}");
            }
        }
    }

    /// Translating the element rigidly with unit velocity gives kinetic
    /// energy ½ρAL, and rotating it about node 1 gives ½ ρAL³/3: the
    /// consistent mass reproduces the rigid element's mass and inertia.
    #[test]
    fn mass_sums_to_rho_a_l_and_inertia_to_rho_a_l3_over_3() {
        let len = 0.2;
        let m = rod().line_mass() * len;
        for alpha in [0.0f64, 1.1, -0.3] {
            let mg = rotate_to_global(&local_mass(&rod(), len), alpha.cos(), alpha.sin());
            let [tx, ty, rot] = rigid_modes(alpha, len);
            let quad = |v: &Vec6| -> f64 {
                let mv = mat6_mul_vec(&mg, v);
                v.iter().zip(&mv).map(|(a, b)| a * b).sum()
            };
            assert!((quad(&tx) - m).abs() < 1e-14 * m);
            assert!((quad(&ty) - m).abs() < 1e-14 * m);
            let j = m * len * len / 3.0;
            assert!((quad(&rot) - j).abs() < 1e-13 * j);
        }
    }

    /// Rotating an element does not change its physics: the eigenvalues of
    /// the global matrices are those of the local ones.
    #[test]
    fn matrices_are_invariant_under_rotation() {
        let len = 0.13;
        for a in [local_stiffness(&rod(), len), local_mass(&rod(), len)] {
            let mut base: Vec<f64> = SymmetricEigen::new(to_na(&a))
                .eigenvalues
                .iter()
                .copied()
                .collect();
            base.sort_by(f64::total_cmp);
            let top = base[5];
            for alpha in [0.3, 1.9, -2.2, 3.1] {
                let g = rotate_to_global(&a, f64::cos(alpha), f64::sin(alpha));
                let mut ev: Vec<f64> = SymmetricEigen::new(to_na(&g))
                    .eigenvalues
                    .iter()
                    .copied()
                    .collect();
                ev.sort_by(f64::total_cmp);
                for (x, y) in ev.iter().zip(&base) {
                    assert!((x - y).abs() < 1e-12 * top);
                }
            }
        }
    }

    /// The matrices are the energy integrals of the shape functions of eq. 5:
    /// checked by Gauss quadrature of N″ᵀ EI N″ and Nᵀ ρA N, an independent
    /// construction (5-point Gauss integrates these degree ≤ 6 polynomials exactly).
    #[test]
    fn matrices_equal_shape_function_integrals() {
        let p = rod();
        let l = 0.2;
        let mut k = [[0.0; 6]; 6];
        let mut m = [[0.0; 6]; 6];
        for (xi, w) in GAUSS_5 {
            let wl = w * l;
            // Row 1 (axial) and row 2 (transverse) of N, eq. 5.
            let na = [1.0 - xi, 0.0, 0.0, xi, 0.0, 0.0];
            let nt = [
                0.0,
                1.0 - 3.0 * xi * xi + 2.0 * xi.powi(3),
                l * (xi - 2.0 * xi * xi + xi.powi(3)),
                0.0,
                3.0 * xi * xi - 2.0 * xi.powi(3),
                l * (xi.powi(3) - xi * xi),
            ];
            // d/dx = (1/L) d/dξ
            let da = [-1.0 / l, 0.0, 0.0, 1.0 / l, 0.0, 0.0];
            let d2t = [
                0.0,
                (-6.0 + 12.0 * xi) / (l * l),
                (-4.0 + 6.0 * xi) / l,
                0.0,
                (6.0 - 12.0 * xi) / (l * l),
                (6.0 * xi - 2.0) / l,
            ];
            for i in 0..6 {
                for j in 0..6 {
                    k[i][j] += wl
                        * (p.youngs_modulus * p.area * da[i] * da[j]
                            + p.youngs_modulus * p.second_moment * d2t[i] * d2t[j]);
                    m[i][j] += wl * p.line_mass() * (na[i] * na[j] + nt[i] * nt[j]);
                }
            }
        }
        let (kc, mc) = (local_stiffness(&p, l), local_mass(&p, l));
        for i in 0..6 {
            for j in 0..6 {
                assert!((k[i][j] - kc[i][j]).abs() <= 1e-9 * kc[0][0]);
                assert!((m[i][j] - mc[i][j]).abs() <= 1e-12 * mc[0][0]);
            }
        }
    }

    /// The block formula against the dense product Tᵀ A T with T of eq. 4.
    #[test]
    fn rotation_equals_the_dense_product() {
        for alpha in [0.0f64, 0.6, 2.9, -1.7] {
            let (c, s) = (alpha.cos(), alpha.sin());
            let mut t = Matrix6::zeros();
            for n in [0, 3] {
                t[(n, n)] = c;
                t[(n, n + 1)] = s;
                t[(n + 1, n)] = -s;
                t[(n + 1, n + 1)] = c;
                t[(n + 2, n + 2)] = 1.0;
            }
            for a in [local_stiffness(&rod(), 0.2), local_mass(&rod(), 0.2)] {
                let dense = t.transpose() * to_na(&a) * t;
                let g = rotate_to_global(&a, c, s);
                for i in 0..6 {
                    for j in 0..6 {
                        assert!((g[i][j] - dense[(i, j)]).abs() <= 1e-15 * dense.amax());
                    }
                }
            }
        }
    }

    #[test]
    fn decoupled_product_equals_the_full_one() {
        let x = [0.3, -1.0, 2.0, 0.7, 0.1, -0.4];
        for a in [local_stiffness(&rod(), 0.2), local_mass(&rod(), 0.2)] {
            let (full, fast) = (mat6_mul_vec(&a, &x), mul_decoupled(&a, &x));
            for (p, q) in full.iter().zip(&fast) {
                assert!((p - q).abs() <= 1e-15 * p.abs().max(1.0));
            }
        }
    }

    #[test]
    fn vector_transforms_are_inverse() {
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let x = [1.0, 2.0, 3.0, -4.0, 5.0, 0.5];
        let back = vec_to_global(&vec_to_local(&x, c, s), c, s);
        for (a, b) in x.iter().zip(&back) {
            assert!((a - b).abs() < 1e-15);
        }
    }
}
