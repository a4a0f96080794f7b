//! The coupled model's state and its time step.
//!
//! Newmark's average-acceleration rule (γ = ½, β_N = ¼) on z:
//!
//!   zₙ₊₁ = z̃ + β_NΔt² z̈ₙ₊₁,  z̃ = zₙ + Δt żₙ + (½ − β_N)Δt² z̈ₙ,
//!   żₙ₊₁ = ż̃ + γΔt z̈ₙ₊₁,     ż̃ = żₙ + (1 − γ)Δt z̈ₙ,
//!
//! with z̈ₙ₊₁ the root of res(zₙ₊₁, żₙ₊₁, z̈ₙ₊₁) = 0 (`residual`), found
//! by Newton's corrections (`newton`) from the start of `ringing`, and
//! stopped by the rule of the module documentation. A committed state is
//! finite and closes the guide. The start is consistent: z̈₀ solves
//! M̂ z̈₀ = −res(z₀, ż₀, 0).

use nalgebra::{DMatrix, DVector};

use super::body::{Body, Forces, Frame, HELD};
use super::hub::{Angle, Hub};
use super::residual::Which;
use super::ringing::{Ringing, ORDER};
use super::{Coupled, Options, Part, NOT_CONVERGED, THETA_AGE};
use crate::fem::band::NotPositiveDefinite;
use crate::fem::mesh::Link;
use crate::model::state::{NodeDeflection, NodeInfo, State};
use crate::model::{Formulation, ModelConfig, Probe, StartError, StepError};
use crate::solver::newmark::StepFailure;

impl Coupled {
    /// The coupled model of a checked config, at its initial state.
    ///
    /// # Errors
    /// [`StartError`] if a link's matrix is not positive definite.
    pub fn new(config: &ModelConfig) -> Result<Self, StartError> {
        let mut options = Options::default();
        if let Some(t) = config.newton_tolerance() {
            options.tolerance = t;
        }
        Self::with_options(config, options)
    }

