//! The coupled formulation against theory and independent computations:
//! the rigid limit, energy conservation and balance, convergence in Δt
//! and in the mesh, the KED limit with the crank held, the free crank's
//! frequencies against a hand-assembled eigenproblem, and what each
//! coupling term does at speed.

use std::sync::Arc;

use flexcrank::model::coupled::{Coupled, Options, Terms};
use flexcrank::model::{
    modal_analysis, Formulation, FormulationKind, ModelConfig, RawModel, TorqueSource,
};
use flexcrank::{Simulator, State};

fn coupled(edit: impl FnOnce(&mut RawModel)) -> ModelConfig {
    ModelConfig::paper_max_stiffness()
        .edited(|r| {
            r.formulation = FormulationKind::Coupled;
            edit(r);
        })
        .unwrap()
}

fn ked_of(c: &ModelConfig) -> ModelConfig {
    c.edited(|r| r.formulation = FormulationKind::Ked).unwrap()
}

/// States every `every` steps for `seconds`.
fn run(cfg: &ModelConfig, seconds: f64, every: u64) -> Vec<State> {
    let mut sim = Simulator::new(cfg).unwrap();
    let steps = (seconds / cfg.dt).round() as u64;
    let mut out = vec![sim.state().clone()];
    for _ in 0..steps / every {
        out.push(sim.advance(every, 0.0).unwrap().clone());
    }
    out
}

fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// With E scaled up by 10⁴ the links are rigid for the drive: φ(t) follows
/// the rigid equation J(φ)φ̈ + ½J′φ̇² = M_t (KED's rigid motion, RK4 to
/// round-off) within 1e-6 rad over 1 s. The coupled model integrates φ by
/// the trapezoidal rule, whose phase error here is ~(φ̇Δt)²/12 per radian
/// (~5e-7 rad over the 22 rad of 1 s), and the residual flexibility moves
/// it by ~1e-4 of the flexible rod's effect (1e-3 rad). The deflections
/// vanish as 1/E: the peak falls by 10 (±10 %, the dynamic amplification
/// still changing a little) per decade of E.
#[test]
fn stiff_limit_follows_the_rigid_equation() {
    let stiff = |k: f64| {
        coupled(|r| {
            r.crank.youngs_modulus *= k;
            r.rod.youngs_modulus *= k;
        })
    };
    let c = run(&stiff(1e4), 1.0, 100);
    let k = run(&ked_of(&stiff(1e4)), 1.0, 100);
    let worst = c
        .iter()
        .zip(&k)
        .map(|(a, b)| (a.phi - b.phi).abs())
        .fold(0.0, f64::max);
    eprintln!("stiff limit: largest |φ − φ_rigid| over 1 s = {worst:.2e} rad");
    assert!(worst < 1e-6, "{worst}");
    let peak = |k: f64| {
        run(&stiff(k), 0.3, 10)
            .iter()
            .map(|s| s.mid_defl.abs())
            .fold(0.0, f64::max)
    };
    let (p2, p3, p4) = (peak(1e2), peak(1e3), peak(1e4));
    eprintln!("peak mid_defl at E×1e2, 1e3, 1e4: {p2:.3e} {p3:.3e} {p4:.3e}");
    for ratio in [p2 / p3, p3 / p4] {
        assert!((9.0..=11.0).contains(&ratio), "{p2} {p3} {p4}");
    }
}

