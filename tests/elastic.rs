//! The elastic response of the mechanism (eq. 6) against theory and
//! independent computations.

use flexcrank::fem::mesh::FIXED;
use flexcrank::model::ked::KedModel;
use flexcrank::solver::modes::quadratic_form;
use flexcrank::{ModelConfig, Simulator};
use nalgebra::{DMatrix, DVector};

fn run(cfg: &ModelConfig, seconds: f64, every: f64) -> Vec<(f64, Vec<f64>, f64)> {
    let mut sim = Simulator::new(cfg).unwrap();
    let steps = (seconds / cfg.dt).round() as u64;
    let stride = (every / cfg.dt).round() as u64;
    let mut out = Vec::new();
    for n in 1..=steps {
        let s = sim.step(0.0).unwrap();
        if n.is_multiple_of(stride) {
            out.push((s.time, s.elastic.clone(), s.mid_defl));
        }
    }
    out
}

/// Second order in Δt: errors against a Δt = 6.25e-7 s reference, sampled
/// every millisecond over 30 ms (seven periods of the first mode), fall by
/// 4 (±10 %) each time Δt halves from 2e-5 s. (At 4e-5 s the highest mode,
/// 34 kHz, has ωΔt ≈ 8.5 and the ratio is still pre-asymptotic, ~3.4.)
#[test]
fn elastic_response_converges_at_second_order_in_dt() {
    let base = ModelConfig::paper_max_stiffness();
    let reference = run(
        &base.clone().edited(|r| r.dt = 6.25e-7).unwrap(),
        0.03,
        1e-3,
    );
    let mut errors = Vec::new();
    for dt in [2e-5, 1e-5, 5e-6] {
        let r = run(&base.clone().edited(|r| r.dt = dt).unwrap(), 0.03, 1e-3);
        let mut e: f64 = 0.0;
        for ((t1, x1, _), (t2, x2, _)) in r.iter().zip(&reference) {
            assert!((t1 - t2).abs() < 1e-12);
            let d: f64 = x1
                .iter()
                .zip(x2)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            e = e.max(d);
        }
        errors.push(e);
    }
    eprintln!("max state error for dt = 2e-5, 1e-5, 5e-6: {errors:?}");
    for w in errors.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (3.6..=4.4).contains(&ratio),
            "ratio {ratio}, errors {errors:?}"
        );
    }
}

/// Slowly driven, the elastic state follows the static solution
/// K x = −M ẍ₀ of the same instant. Crank speed ≤ 25 rad/s against a first
/// mode of 1494 rad/s: dynamic amplification (Ω/ω₁)² ≈ 3e-4 per harmonic;
/// damping (β = 2e-5 s) lags by ~β·3Ω ≈ 2e-3 and decays the start-up
/// transient by e^{−ζω₁t} < 1e-4 by 0.5 s. So 1 % is a bound with margin.
#[test]
fn slowly_driven_response_is_quasi_static() {
    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| {
            r.damping.beta = 2e-5;
            r.torque.mt0 = 0.05;
            r.torque.mt1 = 0.0;
        })
        .unwrap();
    let model = KedModel::new(&cfg);
    let mut sim = Simulator::new(&cfg).unwrap();
    let (mut m, mut k) = (model.mesh().new_band(), model.mesh().new_band());
    let mut f = vec![0.0; model.mesh().n_dof()];
    let mut checked = 0;
    let mut worst: f64 = 0.0;
    for n in 1..=60_000u64 {
        let s = sim.step(0.0).unwrap();
        if n >= 50_000 && n.is_multiple_of(1_000) {
            assert!(s.omega < 25.0);
            model.assemble(s.phi, &mut m, &mut k);
            let mo = model.motion(s.phi, s.omega, 0.0);
            model.inertial_load(&mo, &mut f);
            let x_static = k
                .to_dense()
                .lu()
                .solve(&DVector::from_column_slice(&f))
                .unwrap();
            let x = DVector::from_column_slice(&s.elastic);
            let rel = (&x - &x_static).norm() / x_static.norm();
            assert!(rel < 1e-2, "t = {}: relative difference {rel}", s.time);
            worst = worst.max(rel);
            checked += 1;
        }
    }
    assert_eq!(checked, 11);
    eprintln!("largest relative distance from the static solution: {worst:.2e}");
}

