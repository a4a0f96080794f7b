//! The beam element against closed-form Euler-Bernoulli beam theory.
//!
//! Cubic Hermite elements are nodally exact for Euler-Bernoulli beams under
//! nodal and (consistently lumped) uniform loads, so the static cases must
//! agree to round-off; natural frequencies converge from above at O(h⁴).

use flexcrank::fem::band::SymBand;
use flexcrank::fem::beam::{local_mass, local_stiffness, rotate_to_global, BeamProps};
use flexcrank::solver::modes::natural_modes;
use std::f64::consts::PI;

/// Table 1's connecting rod at maximal stiffness.
const ROD: BeamProps = BeamProps {
    area: 1.225e-4,
    second_moment: 2.726e-9,
    youngs_modulus: 0.71e11,
    density: 2710.0,
};
const L: f64 = 0.4;

/// A straight beam of `n` elements at angle `alpha`, with the listed global
/// DOFs (node·3 + {0: u, 1: w, 2: θ}) fixed. Returns (M, K, map of global
/// DOF to unknown index).
fn beam(n: usize, alpha: f64, fixed: &[usize]) -> (SymBand, SymBand, Vec<Option<usize>>) {
    let h = L / n as f64;
    let total = 3 * (n + 1);
    let mut map = vec![None; total];
    let mut next = 0;
    for (d, slot) in map.iter_mut().enumerate() {
        if !fixed.contains(&d) {
            *slot = Some(next);
            next += 1;
        }
    }
    let (c, s) = (alpha.cos(), alpha.sin());
    let kg = rotate_to_global(&local_stiffness(&ROD, h), c, s);
    let mg = rotate_to_global(&local_mass(&ROD, h), c, s);
    let (mut m, mut k) = (SymBand::new(next, 6), SymBand::new(next, 6));
    for e in 0..n {
        for i in 0..6 {
            for j in 0..=i {
                if let (Some(a), Some(b)) = (map[3 * e + i], map[3 * e + j]) {
                    k.add(a, b, kg[i][j]);
                    m.add(a, b, mg[i][j]);
                }
            }
        }
    }
    (m, k, map)
}

/// Cantilever with a tip load P across the beam: tip deflection PL³/(3EI)
/// and tip rotation PL²/(2EI), at any orientation of the beam.
#[test]
fn cantilever_tip_load() {
    let ei = ROD.youngs_modulus * ROD.second_moment;
    let p = 2.0;
    for (n, alpha) in [(1, 0.0), (4, 0.5), (7, -2.0)] {
        let (_, mut k, map) = beam(n, alpha, &[0, 1, 2]);
        let mut f = vec![0.0; k.dim()];
        let (c, s) = (f64::cos(alpha), f64::sin(alpha));
        let tip = 3 * n;
        // P along n = (−sin α, cos α)
        f[map[tip].unwrap()] = -p * s;
        f[map[tip + 1].unwrap()] = p * c;
        k.factorize().unwrap();
        k.solve_in_place(&mut f);
        let (u, w, th) = (
            f[map[tip].unwrap()],
            f[map[tip + 1].unwrap()],
            f[map[tip + 2].unwrap()],
        );
        let transverse = -s * u + c * w;
        let axial = c * u + s * w;
        let expected = p * L.powi(3) / (3.0 * ei);
        // Round-off: K's condition number ~ (EA/EI) L² n⁴ ~ 1e7 at n = 7.
        assert!(
            (transverse - expected).abs() < 1e-9 * expected,
            "n={n}: {transverse} vs {expected}"
        );
        assert!(axial.abs() < 1e-9 * expected);
        let rot = p * L * L / (2.0 * ei);
        assert!((th - rot).abs() < 1e-9 * rot);
    }
}

/// Simply supported beam under a uniform transverse load q: midspan
/// deflection 5qL⁴/(384EI), end rotations qL³/(24EI).
#[test]
fn simply_supported_uniform_load() {
    let ei = ROD.youngs_modulus * ROD.second_moment;
    let q = 50.0;
    for n in [2, 4, 10] {
        let last = 3 * n;
        let (_, mut k, map) = beam(n, 0.0, &[0, 1, last + 1]);
        let h = L / n as f64;
        // Consistent nodal loads of a uniform load: qh/2 and ±qh²/12 per element.
        let mut f = vec![0.0; k.dim()];
        for e in 0..n {
            let add = |f: &mut Vec<f64>, d: usize, v: f64| {
                if let Some(i) = map[d] {
                    f[i] += v;
                }
            };
            add(&mut f, 3 * e + 1, q * h / 2.0);
            add(&mut f, 3 * e + 2, q * h * h / 12.0);
            add(&mut f, 3 * e + 4, q * h / 2.0);
            add(&mut f, 3 * e + 5, -q * h * h / 12.0);
        }
        k.factorize().unwrap();
        k.solve_in_place(&mut f);
        let mid = 3 * (n / 2) + 1;
        let expected = 5.0 * q * L.powi(4) / (384.0 * ei);
        let got = f[map[mid].unwrap()];
        assert!(
            (got - expected).abs() < 1e-9 * expected,
            "n={n}: {got} vs {expected}"
        );
        let rot = q * L.powi(3) / (24.0 * ei);
        assert!((f[map[2].unwrap()] - rot).abs() < 1e-9 * rot);
    }
}

/// Pinned-pinned beam (both ends held in u and w), inclined at 0.3 rad:
/// f_k = k²π/(2L²) √(EI/ρA). The consistent-mass Hermite element
/// converges from above at O(h⁴): doubling the mesh divides the error by
/// 16 (between 14 and 18 once the mesh resolves the mode).
#[test]
fn pinned_pinned_frequencies_converge_at_fourth_order() {
    let exact = |k: f64| {
        k * k * PI / (2.0 * L * L)
            * (ROD.youngs_modulus * ROD.second_moment / ROD.line_mass()).sqrt()
    };
    let mut errors: Vec<[f64; 3]> = Vec::new();
    for n in [4, 8, 16, 32] {
        let last = 3 * n;
        let (m, k, _) = beam(n, 0.3, &[0, 1, last, last + 1]);
        let modes = natural_modes(&m, &k).unwrap();
        let mut e = [0.0; 3];
        for (i, ei) in e.iter_mut().enumerate() {
            let f = modes[i].frequency_hz;
            let fx = exact((i + 1) as f64);
            assert!(
                f >= fx * (1.0 - 1e-12),
                "mode {} below exact: {f} < {fx}",
                i + 1
            );
            *ei = (f - fx) / fx;
        }
        errors.push(e);
    }
    // The finest mesh is within 1e-6 on the first mode.
    assert!(errors[3][0] < 1e-6, "{errors:?}");
    let mut checked = 0;
    for w in errors.windows(2) {
        for (mode, (&coarse, &fine)) in w[0].iter().zip(&w[1]).enumerate() {
            // A mode is resolved once the coarse error is below 1e-3.
            if coarse < 1e-3 && fine > 1e-13 {
                let ratio = coarse / fine;
                assert!(
                    (14.0..=18.0).contains(&ratio),
                    "mode {}: ratio {ratio} ({errors:?})",
                    mode + 1
                );
                checked += 1;
            }
        }
    }
    eprintln!("relative frequency errors per mesh: {errors:?}");
    assert!(checked >= 5, "too few resolved pairs: {errors:?}");
}