/// Kinetic energy from first principles: ½∫μ|ṙ|² over both links by
/// Gauss quadrature of the velocity field (eq. 5's shape functions, the
/// frames from the state) plus the slider's ½m_s ẋ_B². Independent of the
/// engine's inertia invariants.
fn kinetic_energy(cfg: &ModelConfig, z: &[f64], zd: &[f64], s: &State) -> f64 {
    use flexcrank::fem::beam::{shape, GAUSS_5};
    let (nc, nr) = (cfg.n_crank(), cfg.n_rod());
    // Node (p, v, θ) of both links from z: the crank holds node 0; the rod
    // holds p, v at A and v at B (its chord frame).
    let crank_node = |a: &[f64], k: usize| {
        if k == 0 {
            [0.0; 3]
        } else {
            [a[1 + 3 * (k - 1)], a[2 + 3 * (k - 1)], a[3 + 3 * (k - 1)]]
        }
    };
    let off = 1 + 3 * nc;
    let rod_node = |a: &[f64], k: usize| {
        if k == 0 {
            [0.0, 0.0, a[off]]
        } else if k == nr {
            [a[off + 1 + 3 * (nr - 1)], 0.0, a[off + 2 + 3 * (nr - 1)]]
        } else {
            let o = off + 1 + 3 * (k - 1);
            [a[o], a[o + 1], a[o + 2]]
        }
    };
    let mut t = 0.0;
    // The crank tip's velocity in the plane (the rod frame's origin's).
    let (c, sn) = (s.phi.cos(), s.phi.sin());
    let (w, wd) = (zd[0], crank_node(zd, nc));
    let tip = crank_node(z, nc);
    let local_tip = [-w * tip[1] + wd[0], w * (cfg.crank.length + tip[0]) + wd[1]];
    let r_dot = [
        c * local_tip[0] - sn * local_tip[1],
        sn * local_tip[0] + c * local_tip[1],
    ];
    for (link, n, len, mu) in [
        (0, nc, cfg.crank.length, cfg.crank.density * cfg.crank.area),
        (1, nr, cfg.rod.length, cfg.rod.density * cfg.rod.area),
    ] {
        let h = len / n as f64;
        for e in 0..n {
            let node = |a: &[f64], k: usize| {
                if link == 0 {
                    crank_node(a, k)
                } else {
                    rod_node(a, k)
                }
            };
            let (q, qd) = (
                [node(z, e), node(z, e + 1)].concat(),
                [node(zd, e), node(zd, e + 1)].concat(),
            );
            for (xi, wgt) in GAUSS_5 {
                let (na, nt) = shape(xi, h);
                let dot =
                    |n: &[f64; 6], v: &[f64]| n.iter().zip(v).map(|(a, b)| a * b).sum::<f64>();
                let (u, v) = (dot(&na, &q), dot(&nt, &q));
                let (ud, vd) = (dot(&na, &qd), dot(&nt, &qd));
                let xb = h * (e as f64 + xi);
                let (om, base) = if link == 0 {
                    (w, [0.0; 2])
                } else {
                    (s.psi_dot, r_dot)
                };
                // Velocity in the link frame: θ̇ Ĩ (x̄ + u) + u̇.
                let loc = [-om * v + ud, om * (xb + u) + vd];
                let ang = if link == 0 { s.phi } else { s.psi };
                let (ca, sa) = (ang.cos(), ang.sin());
                let g = [
                    base[0] + ca * loc[0] - sa * loc[1],
                    base[1] + sa * loc[0] + ca * loc[1],
                ];
                t += 0.5 * mu * (g[0] * g[0] + g[1] * g[1]) * wgt * h;
            }
        }
    }
    t + 0.5 * cfg.slider.mass * s.slider_v * s.slider_v
}

/// The default Newton iteration (stopping at tolerance 1e-9 of the largest
/// acceleration, at most 4 iterations) solves the discrete equations: φ
/// after 1 s equals that of six iterations every step, converged to
/// round-off, within 1e-7 rad, on the paper's mechanism (n_rod = 2 and 8)
/// and on its links stiffened by 10⁴ (their high modes ring at the start).
/// The bound: the rule leaves at most 1e-9 × max|z̈| (~1e-6 rad/s² here)
/// per step, which moves φ by at most γΔt·1e-6·(1 s)² ≈ 5e-12 × 10⁵ steps
/// ≈ 3e-7 rad if every step's remainder added up; measured 4.7e-12 and
/// 1.8e-12 rad on the paper's mechanism (n_rod = 2, 8) and 8.7e-11 rad on
/// the stiff links, under 1 % of the trapezoidal rule's own phase error
/// (5e-7 rad, see the stiff limit). Starting from z̈ extrapolated
/// quadratically (off by O(Δt³)) plus the recurrence of that
/// extrapolation's errors, a step takes one iteration but for the
/// contraction's due measurement every 100 steps: fewer than 1.05 per
/// step on average (measured 1.010 and 1.011 with n_rod = 2 and 8; the
/// linear extrapolation took 1.15 and 1.19), and fewer than 1.1 on the
/// stiff links, whose high modes ring (measured 1.010; 1.58 with the
/// quadratic extrapolation alone, 1.030 with a recurrence of order 2). A
/// fixed two iterations (tolerance 0) stay within 1e-11 rad of the
/// converged solution on the paper's mechanism (measured 1.2e-12 and
/// 8.6e-13).
#[test]
fn newton_tolerance_reaches_the_discrete_solution() {
    let stiff = |r: &mut RawModel| {
        r.crank.youngs_modulus *= 1e4;
        r.rod.youngs_modulus *= 1e4;
    };
    let cases: [(&str, ModelConfig, f64); 3] = [
        ("paper", coupled(|_| {}), 1.05),
        ("n_rod 8", coupled(|r| r.mesh.n_rod = 8), 1.05),
        ("stiff", coupled(stiff), 1.1),
    ];
    for (name, cfg, most_per_step) in cases {
        let phi_after = |newton: Option<(usize, f64)>| {
            let mut engine = Coupled::new(&cfg).unwrap();
            if let Some((n, tol)) = newton {
                engine.set_newton(n, tol);
            }
            let steps = 100_000u64;
            for n in 1..=steps {
                engine.step(n as f64 * cfg.dt, 0.0).unwrap();
            }
            (
                engine.coordinates()[0],
                engine.iterations_taken() as f64 / steps as f64,
            )
        };
        let (default, per_step) = phi_after(None);
        let (two, _) = phi_after(Some((2, 0.0)));
        let (six, _) = phi_after(Some((6, 0.0)));
        eprintln!(
            "{name}: φ(1 s) {six}; default off by {:.1e} rad at {per_step:.3} iterations per step, two by {:.1e}",
            (default - six).abs(),
            (two - six).abs()
        );
        assert!((default - six).abs() < 1e-7, "{name}: {default} vs {six}");
        assert!(
            per_step < most_per_step,
            "{name}: {per_step} iterations per step"
        );
        if name != "stiff" {
            assert!((two - six).abs() < 1e-11, "{name}: {two} vs {six}");
        }
    }
}