    /// As [`Coupled::new`], with other [`Options`].
    ///
    /// # Errors
    /// As [`Coupled::new`].
    pub fn with_options(config: &ModelConfig, options: Options) -> Result<Self, StartError> {
        let scheme = config.scheme();
        let damping = config.rayleigh();
        let dt = config.dt;
        // z̈ₙ₊₁'s gains in zₙ₊₁, żₙ₊₁: β_NΔt², γΔt (generalized-α: β′Δt², γ′Δt).
        let (bx, gv) = scheme.gains(dt);
        let cm = 1.0 + gv * damping.alpha;
        let ck = gv * damping.beta + bx;
        let (nc, nr) = (config.n_crank(), config.n_rod());
        let crank_body = Body::new(
            config.crank.length,
            &config.crank.props(),
            nc,
            Frame::Clamped,
            0.0,
        );
        let rod_body = Body::new(
            config.rod.length,
            &config.rod.props(),
            nr,
            Frame::Chord,
            config.slider.mass,
        );
        let (n_c, n_r) = (crank_body.n, rod_body.n);
        // The period-correcting mass of each link, where asked for.
        let correction = |b: &Body| -> Result<Option<Vec<f64>>, StartError> {
            if !config.period_correction() {
                return Ok(None);
            }
            // Bending only (v, θ): the link frame decouples it from the axial
            // part, which with the slider's mass on p_B takes the
            // mechanism's rigid motion through the guide; corrected too,
            // that made the run diverge within 0.1 s at 10⁻⁴ s. The axial
            // modes (the slider on the rod, 1.9 kHz; 34 kHz) are not what
            // the midspan deflection's error is made of.
            let (m, k) = b.dense_matrices();
            let bend: Vec<usize> = (0..b.n).filter(|&c| !b.slot[c].is_multiple_of(3)).collect();
            let pick = |a: &DMatrix<f64>| {
                DMatrix::from_fn(bend.len(), bend.len(), |i, j| a[(bend[i], bend[j])])
            };
            let sub = crate::solver::period::correction(&pick(&m), &pick(&k), dt).ok_or(
                StartError::Mass(NotPositiveDefinite {
                    row: 0,
                    pivot: f64::NAN,
                }),
            )?;
            let mut dm = vec![0.0; b.n * b.n];
            for (i, &ci) in bend.iter().enumerate() {
                for (j, &cj) in bend.iter().enumerate() {
                    dm[ci * b.n + cj] = sub[(i, j)];
                }
            }
            Ok(Some(dm))
        };
        // The rod only: the crank's frame is clamped at O, where its tip's
        // (v, θ) nearly are the crank's rotation, and there M′ < M turned
        // the whole mass indefinite at the start; and the crank's modes
        // (17.5 kHz and up) are resolved by no step a plant takes: there
        // is no period to correct. The rod's bending couples to the rigid
        // motion too, more weakly: `check_corrected_mass` checks the whole.
        let dm_r = correction(&rod_body)?;
        let sbar_c = crank_body.s.clone();
        let crank = Part::new(
            crank_body,
            1,
            |node, c| node == nc && c < 2,
            Frame::Clamped,
            (cm, ck),
            &[&sbar_c],
            None,
        )
        .map_err(StartError::Mass)?;
        let (sa, st, sr) = (
            rod_body.sbar_a.clone(),
            rod_body.sbar_t.clone(),
            rod_body.s.clone(),
        );
        let rod = Part::new(
            rod_body,
            1 + n_c,
            |node, c| node == nr && c == 0,
            Frame::Chord,
            (cm, ck),
            &[&sa, &st, &sr],
            dm_r,
        )
        .map_err(StartError::Mass)?;
        let hub_at = [0, crank.boundary[0], crank.boundary[1], rod.boundary[0]];
        let n = 1 + n_c + n_r;
        let (dof_names, node_info) = names(&crank.body, &rod.body, config);
        let zero = |k: usize| vec![0.0; k];
        let mut c = Coupled {
            r: config.crank.length,
            l: config.rod.length,
            e: config.slider.offset,
            law: config.applied_law(),
            load: config.load,
            damping,
            scheme,
            dt,
            options,
            fc: Forces::new(&crank.body),
            fr: Forces::new(&rod.body),
            crank,
            rod,
            hub_at,
            initial: (config.initial.angle, config.initial.speed),
            z: zero(n),
            zd: zero(n),
            zdd: zero(n),
            zdd_prev: zero(n),
            zdd_prev2: zero(n),
            zalg: zero(n),
            ringing: Ringing::new(n),
            zt: zero(n),
            zdt: zero(n),
            zn: zero(n),
            zdn: zero(n),
            zddn: zero(n),
            res: zero(n),
            dmq: zero(n),
            command: 0.0,
            time: 0.0,
            angle: Angle::default(),
            theta: 1.0,
            theta_age: 0,
            iterations_taken: 0,
            dof_names,
            node_info,
        };
        if !c.rod.dm_rows.is_empty() {
            c.check_corrected_mass()?;
        }
        c.reset()?;
        Ok(c)
    }

    /// The mechanism's mass with the period correction is positive
    /// definite at every crank angle of a turn (72 of them, the links at
    /// rest): M′ ≥ M/3 holds for the rod alone, but the rod's bending
    /// couples to the mechanism's rigid motion, and a large step can turn
    /// the whole indefinite. Leaves the state to be reset.
    /// Only the hub's rows and columns of the mass move with the angle
    /// (`refresh_hub_mass`): they are formed again at each.
    fn check_corrected_mass(&mut self) -> Result<(), StartError> {
        let mut m = None;
        for k in 0..72 {
            let phi = std::f64::consts::TAU * f64::from(k) / 72.0;
            self.z.fill(0.0);
            self.z[0] = phi;
            let formed = match &mut m {
                None => self.mass_matrix().map(|whole| m = Some(whole)),
                Some(m) => self.refresh_hub_mass(m),
            };
            let definite =
                formed.is_ok() && m.as_ref().is_some_and(|m| m.clone().cholesky().is_some());
            if !definite {
                return Err(StartError::PeriodCorrection { dt: self.dt, phi });
            }
        }
        Ok(())
    }

