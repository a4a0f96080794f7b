//! The rigid-body motion of the simulator against theory.

use flexcrank::fem::beam::{local_mass, mat6_mul_vec};
use flexcrank::model::ked::KedModel;
use flexcrank::{ModelConfig, Simulator, TorqueSource};

/// Work of the torque law equals the kinetic energy gained: with no friction
/// and no gravity, W = ∫M_t dφ = M_t0 φ + M_t1 (1 − cos φ) must equal
/// ½ J(φ) φ̇² to 1e-8 over 2 s (RK4 at Δt = 1e-5 s errs ~1e-14 per step).
#[test]
fn work_of_the_torque_equals_the_kinetic_energy() {
    for cfg in [ModelConfig::paper_max_stiffness(), offset_config()] {
        let mut sim = Simulator::new(&cfg).unwrap();
        let steps = (2.0 / cfg.dt).round() as u64;
        let mech = *KedModel::new(&cfg).mechanism();
        let mut worst: f64 = 0.0;
        for n in 1..=steps {
            let s = sim.step(0.0).unwrap();
            if n.is_multiple_of(10_000) {
                let w = cfg.torque.mt0 * s.phi + cfg.torque.mt1 * (1.0 - s.phi.cos());
                let t = mech.kinetic_energy(s.phi, s.omega);
                worst = worst.max((w - t).abs() / w);
            }
        }
        let s = sim.state();
        assert!(s.omega > 50.0, "the crank should be running fast by 2 s");
        assert!(worst < 1e-8, "relative energy error {worst}");
    }
}

fn offset_config() -> ModelConfig {
    ModelConfig::paper_max_stiffness()
        .edited(|r| r.slider.offset = 0.04)
        .unwrap()
}

/// A constant command torque with the law switched off: the crank starts
/// as J(0) φ̈ = M (φ̇ = 0), and the command is reported as applied.
#[test]
fn command_torque_drives_the_crank() {
    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| r.torque.source = TorqueSource::Command)
        .unwrap();
    let mut sim = Simulator::new(&cfg).unwrap();
    let s = sim.step(0.5).unwrap().clone();
    let model = KedModel::new(&cfg);
    let mech = model.mechanism();
    let (j0, _) = mech.inertia(&mech.pose(0.0));
    assert!((s.alpha - 0.5 / j0).abs() < 1e-3 * 0.5 / j0);
    assert_eq!(s.torque, 0.5);
    assert_eq!(s.torque_command, 0.5);
    // Law-only ignores commands.
    let mut law = Simulator::new(&ModelConfig::paper_max_stiffness()).unwrap();
    let s = law.step(123.0).unwrap();
    assert_eq!(s.torque_command, 0.0);
}

/// J(φ) against the kinetic energy of the finite element model in a rigid
/// motion: ½ v₀ᵀ M_e v₀ summed over the elements (consistent mass, eq. 5)
/// plus ½ m_s ẋ_B². The Hermite shape functions reproduce the rigid
/// (linear) velocity field exactly, so the two must agree to round-off,
/// for any mesh.
#[test]
fn generalized_inertia_equals_the_fe_kinetic_energy() {
    for (n_crank, n_rod) in [(1, 2), (3, 8)] {
        let cfg = ModelConfig::paper_min_stiffness()
            .edited(|r| {
                r.mesh.n_crank = n_crank as i64;
                r.mesh.n_rod = n_rod as i64;
                r.slider.offset = 0.03;
            })
            .unwrap();
        let model = KedModel::new(&cfg);
        let mech = model.mechanism();
        for phi in [0.0f64, 0.7, 2.0, 3.5, 5.9] {
            let omega = 1.0;
            let mo = mech.motion(mech.pose(phi), omega, 0.0);
            let p = mo.pose;
            let mut t = 0.0;
            // Element-frame rigid nodal velocities: crank v(s) = s φ̇ n.
            let hc = cfg.crank.length / n_crank as f64;
            let mc = local_mass(&cfg.crank.props(), hc);
            for e in 0..n_crank {
                let (s1, s2) = (hc * e as f64, hc * (e + 1) as f64);
                let v = [0.0, s1 * omega, omega, 0.0, s2 * omega, omega];
                t += 0.5 * dot(&v, &mat6_mul_vec(&mc, &v));
            }
            // Rod: v(s) = v_A + s ψ̇ n_r, v_A = r φ̇ n_c.
            let (vax, vay) = (
                -cfg.crank.length * p.sin_phi * omega,
                cfg.crank.length * p.cos_phi * omega,
            );
            let along = vax * p.cos_psi + vay * p.sin_psi;
            let across = -vax * p.sin_psi + vay * p.cos_psi;
            let hr = cfg.rod.length / n_rod as f64;
            let mr = local_mass(&cfg.rod.props(), hr);
            for e in 0..n_rod {
                let (s1, s2) = (hr * e as f64, hr * (e + 1) as f64);
                let w = mo.psi_dot;
                let v = [along, across + s1 * w, w, along, across + s2 * w, w];
                t += 0.5 * dot(&v, &mat6_mul_vec(&mr, &v));
            }
            t += 0.5 * cfg.slider.mass * mo.xb_dot * mo.xb_dot;
            let (j, _) = mech.inertia(&p);
            assert!(
                (t - 0.5 * j).abs() < 1e-12 * j,
                "phi {phi}: FE {t} vs ½J {}",
                0.5 * j
            );
        }
    }
}