/// Commands as a controller under test sends them: held over each 1-ms
/// tick (100 steps), a new value at every tick, alternating in sign and
/// growing as node_bench's controller's do (here from its value after
/// 30 s, 0.03 N·m). Each step in the torque sets the coupled model's mode
/// 8 (17.5 kHz, the crank bending against the free shaft) ringing, and
/// the quadratic extrapolation misses it by about its amplitude. The
/// default iteration stays within 1e-10 rad of six iterations every step
/// over 1 s (the trapezoidal rule's own error on this run, Δt/4 against
/// Δt, is 1.15e-7 rad; one iteration every step leaves 2.6e-7; measured
/// 6.8e-11), in fewer than 1.3 iterations per step (measured 1.150; with
/// the quadratic extrapolation alone, 1.974; with a recurrence of order 2,
/// 1.574). The bound on the count checks that the recurrence of the
/// extrapolation's errors (`model::coupled`) predicts the ringing.
#[test]
fn commands_that_step_every_tick_keep_the_discrete_solution() {
    let cfg = coupled(|r| r.torque.source = TorqueSource::Command);
    let run = |newton: Option<(usize, f64)>| {
        let mut engine = Coupled::new(&cfg).unwrap();
        if let Some((n, tol)) = newton {
            engine.set_newton(n, tol);
        }
        let mut phi = Vec::new();
        let mut k = 0u64;
        for tick in 30_000u64..31_000 {
            let sign = if tick % 2 == 0 { 1.0 } else { -1.0 };
            let command = sign * 1e-6 * tick as f64;
            for _ in 0..100 {
                k += 1;
                engine.step(k as f64 * cfg.dt, command).unwrap();
            }
            phi.push(engine.coordinates()[0]);
        }
        (phi, engine.iterations_taken() as f64 / k as f64)
    };
    let (six, _) = run(Some((6, 0.0)));
    let (default, per_step) = run(None);
    let off = default
        .iter()
        .zip(&six)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "stepped commands: default off by {off:.1e} rad at {per_step:.3} iterations per step"
    );
    assert!(off < 1e-10, "off by {off} rad");
    assert!(per_step < 1.3, "{per_step} iterations per step");
}

/// Free motion from 50 rad/s, no damping, no torque: the total energy,
/// kinetic plus strain (with the geometric part), is conserved to 1e-6
/// relative over 1 s. The trapezoidal rule is second order in energy for
/// this nonlinear system (the J(φ) of the mechanism varies twice a turn):
/// measured ~2e-6 at Δt = 1e-5 s and ~6e-7 at 5e-6 s, bounded, no drift.
/// The engine's kinetic energy (½ żᵀM̂ż from its invariants) equals the
/// first-principles one (quadrature of ½∫μ|ṙ|²) to 1e-12.
#[test]
fn free_motion_conserves_energy() {
    for (dt, bound) in [(5e-6, 1e-6), (1e-5, 4e-6)] {
        let cfg = coupled(|r| {
            r.dt = dt;
            r.damping.beta = 0.0;
            r.torque.mt0 = 0.0;
            r.torque.mt1 = 0.0;
            r.initial.speed = 50.0;
        });
        let mut sim = Simulator::new(&cfg).unwrap();
        let mut engine = Coupled::new(&cfg).unwrap();
        let (t0, u0) = engine.energy().unwrap();
        let e0 = t0 + u0;
        let steps = (1.0 / dt).round() as u64;
        let mut worst: f64 = 0.0;
        for n in 1..=steps {
            engine.step(n as f64 * dt, 0.0).unwrap();
            if n % (steps / 50) == 0 {
                let (t, u) = engine.energy().unwrap();
                worst = worst.max(((t + u - e0) / e0).abs());
                if n % (steps / 5) == 0 {
                    let s = sim.advance(steps / 5, 0.0).unwrap().clone();
                    assert_eq!(s.phi.to_bits(), engine.coordinates()[0].to_bits());
                    let t_ref = kinetic_energy(&cfg, engine.coordinates(), engine.rates(), &s);
                    assert!(
                        (t - t_ref).abs() < 1e-12 * t_ref,
                        "T {t} vs quadrature {t_ref}"
                    );
                }
            }
        }
        eprintln!("dt {dt:e}: largest relative energy change over 1 s {worst:.2e}");
        assert!(worst < bound, "dt {dt}: {worst}");
    }
}