    /// Starts again from the configured crank state (or the drive's) with
    /// the elastic coordinates and rates `q`, `qd` (z's order without φ)
    /// instead of rest, at consistent accelerations: what a Floquet
    /// analysis perturbs. Allocates (a start, not a step).
    ///
    /// # Errors
    /// As [`Coupled::new`]; [`StartError::Shape`] if `q` or `qd` is not
    /// one value per elastic coordinate.
    pub fn start_at(&mut self, q: &[f64], qd: &[f64]) -> Result<(), StartError> {
        let m = self.z.len() - 1;
        if q.len() != m || qd.len() != m {
            return Err(StartError::Shape {
                expected: m,
                got: q.len().max(qd.len()),
            });
        }
        self.start(Some((q, qd)))
    }

    fn start(&mut self, elastic: Option<(&[f64], &[f64])>) -> Result<(), StartError> {
        let n = self.z.len();
        self.z.fill(0.0);
        self.zd.fill(0.0);
        self.zdd.fill(0.0);
        self.z[0] = self.initial.0;
        self.zd[0] = self.initial.1;
        if let Some((q, qd)) = elastic {
            self.z[1..].copy_from_slice(q);
            self.zd[1..].copy_from_slice(qd);
        }
        self.command = 0.0;
        self.time = 0.0;
        self.theta = 1.0;
        self.theta_age = 0;
        self.iterations_taken = 0;
        if let Some(drive) = &self.options.drive {
            let (p, w, _) = drive(0.0);
            self.z[0] = p;
            self.zd[0] = w;
        }
        // Consistent initial accelerations: M̂ z̈ = −res(z, ż, 0).
        let m = self.mass_matrix().map_err(|_| {
            StartError::Mass(NotPositiveDefinite {
                row: 0,
                pivot: f64::NAN,
            })
        })?;
        self.zdd.fill(0.0);
        self.residual(Which::Committed, 0.0).map_err(|_| {
            StartError::Mass(NotPositiveDefinite {
                row: 0,
                pivot: f64::NAN,
            })
        })?;
        let mut rhs = DVector::from_iterator(n, self.res.iter().map(|v| -v));
        let singular = StartError::Mass(NotPositiveDefinite { row: 0, pivot: 0.0 });
        match &self.options.drive {
            None => {
                let a = m.cholesky().ok_or(singular)?.solve(&rhs);
                self.zdd.copy_from_slice(a.as_slice());
            }
            Some(drive) => {
                // φ̈ imposed: the other accelerations from the rest of the
                // system, with the imposed one's inertia moved to the right.
                let a0 = drive(0.0).2;
                for i in 0..n {
                    rhs[i] -= m[(i, 0)] * a0;
                }
                let sub = m.view((1, 1), (n - 1, n - 1)).into_owned();
                let rest = DVector::from_iterator(n - 1, rhs.iter().skip(1).copied());
                let a = sub.cholesky().ok_or(singular)?.solve(&rest);
                self.zdd[0] = a0;
                self.zdd[1..].copy_from_slice(a.as_slice());
            }
        }
        // At the start, the extrapolation has one point: hold it.
        self.zdd_prev.copy_from_slice(&self.zdd);
        self.zdd_prev2.copy_from_slice(&self.zdd);
        self.zalg.copy_from_slice(&self.zdd);
        self.ringing.reset(&self.zdd);
        self.angle = Angle::new(self.z[0]);
        self.committed_hub().map_err(|_| {
            StartError::Mass(NotPositiveDefinite {
                row: 0,
                pivot: f64::NAN,
            })
        })?;
        Ok(())
    }

    /// Their accelerations.
    pub fn accelerations(&self) -> &[f64] {
        &self.zdd
    }