fn dot(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Same inputs, bit-identical outputs.
#[test]
fn advance_is_repeated_steps_bit_for_bit() {
    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| r.torque.source = TorqueSource::LawPlusCommand)
        .unwrap();
    let mut one = Simulator::new(&cfg).unwrap();
    let mut many = Simulator::new(&cfg).unwrap();
    for tick in 0..30u32 {
        let cmd = 0.01 * f64::from(tick % 5);
        for _ in 0..100 {
            one.step(cmd).unwrap();
        }
        let s = many.advance(100, cmd).unwrap();
        // The whole output state, not a sample of it (PartialEq on every
        // field; -0.0 == 0.0 aside, no rounding can hide in ==).
        assert_eq!(s, one.state(), "tick {tick}");
    }
    assert_eq!(many.counters().steps, 3000);
    // A failing step stops the run; the state is the last good one.
    let before = many.state().clone();
    assert!(many.advance(10, f64::NAN).is_err());
    assert_eq!(many.state(), &before);
    assert!(many.advance(0, 0.0).is_ok());
    assert_eq!(many.state(), &before);
}

#[test]
fn simulation_is_deterministic() {
    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| r.torque.source = TorqueSource::LawPlusCommand)
        .unwrap();
    let run = || {
        let mut sim = Simulator::new(&cfg).unwrap();
        for n in 0..5000 {
            sim.step((n as f64 * 0.01).sin() * 0.05).unwrap();
        }
        sim.state().clone()
    };
    let (a, b) = (run(), run());
    assert_eq!(a.phi.to_bits(), b.phi.to_bits());
    assert_eq!(a.mid_defl.to_bits(), b.mid_defl.to_bits());
    for (x, y) in a.elastic.iter().zip(&b.elastic) {
        assert_eq!(x.to_bits(), y.to_bits());
    }
    // And reset really returns to the start.
    let mut sim = Simulator::new(&cfg).unwrap();
    let first = sim.step(0.01).unwrap().clone();
    for _ in 0..100 {
        sim.step(0.02).unwrap();
    }
    sim.reset().unwrap();
    assert_eq!(sim.state().step, 0);
    assert_eq!(sim.step(0.01).unwrap(), &first);
}

/// Bad torque is refused and the state is kept.
#[test]
fn non_finite_torque_is_refused_without_changing_state() {
    let cfg = ModelConfig::paper_max_stiffness()
        .edited(|r| r.torque.source = TorqueSource::Command)
        .unwrap();
    let mut sim = Simulator::new(&cfg).unwrap();
    sim.step(0.1).unwrap();
    let before = sim.state().clone();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let err = sim.step(bad).unwrap_err();
        assert!(err.to_string().contains("not a finite number"), "{err}");
    }
    assert_eq!(sim.state(), &before);
    assert_eq!(sim.counters().failures, 3);
    // A torque so large the speed overflows is reported, not turned into NaN.
    let mut sim = Simulator::new(&cfg).unwrap();
    let err = (0..10).find_map(|_| sim.step(1e305).err());
    assert!(err.is_some(), "an overflowing run must fail");
    for v in sim
        .state()
        .elastic
        .iter()
        .chain([&sim.state().phi, &sim.state().omega])
    {
        assert!(v.is_finite());
    }
}