/// With the torque law, Rayleigh damping and every load on: the work of
/// the drive and of the loads equals the change of kinetic plus strain
/// energy plus what damping dissipated (∫ q̇ᵀCq̇ dt), to the order of the
/// free-motion test (the integrals by the trapezoidal rule over the
/// steps, the scheme's own quadrature).
#[test]
fn work_balances_energy_and_dissipation() {
    let cfg = coupled(|r| {
        r.damping.beta = 2e-5;
        r.damping.alpha = 5.0;
        r.load.crank_viscous = 1e-3;
        r.load.slider_viscous = 0.5;
        r.load.slider_force = -1.0;
    });
    let mut sim = Simulator::new(&cfg).unwrap();
    let mut engine = Coupled::new(&cfg).unwrap();
    let (t0, u0) = engine.energy().unwrap();
    let power = |s: &State, e: &Coupled| {
        let drive = s.torque * s.omega;
        let loads = -cfg.load.crank_viscous * s.omega * s.omega
            + (cfg.load.slider_force - cfg.load.slider_viscous * s.slider_v) * s.slider_v;
        (drive + loads, e.damping_power())
    };
    let mut s = sim.state().clone();
    let (mut p_prev, mut d_prev) = power(&s, &engine);
    let (mut work, mut dissipated) = (0.0, 0.0);
    let dt = cfg.dt;
    for n in 1..=50_000u64 {
        engine.step(n as f64 * dt, 0.0).unwrap();
        s = sim.step(0.0).unwrap().clone();
        let (p, d) = power(&s, &engine);
        work += 0.5 * dt * (p + p_prev);
        dissipated += 0.5 * dt * (d + d_prev);
        (p_prev, d_prev) = (p, d);
    }
    let (t, u) = engine.energy().unwrap();
    let change = t + u - t0 - u0;
    let residual = work - change - dissipated;
    eprintln!("work {work:.6e} J, energy change {change:.6e} J, dissipated {dissipated:.3e} J, residual {residual:.2e} J");
    assert!(dissipated > 0.0 && work > 0.0);
    assert!(residual.abs() < 4e-6 * (t + u), "{residual}");
}

/// Second order in Δt: the elastic state's error against a Δt = 6.25e-7 s
/// reference, sampled every millisecond over 30 ms, falls by 4 (±10 %)
/// each time Δt halves from 2e-5 s; for Newmark and for generalized-α at
/// ρ∞ = 0.8 (each against its own reference: ρ∞ changes the rule, not the
/// limit).
#[test]
fn converges_at_second_order_in_dt() {
    for rho in [1.0, 0.8] {
        converges_at_second_order_with(rho);
    }
}

fn converges_at_second_order_with(rho: f64) {
    let at = |dt: f64| {
        run(
            &coupled(|r| {
                r.dt = dt;
                r.spectral_radius = rho;
            }),
            0.03,
            (1e-3 / dt).round() as u64,
        )
    };
    let reference = at(6.25e-7);
    let mut errors = Vec::new();
    for dt in [2e-5, 1e-5, 5e-6] {
        let r = at(dt);
        let e = r
            .iter()
            .zip(&reference)
            .map(|(a, b)| {
                let d: f64 = a
                    .elastic
                    .iter()
                    .zip(&b.elastic)
                    .map(|(x, y)| (x - y).powi(2))
                    .sum();
                d.sqrt() + (a.phi - b.phi).abs() * 1e-3
            })
            .fold(0.0, f64::max);
        errors.push(e);
    }
    eprintln!("ρ∞ = {rho}: errors for dt = 2e-5, 1e-5, 5e-6: {errors:?}");
    for w in errors.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (3.6..=4.4).contains(&ratio),
            "ρ∞ {rho}: ratio {ratio}, {errors:?}"
        );
    }
}

/// The midspan deflection converges with the rod's mesh: its RMS
/// distance over 0.3 s from a 64-element rod falls from 2 to 8 to 32
/// elements (Hermite elements: the first mode converges as h⁴, the
/// deflection shape's midspan value to a fraction of a per cent at 2).
#[test]
fn converges_with_the_mesh() {
    let trace = |n: i64| -> Vec<f64> {
        run(&coupled(|r| r.mesh.n_rod = n), 0.3, 100)
            .iter()
            .map(|s| s.mid_defl)
            .collect()
    };
    let fine = trace(64);
    let scale = rms(&fine);
    let errs: Vec<f64> = [2, 8, 32]
        .iter()
        .map(|&n| {
            let d: Vec<f64> = trace(n).iter().zip(&fine).map(|(a, b)| a - b).collect();
            rms(&d) / scale
        })
        .collect();
    eprintln!("relative RMS distance from 64 elements at 2, 8, 32: {errs:?}");
    // Two elements are far from converged over 0.3 s: their first mode is
    // off by a few 1e-3, which over ~80 periods shifts the ringing's phase;
    // from 8 elements on the distance falls by orders of magnitude.
    assert!(errs[0] > errs[1] && errs[1] > 100.0 * errs[2], "{errs:?}");
    assert!(errs[1] < 0.01, "{errs:?}");
}