    /// Sets the most Newton iterations per step (≥ 1) and the tolerance
    /// (0: always `n`).
    pub fn set_newton(&mut self, n: usize, tolerance: f64) {
        self.options.iterations = n.max(1);
        self.options.tolerance = tolerance.max(0.0);
    }

    /// Newton iterations taken since the start (or the last reset).
    pub fn iterations_taken(&self) -> u64 {
        self.iterations_taken
    }

    /// The generalized coordinates z = (φ, q_crank, q_rod).
    pub fn coordinates(&self) -> &[f64] {
        &self.z
    }

    /// Their rates.
    pub fn rates(&self) -> &[f64] {
        &self.zd
    }
}

/// ‖v‖∞, NaN ignored (the step checks finiteness itself); four running
/// maxima, so that the comparisons do not wait on each other.
fn max_abs(v: &[f64]) -> f64 {
    let mut m = [0.0f64; 4];
    let mut chunks = v.chunks_exact(4);
    for c in &mut chunks {
        for (mi, x) in m.iter_mut().zip(c) {
            *mi = mi.max(x.abs());
        }
    }
    for x in chunks.remainder() {
        m[0] = m[0].max(x.abs());
    }
    m[0].max(m[1]).max(m[2].max(m[3]))
}

/// Names of the coordinates and the reported nodes.
fn names(crank: &Body, rod: &Body, config: &ModelConfig) -> (Vec<String>, Vec<NodeInfo>) {
    let nc = crank.elements;
    let mut names = Vec::new();
    let comp = ["p", "v", "theta"];
    for (node, _) in (0..=nc).enumerate() {
        for (c, name) in comp.iter().enumerate() {
            if crank.coord[3 * node + c] != HELD {
                let n = node + 1;
                names.push(if node == nc {
                    format!("{name}{n}_crank")
                } else {
                    format!("{name}{n}")
                });
            }
        }
    }
    for node in 0..=rod.elements {
        for (c, name) in comp.iter().enumerate() {
            if rod.coord[3 * node + c] != HELD {
                let n = nc + 1 + node;
                names.push(if node == 0 {
                    format!("{name}{n}_rod")
                } else {
                    format!("{name}{n}")
                });
            }
        }
    }
    let mut info = Vec::new();
    let (hc, hr) = (
        config.crank.length / nc as f64,
        config.rod.length / rod.elements as f64,
    );
    for k in 0..=nc {
        info.push(NodeInfo {
            link: Link::Crank,
            number: k + 1,
            s: hc * k as f64,
        });
    }
    for j in 0..=rod.elements {
        info.push(NodeInfo {
            link: Link::Rod,
            number: nc + 1 + j,
            s: hr * j as f64,
        });
    }
    (names, info)
}

impl Formulation for Coupled {
    fn reset(&mut self) -> Result<(), StartError> {
        self.start(None)
    }

