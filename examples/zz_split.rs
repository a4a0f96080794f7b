use flexcrank::model::ked::KedModel;
use flexcrank::model::ModelConfig;
use flexcrank::solver::rigid::rk4_step;
use std::hint::black_box;
fn main() {
    let cfg = ModelConfig::paper_max_stiffness();
    let model = KedModel::new(&cfg);
    let mech = model.mechanism();
    let dt = 1e-5;
    let n = 1_000_000;
    for _ in 0..3 {
        let (mut phi, mut omega) = (0.0f64, 0.0f64);
        let mut mo = model.motion(phi, omega, 0.0);
        let t0 = std::time::Instant::now();
        for _ in 0..n {
            let k1 = mo.alpha;
            let base = mo.pose;
            (phi, omega) = rk4_step(phi, omega, k1, dt, |p, w| {
                let pose = mech.pose_near(&base, p);
                mech.acceleration(&pose, w, model.force(&pose, w, 0.0))
            });
            mo = model.motion(phi, omega, 0.0);
            black_box(&mo);
        }
        println!(
            "rigid step: {:.1} ns  (phi {phi})",
            t0.elapsed().as_secs_f64() / n as f64 * 1e9
        );
    }
}