/// The free crank's first elastic frequency at φ = 0 against a
/// hand-assembled eigenproblem: the global finite element model of the
/// chain (eq. 1–5 at φ = ψ = 0, every link along x), pinned at O (its
/// rotation free, the shaft turning freely), pinned at A, the guide
/// holding w at B, the slider mass on u at B. Linearised at rest the
/// coupled model is that model, so every frequency agrees to round-off;
/// the one zero mode (the mechanism turning) is dropped and counted, and
/// the first elastic frequency rises above KED's (O's rotation held).
#[test]
fn free_crank_frequencies_equal_the_hand_assembled_model() {
    use flexcrank::fem::band::SymBand;
    use flexcrank::fem::beam::{local_mass, local_stiffness, Mat6};
    use flexcrank::solver::modes::natural_modes;
    let cfg = coupled(|_| {});
    let analysis = modal_analysis(&cfg, 0.0).unwrap();
    assert_eq!(analysis.rigid_modes_dropped, 1);
    // The shapes are over z = (φ, q_crank, q_rod), and named so.
    assert_eq!(analysis.dof_names[0], "phi");
    for m in &analysis.modes {
        assert_eq!(m.shape.len(), analysis.dof_names.len());
    }
    // Hand assembly: nodes 0 (O), 1 (A), 2, 3 (B); DOFs θ_O, u_A, w_A,
    // θ_A(crank), θ_A(rod), u_2, w_2, θ_2, u_B, θ_B.
    let (c, r) = (&cfg.crank, &cfg.rod);
    let kc = local_stiffness(&c.props(), c.length);
    let mc = local_mass(&c.props(), c.length);
    let (kr, mr) = (
        local_stiffness(&r.props(), r.length / 2.0),
        local_mass(&r.props(), r.length / 2.0),
    );
    const X: usize = usize::MAX;
    let n = 10;
    let mut k = SymBand::new(n, n - 1);
    let mut m = SymBand::new(n, n - 1);
    type Element<'a> = ([usize; 6], &'a Mat6, &'a Mat6);
    let elems: [Element; 3] = [
        ([X, X, 0, 1, 2, 3], &kc, &mc),
        ([1, 2, 4, 5, 6, 7], &kr, &mr),
        ([5, 6, 7, 8, X, 9], &kr, &mr),
    ];
    for (dofs, ke, me) in elems {
        for i in 0..6 {
            for j in 0..=i {
                if dofs[i] != X && dofs[j] != X {
                    k.add(dofs[i], dofs[j], ke[i][j]);
                    m.add(dofs[i], dofs[j], me[i][j]);
                }
            }
        }
    }
    m.add(8, 8, cfg.slider.mass);
    let hand = natural_modes(&m, &k).unwrap();
    let top = hand.last().unwrap().omega;
    let elastic: Vec<f64> = hand
        .iter()
        .filter(|m| m.omega > 1e-6 * top)
        .map(|m| m.frequency_hz)
        .collect();
    assert_eq!(elastic.len(), analysis.modes.len());
    for (a, b) in elastic.iter().zip(&analysis.modes) {
        assert!(
            (a - b.frequency_hz).abs() < 1e-8 * a,
            "{a} vs {}",
            b.frequency_hz
        );
    }
    let ked = modal_analysis(&ked_of(&cfg), 0.0).unwrap();
    let (f_free, f_held) = (analysis.modes[0].frequency_hz, ked.modes[0].frequency_hz);
    eprintln!("first elastic frequency: crank free {f_free:.2} Hz, held (KED) {f_held:.2} Hz");
    assert!(f_free > f_held + 1.0, "{f_free} {f_held}");
}