    fn step(&mut self, time: f64, command: f64) -> Result<(), StepError> {
        let sc = self.scheme;
        let dt = self.dt;
        let p = sc.predictor(dt);
        let (bx, gv) = sc.gains(dt);
        let n = self.z.len();
        // The stopping rule's scale, max(‖z̈‖∞, 1), from the last step.
        let scale = max_abs(&self.zdd).max(1.0);
        let (most, tol) = (self.options.iterations.max(1), self.options.tolerance);
        // Where the extrapolation's last errors are far below what the
        // stopping rule accepts after one iteration (θ/(1 − θ)‖Δ‖ ≤ tol ×
        // scale, with 2 to spare for the next error's growth), the
        // recurrence cannot save an iteration: its fit is skipped. Smooth
        // motion is so, and a step then costs what the plain extrapolation
        // does.
        let theta = self.theta;
        let negligible = if tol > 0.0 && theta < 1.0 {
            (1.0 - theta) * tol * scale / (2.0 * theta)
        } else {
            0.0
        };
        {
            // Every slice n long: no bounds checks in the loop.
            let (z, zd, zdd, zp, zq) = (
                &self.z[..n],
                &self.zd[..n],
                &self.zdd[..n],
                &self.zdd_prev[..n],
                &self.zdd_prev2[..n],
            );
            let (zt, zdt, zddn) = (&mut self.zt[..n], &mut self.zdt[..n], &mut self.zddn[..n]);
            let alg = &self.zalg[..n];
            let c = self.ringing.learn(zdd, negligible);
            let ([h0, h1, h2, h3], last) = self.ringing.lags_and_last();
            let (h0, h1, h2, h3, last) = (&h0[..n], &h1[..n], &h2[..n], &h3[..n], &mut last[..n]);
            for i in 0..n {
                (zt[i], zdt[i]) = p.at(z[i], zd[i], zdd[i], alg[i]);
                // Newton starts from the accelerations extrapolated
                // quadratically from the last three steps, plus the
                // recurrence of that extrapolation's errors (see the
                // module documentation).
                let quadratic = 3.0 * (zdd[i] - zp[i]) + zq[i];
                last[i] = quadratic;
                zddn[i] = quadratic;
            }
            if c != [0.0; ORDER] {
                for i in 0..n {
                    zddn[i] += (c[0] * h0[i] + c[1] * h1[i]) + (c[2] * h2[i] + c[3] * h3[i]);
                }
            }
        }
        let drive = self.options.drive.as_ref().map(|d| d(time));
        let update = |s: &mut Self| {
            let (zt, zdt, zddn) = (&s.zt[..n], &s.zdt[..n], &s.zddn[..n]);
            let (zn, zdn) = (&mut s.zn[..n], &mut s.zdn[..n]);
            for i in 0..n {
                zn[i] = zt[i] + bx * zddn[i];
                zdn[i] = zdt[i] + gv * zddn[i];
            }
            if let Some((p, w, a)) = drive {
                (s.zn[0], s.zdn[0], s.zddn[0]) = (p, w, a);
            }
        };
        update(self);
        let fail = |failure| StepError::Elastic { time, failure };
        let closure = |_| StepError::RigidNonFinite {
            time,
            phi: f64::NAN,
            omega: f64::NAN,
        };
        // A measurement is due: take a second iteration whatever the first.
        let due = self.theta_age >= THETA_AGE;
        let mut last = f64::NAN;
        let (mut size, mut measured, mut converged) = (0.0, false, false);
        for k in 0..most {
            let hub = self.residual(Which::New, command).map_err(closure)?;
            self.correct(&hub)
                .map_err(|e| fail(StepFailure::NotPositiveDefinite(e)))?;
            for (a, d) in self.zddn.iter_mut().zip(&self.res) {
                *a += d;
            }
            size = max_abs(&self.res);
            update(self);
            self.iterations_taken += 1;
            if tol == 0.0 {
                continue;
            }
            if size == 0.0 {
                converged = true;
                break;
            }
            if k > 0 {
                self.theta = size / last;
                self.theta_age = 0;
                measured = true;
            }
            last = size;
            if k == 0 && due {
                continue;
            }
            // The corrections still to come sum to θ/(1 − θ) ‖Δ‖ at
            // contraction θ.
            let theta = self.theta;
            if theta < 1.0 && theta * size <= (1.0 - theta) * tol * scale {
                converged = true;
                break;
            }
        }
        // Used up: the same rule at the loosest tolerance a config may
        // set, where this step measured its contraction (a correction at
        // the step's own tolerance is converged whatever its ratio, which
        // is round-off's there).
        let theta = self.theta;
        if measured
            && !converged
            && size > tol * scale
            && (theta >= 1.0 || theta * size > (1.0 - theta) * NOT_CONVERGED * scale)
        {
            return Err(StepError::NotConverged {
                time,
                dt,
                iterations: most,
                contraction: theta,
                remaining: size / scale,
                past_small_strain: None,
            });
        }
        self.theta_age = self.theta_age.saturating_add(1);
        let mut finite = true;
        for v in [&self.zn, &self.zdn, &self.zddn] {
            finite &= v.iter().fold(true, |f, x| f & x.is_finite());
        }
        if !finite {
            if !(self.zn[0].is_finite() && self.zdn[0].is_finite()) {
                return Err(StepError::RigidNonFinite {
                    time,
                    phi: self.zn[0],
                    omega: self.zdn[0],
                });
            }
            let index = self.zn.iter().position(|v| !v.is_finite()).unwrap_or(0);
            return Err(fail(StepFailure::NonFinite { index }));
        }
        // The committed angle takes sin φ and cos φ from libm: the
        // iterates' angle addition starts from it, and a chain of additions
        // from step to step would let their rounding errors add up. The
        // guide must close at the new state; the rest of its hub is formed
        // only where an output needs it.
        let angle = Angle::new(self.zn[0]);
        let (xi, _) = self.xi(&self.zn, &self.zdn);
        Hub::closure(self.r, self.l, self.e, &xi, angle.sin, angle.cos).map_err(closure)?;
        sc.advance_algorithmic(&mut self.zalg, &self.zdd, &self.zddn);
        std::mem::swap(&mut self.z, &mut self.zn);
        std::mem::swap(&mut self.zd, &mut self.zdn);
        // zdd_prev2 ← zdd_prev ← zdd ← zddn, the old zdd_prev2 becoming
        // the work vector.
        std::mem::swap(&mut self.zdd_prev2, &mut self.zdd_prev);
        std::mem::swap(&mut self.zdd_prev, &mut self.zdd);
        std::mem::swap(&mut self.zdd, &mut self.zddn);
        self.angle = angle;
        self.command = command;
        self.time = time;
        Ok(())
    }