/// The assembled inertial load −M ẍ₀ against an independent quadrature of
/// −∫ Nᵀ ρA a(s) ds over each element, with a(s) the acceleration of the
/// rigid link point at arc length s, taken by central differences of its
/// position along a motion φ(t) (fourth-order stencil, h = 1e-3 s:
/// truncation ~h⁴ rφ̇⁶/90 ≈ 1e-9 relative, round-off ~1e-10).
#[test]
fn inertial_load_is_the_consistent_load_of_the_rigid_motion() {
    for (n_crank, n_rod, e) in [(1, 2, 0.0), (2, 6, 0.05)] {
        let cfg = ModelConfig::paper_max_stiffness()
            .edited(|r| {
                r.mesh.n_crank = n_crank as i64;
                r.mesh.n_rod = n_rod as i64;
                r.slider.offset = e;
            })
            .unwrap();
        let model = KedModel::new(&cfg);
        let mech = *model.mechanism();
        let (phi0, w0, al0) = (0.8, 30.0, -200.0);
        let phi_t = |t: f64| phi0 + w0 * t + 0.5 * al0 * t * t;
        // Position of the point at s on a link (0 crank, 1 rod).
        let point = |link: usize, s: f64, t: f64| -> [f64; 2] {
            let p = mech.pose(phi_t(t));
            if link == 0 {
                [s * p.cos_phi, s * p.sin_phi]
            } else {
                [
                    mech.r * p.cos_phi + s * p.cos_psi,
                    mech.r * p.sin_phi + s * p.sin_psi,
                ]
            }
        };
        let h = 1e-3;
        let d2 = |f: &dyn Fn(f64) -> f64| {
            (-f(2.0 * h) + 16.0 * f(h) - 30.0 * f(0.0) + 16.0 * f(-h) - f(-2.0 * h))
                / (12.0 * h * h)
        };
        let acc = |link: usize, s: f64| -> [f64; 2] {
            [d2(&|t| point(link, s, t)[0]), d2(&|t| point(link, s, t)[1])]
        };
        let mut f_ref = vec![0.0; model.mesh().n_dof()];
        let gauss = [
            (-0.906_179_845_938_664, 0.236_926_885_056_189),
            (-0.538_469_310_105_683, 0.478_628_670_499_366),
            (0.0, 0.568_888_888_888_889),
            (0.538_469_310_105_683, 0.478_628_670_499_366),
            (0.906_179_845_938_664, 0.236_926_885_056_189),
        ];
        let pose = mech.pose(phi0);
        let nodes = model.mesh().nodes();
        for (link, n_el, len, rho_a, (c, sn)) in [
            (
                0,
                n_crank,
                cfg.crank.length,
                cfg.crank.props().line_mass(),
                (pose.cos_phi, pose.sin_phi),
            ),
            (
                1,
                n_rod,
                cfg.rod.length,
                cfg.rod.props().line_mass(),
                (pose.cos_psi, pose.sin_psi),
            ),
        ] {
            let first = if link == 0 { 0 } else { n_crank + 1 };
            let le = len / n_el as f64;
            for el in 0..n_el {
                let dofs: Vec<usize> =
                    [nodes[first + el].dofs, nodes[first + el + 1].dofs].concat();
                for (x, w) in gauss {
                    let xi: f64 = 0.5 * (x + 1.0);
                    let s = le * (el as f64 + xi);
                    let a = acc(link, s);
                    // Eq. 5 in the element frame, then to global (Tᵀ).
                    let na = [1.0 - xi, 0.0, 0.0, xi, 0.0, 0.0];
                    let nt = [
                        0.0,
                        1.0 - 3.0 * xi * xi + 2.0 * xi.powi(3),
                        le * (xi - 2.0 * xi * xi + xi.powi(3)),
                        0.0,
                        3.0 * xi * xi - 2.0 * xi.powi(3),
                        le * (xi.powi(3) - xi * xi),
                    ];
                    let (a_ax, a_tr) = (c * a[0] + sn * a[1], -sn * a[0] + c * a[1]);
                    let mut fl = [0.0; 6];
                    for i in 0..6 {
                        fl[i] = -(na[i] * a_ax + nt[i] * a_tr) * rho_a * 0.5 * w * le;
                    }
                    for node in 0..2 {
                        let (p, v) = (fl[3 * node], fl[3 * node + 1]);
                        let g = [c * p - sn * v, sn * p + c * v, fl[3 * node + 2]];
                        for (j, gv) in g.iter().enumerate() {
                            let d = dofs[3 * node + j];
                            if d != FIXED {
                                f_ref[d] += gv;
                            }
                        }
                    }
                }
            }
        }
        // Slider: −m_s ẍ_B on u_B.
        f_ref[model.mesh().slider_u()] -= cfg.slider.mass * d2(&|t| mech.pose(phi_t(t)).xb);
        let mut f = vec![0.0; f_ref.len()];
        model.inertial_load(&mech.motion(pose, w0, al0), &mut f);
        let scale = f_ref.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (i, (a, b)) in f.iter().zip(&f_ref).enumerate() {
            assert!((a - b).abs() < 1e-6 * scale, "DOF {i}: {a} vs {b}");
        }
    }
}