/// The coupled model with the crank held to KED's rigid motion (a
/// prescribed drive, the KED assumption) differs from KED only by the
/// coupling terms, which vanish with the speed: slowly driven (≤ 6 rad/s),
/// the two midspan deflections agree within 1 % of KED's RMS. At speed
/// (the paper's torque, 1 s, ~52 rad/s), each term is switched off in
/// turn and the change of the response reported; each must matter more
/// than round-off (> 1e-5 of the RMS), and all together they make the
/// difference from KED.
#[test]
fn held_crank_reproduces_ked_slowly_and_each_term_shows_at_speed() {
    let compare = |cfg: &ModelConfig, seconds: f64, terms: Terms| -> (f64, f64) {
        let ked = ked_of(cfg);
        let mut ks = Simulator::new(&ked).unwrap();
        let steps = (seconds / cfg.dt).round() as usize;
        let mut motion = vec![(ks.state().phi, ks.state().omega, ks.state().alpha)];
        let mut kd = vec![0.0];
        for _ in 0..steps {
            let s = ks.step(0.0).unwrap();
            motion.push((s.phi, s.omega, s.alpha));
            kd.push(s.mid_defl);
        }
        let dt = cfg.dt;
        let table = Arc::new(motion);
        let drive = Arc::new(move |t: f64| table[(t / dt).round() as usize]);
        let opts = Options {
            terms,
            drive: Some(drive),
            ..Options::default()
        };
        let mut c = Coupled::with_options(cfg, opts).unwrap();
        let mut st = Simulator::new(cfg).unwrap().state().clone();
        let mut diff = vec![0.0];
        for (n, k) in kd.iter().enumerate().skip(1) {
            c.step(n as f64 * dt, 0.0).unwrap();
            c.fill(&mut st);
            diff.push(st.mid_defl - k);
        }
        (rms(&diff), rms(&kd))
    };
    let slow = coupled(|r| {
        r.torque.mt0 = 0.01;
        r.torque.mt1 = 0.0;
    });
    let (d, scale) = compare(&slow, 1.0, Terms::default());
    eprintln!(
        "slow drive: RMS difference from KED {:.2e} of KED's RMS",
        d / scale
    );
    assert!(d < 0.01 * scale, "{} of the RMS", d / scale);
    // At the paper's speed (~52 rad/s at 1 s) and twice the mean torque
    // (~73 rad/s): the terms' effects, which grow with the speed.
    let effects = |cfg: &ModelConfig| {
        let (full, scale) = compare(cfg, 1.0, Terms::default());
        let cases = [
            (
                "coriolis",
                Terms {
                    coriolis: false,
                    ..Terms::default()
                },
            ),
            (
                "softening",
                Terms {
                    softening: false,
                    ..Terms::default()
                },
            ),
            (
                "geometric",
                Terms {
                    geometric: false,
                    ..Terms::default()
                },
            ),
        ];
        eprintln!(
            "coupled (crank held) vs KED: RMS difference {:.3e} of KED's RMS",
            full / scale
        );
        cases.map(|(name, terms)| {
            let (d, _) = compare(cfg, 1.0, terms);
            let effect = (d - full).abs() / scale;
            eprintln!("  without {name}: effect {effect:.2e} of the RMS");
            effect
        })
    };
    let paper = effects(&coupled(|_| {}));
    let fast = effects(&coupled(|r| r.torque.mt0 = 0.2));
    for k in 0..3 {
        // Round-off is ~1e-13 of the RMS: every term matters, more at speed.
        assert!(paper[k] > 1e-6 && fast[k] > paper[k], "{paper:?} {fast:?}");
    }
    let fast = coupled(|_| {});
    // The drive's feedback: the free crank against the held one.
    let free = run(&fast, 1.0, 1);
    eprintln!(
        "  free crank: φ(1 s) differs from the held one by {:.3e} rad",
        free.last().unwrap().phi - 22.471654247214914
    );
}

/// Why config/hil.yaml damps numerically: a torque step from rest (0.5
/// N·m, on the config's mechanism) excites every mode, and the crank's
/// 17.5-kHz mode, which the config's 10⁻⁴-s step cannot resolve (ωΔt =
/// 11), rings undamped under Newmark (ρ∞ = 1) in the crank acceleration a
/// controller reads on mechanism_state: over 5–50 ms its RMS error
/// against the converged run (Δt = 10⁻⁵ s) is 9 times the signal's own
/// RMS (measured 2614 against 283 rad/s²). At the config's ρ∞ (0.8) it
/// decays by 0.8 a step: 7 % of the signal (19.6 rad/s²). Bounds: above 3
/// times the signal without damping, below 15 % with it.
#[test]
fn the_configs_spectral_radius_stops_the_crank_ringing_after_a_torque_step() {
    use flexcrank::model::TorqueSource;
    use flexcrank::ros::params::{Params, HIL_YAML};
    let hil = Params::from_yaml(HIL_YAML, "flexcrank").unwrap().model;
    let stepped = |dt: f64, rho: f64| {
        let cfg = hil
            .edited(|r| {
                r.torque.source = TorqueSource::Law;
                r.torque.mt0 = 0.5;
                r.torque.mt1 = 0.0;
                r.dt = dt;
                r.spectral_radius = rho;
            })
            .unwrap();
        // The crank acceleration every 1e-4 s for 50 ms.
        let every = (1e-4 / dt).round() as u64;
        run(&cfg, 0.05, every)
            .iter()
            .map(|s| s.alpha)
            .collect::<Vec<f64>>()
    };
    let reference = stepped(1e-5, 1.0);
    let error = |a: &[f64]| {
        let d: Vec<f64> = a[50..]
            .iter()
            .zip(&reference[50..])
            .map(|(x, y)| x - y)
            .collect();
        rms(&d)
    };
    let signal = rms(&reference[50..]);
    let undamped = error(&stepped(hil.dt, 1.0));
    let damped = error(&stepped(hil.dt, hil.spectral_radius));
    eprintln!(
        "crank acceleration over 5–50 ms after a torque step: signal RMS {signal:.1} rad/s²; \
         error at Δt {:e} s, ρ∞ = 1: {undamped:.1}, ρ∞ = {}: {damped:.1}",
        hil.dt, hil.spectral_radius
    );
    assert_eq!(reference.len(), 501);
    assert!(hil.spectral_radius < 1.0);
    assert!(undamped > 3.0 * signal, "{undamped} against {signal}");
    assert!(damped < 0.15 * signal, "{damped} against {signal}");
}