    fn fill(&self, s: &mut State) {
        // Every committed state closed (`step`, `reset`), and the hub is
        // formed from the same numbers by the same function: no default is
        // ever used.
        let hub = &self.committed_hub().unwrap_or_default();
        s.phi = self.z[0];
        s.omega = self.zd[0];
        s.alpha = self.zdd[0];
        s.psi = hub.spsi.atan2(hub.cpsi);
        s.psi_dot = hub.psid;
        s.slider_x = hub.xb;
        s.slider_v = hub.xbd;
        s.torque = self.torque(self.z[0], self.command);
        s.torque_command = self.command;
        s.elastic.copy_from_slice(&self.z[1..]);
        s.elastic_rate.copy_from_slice(&self.zd[1..]);
        s.rod_origin = hub.r;
        let mut out = s.nodes.iter_mut();
        for (part, (c, sn)) in [
            (&self.crank, (hub.cphi, hub.sphi)),
            (&self.rod, (hub.cpsi, hub.spsi)),
        ] {
            let b = &part.body;
            let q = part.coords(&self.z);
            for node in 0..=b.elements {
                let get = |k: usize| {
                    let ci = b.coord[3 * node + k];
                    if ci == HELD {
                        0.0
                    } else {
                        q[ci]
                    }
                };
                let (p, v) = (get(0), get(1));
                if let Some(o) = out.next() {
                    *o = NodeDeflection {
                        u: c * p - sn * v,
                        w: sn * p + c * v,
                        theta: get(2),
                        axial: p,
                        transverse: v,
                    };
                }
            }
        }
        s.mid_defl = self.probe().mid_defl;
    }

    fn probe(&self) -> Probe {
        // The chord frame: the midspan node's transverse coordinate is
        // its deflection from the chord A–B.
        let b = &self.rod.body;
        let mid = b.coord[3 * (b.elements / 2) + 1];
        Probe {
            omega: self.zd[0],
            mid_defl: self.rod.coords(&self.z)[mid],
        }
    }

    fn dof_names(&self) -> &[String] {
        &self.dof_names
    }

    fn node_info(&self) -> &[NodeInfo] {
        &self.node_info
    }
}