/// Mode shapes are M-orthonormal and K-orthogonal, and the first mode of
/// the paper's mechanism is the rod's first bending mode: close to a
/// pinned-pinned rod, π/(2l²)√(EI/ρA) = 237.0 Hz, within 1 % (the crank
/// is ~70× stiffer in bending, the slider mass barely moves in bending).
#[test]
fn mechanism_modes_are_orthogonal_and_start_with_the_rod_bending_mode() {
    let cfg = ModelConfig::paper_max_stiffness();
    let model = KedModel::new(&cfg);
    let modes = model.modes(0.0).unwrap();
    assert_eq!(modes.len(), 9);
    let (mut m, mut k) = (model.mesh().new_band(), model.mesh().new_band());
    model.assemble(0.0, &mut m, &mut k);
    let (md, kd): (DMatrix<f64>, DMatrix<f64>) = (m.to_dense(), k.to_dense());
    for (i, a) in modes.iter().enumerate() {
        for (j, b) in modes.iter().enumerate() {
            let mm = quadratic_form(&md, &a.shape, &b.shape);
            let kk = quadratic_form(&kd, &a.shape, &b.shape);
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((mm - want).abs() < 1e-9, "M-orthogonality {i},{j}: {mm}");
            let scale = a.omega * b.omega;
            assert!(
                (kk - want * a.omega * a.omega).abs() < 1e-8 * scale,
                "K {i},{j}"
            );
        }
    }
    let rod = cfg.rod;
    let pinned = std::f64::consts::PI / (2.0 * rod.length.powi(2))
        * (rod.youngs_modulus * rod.second_moment / (rod.density * rod.area)).sqrt();
    let f1 = modes[0].frequency_hz;
    assert!(
        (f1 - pinned).abs() < 0.01 * pinned,
        "first mode {f1} Hz, pinned rod {pinned} Hz"
    );
}

/// The paper's case: both presets over 1 s. The more flexible rod deflects
/// more (the paper's Figure 3), and the peak is of the size beam theory
/// expects: the rod's transverse inertial load is roughly triangular,
/// ρA·rφ̇² at A falling to ~0 at B, whose quasi-static midspan deflection is
/// 5 q₀ l⁴ / (768 EI); the peak must lie within a factor 2 of that at the
/// fastest crank speed reached.
#[test]
fn paper_case_min_stiffness_deflects_more() {
    let mut peaks = Vec::new();
    for cfg in [
        ModelConfig::paper_max_stiffness(),
        ModelConfig::paper_min_stiffness(),
    ] {
        let mut sim = Simulator::new(&cfg).unwrap();
        let (mut peak, mut wmax): (f64, f64) = (0.0, 0.0);
        for _ in 0..100_000 {
            let s = sim.step(0.0).unwrap();
            peak = peak.max(s.mid_defl.abs());
            wmax = wmax.max(s.omega.abs());
        }
        let q0 = cfg.rod.density * cfg.rod.area * cfg.crank.length * wmax * wmax;
        let estimate = 5.0 * q0 * cfg.rod.length.powi(4)
            / (768.0 * cfg.rod.youngs_modulus * cfg.rod.second_moment);
        assert!(
            peak > 0.5 * estimate && peak < 2.0 * estimate,
            "peak {peak}, estimate {estimate}"
        );
        peaks.push(peak);
    }
    let ratio = peaks[1] / peaks[0];
    // The stiffness ratio alone would give I_max/I_min ≈ 1.055 statically;
    // the min-stiffness rod is also lighter and runs a different speed
    // history, so only a visible (> 1 %) difference is asserted.
    assert!(ratio > 1.01, "min/max peak ratio {ratio} ({peaks:?})");
}