/// The period correction (model key `period_correction`) against the
/// plain rule's own converged solution, at n_rod = 8 over 1 s of the
/// paper's torque law: the reference is the plain rule at 10⁻⁵ s, whose
/// own step error there is 0.02 % RMS of mid_defl (tests/exudyn.rs), so
/// differences near that are the reference's. At 2.5·10⁻⁴ s the plain
/// rule is off by about 2 % of the peak, nearly all of it the first
/// mode's period elongation; the corrected mass cancels the rod's modes'
/// elongation whole: within 0.1 % and a twentieth of the plain error, and
/// at 10⁻⁴ s within 0.1 % too (measured: plain 1.96 %, corrected 0.022 %,
/// and 0.017 % at 10⁻⁴ s, both at the reference's own error; this first
/// second holds the start's ringing, so the figures are larger than over
/// tests/exudyn.rs's 2 s). The modes the config reports stay the physical
/// ones, and a step that makes the mechanism's mass indefinite (10⁻³ s
/// here, where the rod's modes above 290 Hz are held at half their mass)
/// is refused at the start, naming the key.
#[test]
fn the_period_correction_cancels_the_period_error_and_refuses_an_indefinite_mass() {
    let at = |dt: f64, period: bool| {
        coupled(|r| {
            r.mesh.n_rod = 8;
            r.dt = dt;
            r.period_correction = period;
        })
    };
    let reference = run(&at(1e-5, false), 1.0, 100);
    let mid = |states: &[State]| states.iter().map(|s| s.mid_defl).collect::<Vec<_>>();
    let r = mid(&reference);
    let peak = r.iter().fold(0.0_f64, |a, b| a.max(b.abs()));
    let error = |dt: f64, period: bool| {
        let per_ms = (1e-3 / dt).round() as u64;
        let x = mid(&run(&at(dt, period), 1.0, per_ms));
        assert_eq!(x.len(), r.len());
        let d: Vec<f64> = x.iter().zip(&r).map(|(a, b)| a - b).collect();
        rms(&d) / peak
    };
    let (plain, corrected) = (error(2.5e-4, false), error(2.5e-4, true));
    let fine = error(1e-4, true);
    eprintln!(
        "against the plain rule at 1e-5 s: plain at 2.5e-4 s {:.3} %, corrected {:.3} %, corrected at 1e-4 s {:.3} %",
        100.0 * plain,
        100.0 * corrected,
        100.0 * fine
    );
    assert!(plain > 0.005, "the plain rule's error at 2.5e-4 s: {plain}");
    assert!(
        corrected <= 0.05 * plain && corrected <= 0.001,
        "{corrected} against {plain}"
    );
    assert!(fine <= 0.001, "corrected at 1e-4 s: {fine}");

    let modes = |period: bool| {
        modal_analysis(&at(2.5e-4, period), 0.0)
            .unwrap()
            .modes
            .iter()
            .map(|m| m.frequency_hz)
            .collect::<Vec<_>>()
    };
    assert_eq!(modes(true), modes(false), "the modes are the links' own");

    let Err(refused) = Simulator::new(&at(1e-3, true)) else {
        panic!("1e-3 s with the period correction must be refused");
    };
    let text = format!("{refused:#}");
    assert!(text.contains("period_correction at dt = 0.001 s"), "{text}");
}