/// Energy bookkeeping of the mechanism's elastic system with damping.
/// With M(t), K(t) following the configuration, the elastic energy
/// E = ½ẋᵀMẋ + ½xᵀKx changes as
/// dE/dt = ẋᵀf − ẋᵀCẋ + ½ẋᵀṀẋ + ½xᵀK̇x  (f = −Mẍ₀, Ṁ = (dM/dφ)φ̇).
/// The powers are evaluated from the simulator's states every step
/// (dM/dφ, dK/dφ by central differences, h = 1e-6 rad) and integrated by
/// the trapezoidal rule. Over 0.1 s the balance must close to 1e-3 of the
/// energy that flowed in and out (∫|ẋᵀf|). The residual is the scheme's
/// O(Δt²) error: 2.4e-7, 5.9e-8, 1.5e-8 J for Δt = 2e-5, 1e-5, 5e-6 s
/// (measured), against a bound of 3.6e-7 J here.
#[test]
fn elastic_energy_balance_with_damping() {
    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| {
            r.damping.beta = 3e-5;
            r.damping.alpha = 20.0;
            r.initial.speed = 30.0;
        })
        .unwrap();
    let model = KedModel::new(&cfg);
    let mesh = model.mesh();
    let n = mesh.n_dof();
    let mut sim = Simulator::new(&cfg).unwrap();
    let (mut m, mut k) = (mesh.new_band(), mesh.new_band());
    let (mut mp, mut kp, mut mm, mut km) = (
        mesh.new_band(),
        mesh.new_band(),
        mesh.new_band(),
        mesh.new_band(),
    );
    let mut f = vec![0.0; n];
    let (mut t1, mut t2) = (vec![0.0; n], vec![0.0; n]);
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let damping = model.damping();
    let mut sample = |s: &flexcrank::State| -> (f64, f64, f64, f64) {
        let (x, v) = (&s.elastic, &s.elastic_rate);
        model.assemble(s.phi, &mut m, &mut k);
        let h = 1e-6;
        model.assemble(s.phi + h, &mut mp, &mut kp);
        model.assemble(s.phi - h, &mut mm, &mut km);
        model.inertial_load(&model.motion(s.phi, s.omega, 0.0), &mut f);
        m.mul_vec(v, &mut t1);
        k.mul_vec(x, &mut t2);
        let energy = 0.5 * dot(v, &t1) + 0.5 * dot(x, &t2);
        let p_in = dot(v, &f);
        k.mul_vec(v, &mut t2);
        let p_damp = damping.alpha * dot(v, &t1) + damping.beta * dot(v, &t2);
        // ½ẋᵀṀẋ + ½xᵀK̇x with Ṁ = (M(φ+h) − M(φ−h))/(2h) · φ̇
        mp.mul_vec(v, &mut t1);
        mm.mul_vec(v, &mut t2);
        let vmv = dot(v, &t1) - dot(v, &t2);
        kp.mul_vec(x, &mut t1);
        km.mul_vec(x, &mut t2);
        let xkx = dot(x, &t1) - dot(x, &t2);
        let p_param = 0.5 * (vmv + xkx) / (2.0 * h) * s.omega;
        (energy, p_in, p_damp, p_param)
    };
    let dt = cfg.dt;
    let mut prev = sample(&sim.state().clone());
    let e0 = prev.0;
    let (mut w_in, mut w_damp, mut w_param, mut w_abs) = (0.0, 0.0, 0.0, 0.0);
    for _ in 0..10_000 {
        let s = sim.step(0.0).unwrap().clone();
        let cur = sample(&s);
        w_in += 0.5 * dt * (prev.1 + cur.1);
        w_damp += 0.5 * dt * (prev.2 + cur.2);
        w_param += 0.5 * dt * (prev.3 + cur.3);
        w_abs += 0.5 * dt * (prev.1.abs() + cur.1.abs());
        prev = cur;
    }
    let residual = prev.0 - e0 - (w_in - w_damp + w_param);
    eprintln!(
        "E = {:.4e} J, ∫ẋᵀf = {w_in:.4e}, dissipated {w_damp:.4e}, parametric {w_param:.4e}, residual {residual:.2e} (of ∫|ẋᵀf| = {w_abs:.3e})",
        prev.0
    );
    assert!(w_damp > 0.3 * w_in, "damping should matter in this test");
    assert!(
        residual.abs() < 1e-3 * w_abs,
        "residual {residual} of {w_abs}"
    );
}