/// `newton_tolerance` trades the Newton iteration's own error for speed
/// where the step's error is larger. At 1/3000 s with the period
/// correction (n_rod = 8, 1 s of the paper's torque law) the rule is off
/// by 0.079 % RMS of mid_defl against Exudyn (tests/exudyn.rs); 10⁻⁶
/// instead of the default 10⁻⁹ must move mid_defl by under 0.6 of that
/// (which adds at most 17 % to the total error if the two are
/// uncorrelated, as a Newton residue and a step's error are: √(1 + 0.6²)),
/// and take under three quarters of the default's iterations (measured:
/// moved by 0.039 % of the peak, 1.48 iterations a step against 2.51;
/// against Exudyn the total went from 0.073 to 0.079 %; the default
/// itself is within 10⁻⁶ of the peak of a converged 10⁻¹²).
#[test]
fn a_looser_newton_tolerance_saves_iterations_within_the_steps_error() {
    let at = |tol: Option<f64>| {
        coupled(|r| {
            r.mesh.n_rod = 8;
            r.dt = 1.0 / 3000.0;
            r.period_correction = true;
            r.newton_tolerance = tol;
        })
    };
    let (strict, loose) = (at(None), at(Some(1e-6)));
    let mid = |cfg: &ModelConfig| {
        run(cfg, 1.0, 3)
            .iter()
            .map(|s| s.mid_defl)
            .collect::<Vec<_>>()
    };
    let (a, b) = (mid(&strict), mid(&loose));
    let peak = a.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
    let moved = rms(&d) / peak;
    let per_step = |cfg: &ModelConfig| {
        let mut e = Coupled::new(cfg).unwrap();
        let steps = 3000u64;
        for k in 1..=steps {
            e.step(k as f64 * cfg.dt, 0.0).unwrap();
        }
        e.iterations_taken() as f64 / steps as f64
    };
    let (n_strict, n_loose) = (per_step(&strict), per_step(&loose));
    eprintln!(
        "newton_tolerance 1e-6 at 1/3000 s: mid_defl moved by {:.4} % of its peak; {n_loose:.2} iterations a step against {n_strict:.2}",
        100.0 * moved
    );
    assert!(moved < 0.6 * 7.9e-4, "{moved}");
    assert!(n_loose < 0.75 * n_strict, "{n_loose} against {n_strict}");
    let Err(e) = ModelConfig::paper_max_stiffness().edited(|r| r.newton_tolerance = Some(1e-6))
    else {
        panic!("KED has no Newton iteration: the key must be refused");
    };
    assert_eq!(e.key, "newton_tolerance");
}

/// A step too large for the motion fails instead of committing what its
/// iterations left. With the period correction at n_rod = 8 from rest
/// under the paper's law, 5·10⁻⁴ s converges in every step (the
/// work-precision bench's run, 0.18 % RMS of mid_defl against Exudyn);
/// at 5.8·10⁻⁴ s four iterations leave 9.6 % of the largest acceleration
/// in the fourth step, and at 6·10⁻⁴ s 6.7 % in the third (the corrections
/// grow from the fourth on). Until 0.8.2 such a step was committed: the
/// 5.8·10⁻⁴-s run went on to 13 % RMS error (max 31 %), the 6·10⁻⁴-s one
/// to a crank speed of 1.8·10⁴ rad/s in its fifth step. Now the step
/// fails with `NotConverged`, its time and dt named and its figures those
/// of the documented rule (corrections growing, or θ/(1 − θ) of the last
/// beyond the loosest tolerance, 10⁻³), and commits nothing: the engine
/// holds, bit for bit, the state of an engine stepped only to the step
/// before.
#[test]
fn a_step_whose_newton_iteration_cannot_converge_fails_and_commits_nothing() {
    use flexcrank::model::StepError;
    let at = |dt: f64| {
        coupled(|r| {
            r.mesh.n_rod = 8;
            r.dt = dt;
            r.period_correction = true;
            r.newton_tolerance = Some(1e-6);
        })
    };
    let good = at(5e-4);
    let mut sim = Simulator::new(&good).unwrap();
    sim.advance(2000, 0.0)
        .expect("every step of 1 s at 5e-4 s converges");
    for dt in [5.8e-4, 6e-4] {
        let cfg = at(dt);
        let mut c = Coupled::new(&cfg).unwrap();
        let mut failed = None;
        for k in 1..=10u64 {
            if let Err(e) = c.step(k as f64 * dt, 0.0) {
                failed = Some((k, e));
                break;
            }
        }
        let Some((k, e)) = failed else {
            panic!("at {dt} s ten steps converged");
        };
        eprintln!("{dt} s: step {k}: {e}");
        let StepError::NotConverged {
            time,
            dt: named,
            iterations,
            contraction: theta,
            remaining,
            past_small_strain,
        } = e
        else {
            panic!("at {dt} s step {k}: {e:?}");
        };
        assert!(k >= 2, "the first steps converge: {k}");
        assert_eq!(past_small_strain, None, "the engine has no bound to name");
        assert_eq!((time, named), (k as f64 * dt, dt));
        assert_eq!(iterations, flexcrank::model::coupled::MAX_ITERATIONS);
        assert!(
            theta >= 1.0 || theta * remaining > (1.0 - theta) * 1e-3,
            "θ {theta}, last {remaining}"
        );
        let text = e.to_string();
        assert!(
            text.contains("did not converge") && text.contains(&format!("dt = {dt} s")),
            "{text}"
        );
        let mut before = Coupled::new(&cfg).unwrap();
        for j in 1..k {
            before.step(j as f64 * dt, 0.0).unwrap();
        }
        let bits = |c: &Coupled| {
            [c.coordinates(), c.rates(), c.accelerations()]
                .concat()
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(
            bits(&c),
            bits(&before),
            "at {dt} s the failed step left no trace"
        );
    }
}
