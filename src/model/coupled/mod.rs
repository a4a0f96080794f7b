//! The coupled formulation: the drive feels the flexible links.
//!
//! Each link is a floating-frame body ([`body`]): the crank in a frame
//! clamped to the shaft at O, whose angle φ is the shaft's (the encoder
//! angle, a degree of freedom: the drive torque acts on it, nothing holds
//! it), the rod in its chord frame, origin at the deflected crank tip A
//! and x axis through B. The joints are exact on the deformed links: the
//! pin by construction, the guide through ψ = ψ(ξ) ([`hub`]). The
//! independent coordinates are z = (φ, q_crank, q_rod); the equations are
//! the virtual-work projection of the bodies' Newton-Euler equations onto
//! them (no constraint forces, no multipliers), with the torque law,
//! bearing friction, and the slider's force and friction as generalized
//! forces.
//!
//! Time integration is Newmark's average-acceleration rule on z (second
//! order, no numerical damping), with Newton iterations on z̈ whose matrix
//! keeps the links' elastic parts exact and constant,
//! E = (1 + γΔtα) M + (γΔtβ + β_NΔt²) K, factorised once per link over its
//! interior coordinates (all but the hub's p_A, v_A, p_B); the hub's four
//! coordinates are the border, condensed in closed form
//! ([`crate::solver::condensed`]). The rest of the matrix is the exact
//! rigid-body and hub part with the configuration-independent inertia
//! couplings (s̄, S̄); the residual is exact, so the iteration converges to
//! the discrete equations, contracting the error by ~10⁻³ or better per
//! iteration (measured 10⁻⁵–10⁻⁴ on the paper's mechanism). The iteration
//! starts from z̈ extrapolated quadratically from the last three steps
//! (3z̈ₙ − 3z̈ₙ₋₁ + z̈ₙ₋₂, off by O(Δt³)) plus the learnt recurrence of
//! that extrapolation's own errors, of order 4, which predicts up to two
//! modes that ring (`Ringing`: a command that steps at every control tick
//! sets the crank's mode of 17.5 kHz and others ringing, which the
//! extrapolation alone misses by about their amplitude). It stops, as a simplified
//! Newton method does (Hairer and Wanner's stopping rule), when the
//! corrections still to come,
//! θ/(1 − θ)‖Δ‖∞ at the last measured contraction θ = ‖Δ₂‖/‖Δ₁‖, are at
//! most [`TOLERANCE`] × max(‖z̈ₙ‖∞, 1) (the last step's accelerations),
//! or after [`MAX_ITERATIONS`]. θ is measured whenever a step takes a
//! second iteration, and at least every 100 steps. On the paper's
//! mechanism a step then takes 1.01 iterations on average (the second
//! ones are the due measurements), and φ after 1 s is within ~1e-12 rad
//! of the converged discrete solution (six iterations every step); the
//! stiff links (E × 10⁴), whose high modes ring at the start, take 1.01
//! (1.58 from the extrapolation alone) and are within ~1e-10 rad, well
//! under the trapezoidal rule's own phase error; commands that step
//! every 1-ms tick take 1.15 (1.97 from the extrapolation alone; the
//! ringing's second iterations are needed: one leaves more than the
//! trapezoidal rule's own error). A fixed count is [`Options::tolerance`]
//! = 0: two iterations then leave ~1e-12 rad at 1 s.
//! One iteration in every step is not enough: where the links are stiff
//! or undamped, the accelerations of their high modes alternate from step
//! to step, extrapolate badly, and the stiff limit's φ drifts by ~1e-5 rad
//! and the undamped energy by ~2e-3 over 1 s (the tests in
//! tests/coupled.rs hold 1e-6 for both); the stopping rule sees those
//! corrections and iterates.
//!
//! **One file** for the step, its residual, its Newton matrix with the
//! condensation, and the modal linearisation: they share the private state
//! of [`Coupled`] (z, its rates, the parts' factors, the work vectors), and
//! split apart they would need that state public. The bodies' kernels and
//! the joint geometry are in [`body`] and [`hub`].

// Small dense kernels index several arrays with the same offsets.
#![allow(clippy::needless_range_loop)]

pub mod body;
pub mod hub;

use nalgebra::{DMatrix, DVector};

pub use self::body::Terms;
use self::body::{Body, Forces, Frame, FrameMotion, HELD};
use self::hub::{Angle, Hub};
use super::config::{LoadConfig, ModelConfig};
use super::state::{NodeDeflection, NodeInfo, State};
use super::{Formulation, ModalAnalysis, StartError, StepError};
use crate::fem::band::{NotPositiveDefinite, SymBand};
use crate::fem::link::{Kind, LinkLayout};
use crate::fem::mesh::Link;
use crate::fem::system::Rayleigh;
use crate::mechanism::TorqueLaw;
use crate::solver::condensed::Condensed;
use crate::solver::dense::ldlt_solve;
use crate::solver::modes::{natural_modes, ModesError};
use crate::solver::newmark::{Newmark, StepFailure};

/// A crank motion imposed instead of solved for: (φ, φ̇, φ̈) at a time
/// (the KED assumption, for comparing the two models).
pub type Drive = std::sync::Arc<dyn Fn(f64) -> (f64, f64, f64) + Send + Sync>;

/// How the coupled engine runs (the defaults are the model).
#[derive(Clone)]
pub struct Options {
    /// The most Newton iterations a step takes (≥ 1).
    pub iterations: usize,
    /// Newton stops when the correction still to come, estimated from the
    /// measured contraction, is at most `tolerance` × max(‖z̈ₙ‖∞, 1) (the
    /// last step's accelerations, SI units); 0 takes `iterations` every
    /// step (see the module documentation).
    pub tolerance: f64,
    /// The coupling terms kept.
    pub terms: Terms,
    /// A prescribed crank motion (the KED assumption), or `None`: the drive
    /// feels the links.
    pub drive: Option<Drive>,
}

impl std::fmt::Debug for Options {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Options")
            .field("iterations", &self.iterations)
            .field("tolerance", &self.tolerance)
            .field("terms", &self.terms)
            .field("drive", &self.drive.as_ref().map(|_| "prescribed"))
            .finish()
    }
}

impl Default for Options {
    fn default() -> Self {
        Options {
            iterations: MAX_ITERATIONS,
            tolerance: TOLERANCE,
            terms: Terms::default(),
            drive: None,
        }
    }
}

/// The default most Newton iterations per step: a bound on a step's cost
/// in real time, twice the fixed two of before (the stopping rule takes
/// one or two on the paper's mechanism, also at the stiff links' start).
pub const MAX_ITERATIONS: usize = 4;

/// The default Newton tolerance, relative to the largest acceleration (see
/// the module documentation for what it leaves in φ).
pub const TOLERANCE: f64 = 1e-9;

/// A step re-measures the contraction with a second iteration at least
/// this often.
const THETA_AGE: u32 = 100;

/// The errors of the quadratic extrapolation of z̈ and the recurrence
/// they follow: eₙ₊₁ ≈ c₁ eₙ + … + c₄ eₙ₋₃, fitted by least squares over
/// all coordinates and the past steps, each step's weight [`FORGET`]
/// times the next one's. A ringing mode's accelerations follow a
/// recurrence of order two (c₁ = 2ρ cos Ω, c₂ = −ρ² for its frequency Ω
/// and decay ρ per step), two modes one of order four, and so do the
/// extrapolation's errors of them, which the fitted recurrence then
/// predicts; where the motion is smooth the errors are O(Δt³), and so is
/// the term added. The errors are those of the extrapolation, not of
/// Newton's start: the recurrence never feeds back on itself, and a poor
/// fit costs iterations (the stopping rule still decides when a step is
/// done), not accuracy.
#[derive(Debug, Clone)]
struct Ringing {
    /// The last errors per coordinate, newest first from `head`: lag j
    /// (eₙ₋ⱼ) is `history[(head + j) % ORDER]`, so a step overwrites the
    /// oldest in place.
    history: [Vec<f64>; ORDER],
    head: usize,
    /// The last step's quadratic extrapolation (of this step's z̈).
    last: Vec<f64>,
    /// The normal equations: A = Σ fⁿ⁻ˢ hₛ hₛᵀ over the histories hₛ
    /// (lower triangle), b = Σ fⁿ⁻ˢ eₛ hₛ. A's rows past the first are
    /// the last step's A shifted (each lag one step older), so a step adds
    /// ORDER + 1 sums over the coordinates, not ORDER(ORDER + 3)/2.
    a: [[f64; ORDER]; ORDER],
    b: [f64; ORDER],
    /// Σ fⁿ⁻ˢ eₛ², the next step's A₀₀.
    e_e: f64,
}

/// The recurrence's order: two ringing modes. Under node_bench's command
/// on config/hil.yaml (20 000 ticks of `examples/ticks`, the fit solved at
/// every step; README, Performance), order 2 took 1.33 Newton iterations
/// per step, 3 took 1.36, 4 took 1.11, 5 and 6 1.12–1.15.
const ORDER: usize = 4;

/// The weight of the previous step's terms in [`Ringing`]'s sums: a
/// memory of ~1.4 steps, short against a mode that rings for tens of
/// steps. Of 0.2–0.6 tried at order 4 on config/hil.yaml, 0.2–0.3 took
/// the fewest iterations (1.105, against 1.130 at 0.6).
const FORGET: f64 = 0.3;

/// |cⱼ| ≤ C(4, j), which the coefficients of a recurrence that does not
/// grow (its roots in the unit disc) satisfy: a fit past it is clamped.
const BINOMIAL: [f64; ORDER] = [4.0, 6.0, 4.0, 1.0];

impl Ringing {
    fn new(n: usize) -> Self {
        Ringing {
            history: std::array::from_fn(|_| vec![0.0; n]),
            head: 0,
            last: vec![0.0; n],
            a: [[0.0; ORDER]; ORDER],
            b: [0.0; ORDER],
            e_e: 0.0,
        }
    }

    /// At a start from z̈: no errors yet (the extrapolation holds z̈).
    fn reset(&mut self, zdd: &[f64]) {
        for h in &mut self.history {
            h.fill(0.0);
        }
        self.last.copy_from_slice(zdd);
        self.a = [[0.0; ORDER]; ORDER];
        self.b = [0.0; ORDER];
        self.e_e = 0.0;
    }

    /// Takes the committed z̈ (the last step's result): its extrapolation's
    /// error joins the sums and the history, and the fitted coefficients
    /// come back; zeros, the plain extrapolation, where the fit is
    /// singular or not finite, or where no error exceeds `negligible` (the
    /// fit is then not solved for: it could not save an iteration).
    fn learn(&mut self, zdd: &[f64], negligible: f64) -> [f64; ORDER] {
        let n = zdd.len();
        // This step's A is the last step's with each lag one step older,
        // its first row and column the last step's b and Σ fⁿ⁻ˢ eₛ².
        for j in (1..ORDER).rev() {
            for k in 1..=j {
                self.a[j][k] = self.a[j - 1][k - 1];
            }
            self.a[j][0] = self.b[j - 1];
        }
        self.a[0][0] = self.e_e;
        let mut eh = [0.0; ORDER];
        let (mut e_e, mut largest) = (0.0, 0.0f64);
        // The lags newest first; the oldest takes this step's error.
        let [h0, h1, h2, h3] = newest_first(self.history.each_mut(), self.head);
        let (h0, h1, h2, h3) = (&h0[..n], &h1[..n], &h2[..n], &mut h3[..n]);
        let last = &self.last[..n];
        for i in 0..n {
            let e = zdd[i] - last[i];
            eh[0] += e * h0[i];
            eh[1] += e * h1[i];
            eh[2] += e * h2[i];
            eh[3] += e * h3[i];
            e_e += e * e;
            largest = largest.max(e.abs());
            h3[i] = e;
        }
        self.head = (self.head + ORDER - 1) % ORDER;
        for j in 0..ORDER {
            self.b[j] = FORGET * self.b[j] + eh[j];
        }
        self.e_e = FORGET * self.e_e + e_e;
        // f64::max passes over a NaN error; the sums then hold it, and the
        // solve below refuses the fit.
        if largest <= negligible {
            return [0.0; ORDER];
        }
        // A ridge of 1e-12 of A's trace keeps a fit whose histories are
        // nearly dependent (a single mode, which order 2 would fit)
        // defined; with no history at all the first pivot is 0 and the
        // solve refuses it (false also where a sum is NaN).
        let mut a = self.a;
        let trace: f64 = (0..ORDER).map(|j| a[j][j]).sum();
        for j in 0..ORDER {
            a[j][j] += 1e-12 * trace;
        }
        fit(&mut a, self.b)
    }

    /// The errors eₙ, …, eₙ₋₃ (newest first) and the extrapolation to be
    /// told of this step's.
    fn lags_and_last(&mut self) -> ([&[f64]; ORDER], &mut [f64]) {
        let lags = newest_first(self.history.each_ref(), self.head);
        (lags.map(Vec::as_slice), &mut self.last)
    }
}

/// The history's rows from `head` on, cyclically (`rotate_left` by a
/// variable amount is a call to a general rotation).
fn newest_first<T>([r0, r1, r2, r3]: [T; ORDER], head: usize) -> [T; ORDER] {
    match head {
        0 => [r0, r1, r2, r3],
        1 => [r1, r2, r3, r0],
        2 => [r2, r3, r0, r1],
        _ => [r3, r0, r1, r2],
    }
}

/// The recurrence's coefficients from its normal equations (A's lower
/// triangle, b), each clamped to its bound; zeros where A is not positive
/// definite or the result is not finite. Not inlined: it runs only where
/// the errors are not negligible, and a second inlined copy of the 4 × 4
/// solve would leave the hub's in `Coupled::correct` a call.
#[inline(never)]
fn fit(a: &mut [[f64; ORDER]; ORDER], mut c: [f64; ORDER]) -> [f64; ORDER] {
    if ldlt_solve(a, &mut c).is_err() || !c.iter().all(|v| v.is_finite()) {
        return [0.0; ORDER];
    }
    std::array::from_fn(|j| c[j].clamp(-BINOMIAL[j], BINOMIAL[j]))
}

/// One link: its body, its interior condensation, its coordinates' place.
#[derive(Debug, Clone)]
struct Part {
    body: Body,
    /// Offset of the link's coordinates in z.
    offset: usize,
    /// z indices of the interior coordinates, in order.
    interior: Vec<usize>,
    /// z indices of the hub coordinates the link holds.
    boundary: Vec<usize>,
    /// E over the boundary coordinates (row-major).
    e_bb: Vec<f64>,
    cond: Condensed,
    /// Scratch: interior right-hand side, t = Uᵀ E⁻¹ r, coefficients C Δξ.
    ri: Vec<f64>,
    t: Vec<f64>,
    c: Vec<f64>,
}

/// The coupled formulation with its state.
#[derive(Debug, Clone)]
pub struct Coupled {
    r: f64,
    l: f64,
    e: f64,
    law: TorqueLaw,
    load: LoadConfig,
    damping: Rayleigh,
    scheme: Newmark,
    dt: f64,
    options: Options,
    crank: Part,
    rod: Part,
    /// z indices of ξ = (φ, p_A, v_A, p_B).
    hub_at: [usize; 4],
    initial: (f64, f64),
    z: Vec<f64>,
    zd: Vec<f64>,
    zdd: Vec<f64>,
    zdd_prev: Vec<f64>,
    zdd_prev2: Vec<f64>,
    /// The part of Newton's start that learns a ringing mode.
    ringing: Ringing,
    zt: Vec<f64>,
    zdt: Vec<f64>,
    zn: Vec<f64>,
    zdn: Vec<f64>,
    zddn: Vec<f64>,
    res: Vec<f64>,
    fc: Forces,
    fr: Forces,
    command: f64,
    time: f64,
    /// The committed crank angle with its libm sine and cosine (the whole
    /// hub is formed from it where an output needs it).
    angle: Angle,
    /// The Newton contraction last measured, ‖Δ₂‖/‖Δ₁‖, and the steps
    /// since; 1 until measured (a step then takes two iterations at least).
    theta: f64,
    theta_age: u32,
    /// Newton iterations taken since the start.
    iterations_taken: u64,
    dof_names: Vec<String>,
    node_info: Vec<NodeInfo>,
}

fn effective(
    m: &crate::fem::beam::Mat6,
    k: &crate::fem::beam::Mat6,
    cm: f64,
    ck: f64,
) -> crate::fem::beam::Mat6 {
    let mut s = [[0.0; 6]; 6];
    for ((sr, mr), kr) in s.iter_mut().zip(m).zip(k) {
        for ((sv, mv), kv) in sr.iter_mut().zip(mr).zip(kr) {
            *sv = cm * mv + ck * kv;
        }
    }
    s
}

impl Part {
    /// The link's condensation: interior E, the hub coordinates it holds
    /// (`hub(node, component)`), and extra coupling columns `extra` (each a
    /// vector over the link's coordinates) before the boundary columns.
    fn new(
        body: Body,
        offset: usize,
        hub: impl Fn(usize, usize) -> bool,
        frame: Frame,
        (cm, ck): (f64, f64),
        extra: &[&[f64]],
    ) -> Result<Self, NotPositiveDefinite> {
        let last = body.elements;
        let layout = LinkLayout::new(last, |node, c| {
            if frame.holds(node, c, last) {
                Kind::Fixed
            } else if hub(node, c) {
                Kind::Boundary
            } else {
                Kind::Interior
            }
        });
        let part = layout.assemble(&effective(&body.m_e, &body.k_e, cm, ck));
        let zi = |d: usize| offset + body.coord[d];
        let interior: Vec<usize> = layout.interior().iter().map(|&d| zi(d)).collect();
        let boundary: Vec<usize> = layout.boundary().iter().map(|&d| zi(d)).collect();
        let ni = interior.len();
        let nb = boundary.len();
        let mut e_bb = part.bb;
        // The tip's point mass sits on the hub coordinate p_B.
        for (i, &d) in layout.boundary().iter().enumerate() {
            if body.coord[d] == body.tip_p {
                e_bb[i * nb + i] += cm * body.tip_mass;
            }
        }
        let k = extra.len() + nb;
        let mut u = Vec::with_capacity(ni * k);
        for col in extra {
            u.extend(layout.interior().iter().map(|&d| col[body.coord[d]]));
        }
        u.extend_from_slice(&part.ib);
        let cond = Condensed::new(part.ii, &u, k)?;
        Ok(Part {
            body,
            offset,
            interior,
            boundary,
            e_bb,
            cond,
            ri: vec![0.0; ni],
            t: vec![0.0; k],
            c: vec![0.0; k],
        })
    }

    fn coords<'a>(&self, z: &'a [f64]) -> &'a [f64] {
        &z[self.offset..self.offset + self.body.n]
    }
}

impl Coupled {
    /// The coupled model of a checked config, at its initial state.
    ///
    /// # Errors
    /// [`StartError`] if a link's matrix is not positive definite.
    pub fn new(config: &ModelConfig) -> Result<Self, StartError> {
        Self::with_options(config, Options::default())
    }

    /// As [`Coupled::new`], with other [`Options`].
    ///
    /// # Errors
    /// As [`Coupled::new`].
    pub fn with_options(config: &ModelConfig, options: Options) -> Result<Self, StartError> {
        let scheme = Newmark::AVERAGE_ACCELERATION;
        let damping = config.rayleigh();
        let dt = config.dt;
        let cm = 1.0 + scheme.gamma * dt * damping.alpha;
        let ck = scheme.gamma * dt * damping.beta + scheme.beta * dt * dt;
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
        let sbar_c = crank_body.s.clone();
        let crank = Part::new(
            crank_body,
            1,
            |node, c| node == nc && c < 2,
            Frame::Clamped,
            (cm, ck),
            &[&sbar_c],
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
            ringing: Ringing::new(n),
            zt: zero(n),
            zdt: zero(n),
            zn: zero(n),
            zdn: zero(n),
            zddn: zero(n),
            res: zero(n),
            command: 0.0,
            time: 0.0,
            angle: Angle::default(),
            theta: 1.0,
            theta_age: 0,
            iterations_taken: 0,
            dof_names,
            node_info,
        };
        c.reset()?;
        Ok(c)
    }

    /// The hub coordinates and rates of a state.
    fn xi(&self, z: &[f64], zd: &[f64]) -> ([f64; 4], [f64; 4]) {
        (self.hub_at.map(|i| z[i]), self.hub_at.map(|i| zd[i]))
    }

    /// The committed state's hub, from the committed angle (the guide
    /// closed there: checked when it was committed).
    fn committed_hub(&self) -> Result<Hub, hub::NoClosure> {
        let (xi, xid) = self.xi(&self.z, &self.zd);
        Hub::at(self.r, self.l, self.e, xi, xid, &self.angle)
    }

    /// The drive torque at crank angle φ for the command.
    fn torque(&self, phi: f64, command: f64) -> f64 {
        self.law.at_sin(phi.sin()) + command
    }

    /// The residual of the equations of motion at (z, ż, z̈): inertial,
    /// elastic and damping forces minus the applied ones, in z's order.
    /// Writes it into `res` and returns the hub geometry.
    fn residual(&mut self, which: Which, command: f64) -> Result<Hub, hub::NoClosure> {
        let (z, zd, zdd) = match which {
            Which::New => (&self.zn, &self.zdn, &self.zddn),
            Which::Committed => (&self.z, &self.zd, &self.zdd),
        };
        let (xi, xid) = self.xi(z, zd);
        // A step's iterates are near the committed state, whose hub is
        // current (not so for the committed state's own residual, at a
        // reset).
        let hub = match which {
            Which::New => Hub::near(&self.angle, self.r, self.l, self.e, xi, xid)?,
            Which::Committed => Hub::new(self.r, self.l, self.e, xi, xid)?,
        };
        let xidd = self.hub_at.map(|i| zdd[i]);
        let damping = (self.damping.alpha, self.damping.beta);
        let terms = self.options.terms;
        // The crank, frame clamped at O.
        let fm_c = FrameMotion {
            w: zd[0],
            dw: zdd[0],
            a: [0.0; 2],
        };
        let cp = &self.crank;
        cp.body.forces(
            cp.coords(z),
            cp.coords(zd),
            cp.coords(zdd),
            &fm_c,
            damping,
            terms,
            &mut self.fc,
        );
        // The rod, chord frame at A.
        let rdd = hub.rdd(&xidd);
        let fm_r = FrameMotion {
            w: hub.psid,
            dw: hub.psidd(&xidd),
            a: hub.to_rod(rdd),
        };
        let rp = &self.rod;
        rp.body.forces(
            rp.coords(z),
            rp.coords(zd),
            rp.coords(zdd),
            &fm_r,
            damping,
            terms,
            &mut self.fr,
        );
        // Elastic rows.
        let res = &mut self.res;
        res[cp.offset..cp.offset + cp.body.n].copy_from_slice(&self.fc.f_q);
        res[rp.offset..rp.offset + rp.body.n].copy_from_slice(&self.fr.f_q);
        // Hub rows: the crank's own, plus the rod's frame forces through
        // R(ξ) and ψ(ξ), minus the applied forces.
        let fr_global = hub.from_rod(self.fr.f_r);
        let ld = &self.load;
        let fx = ld.slider_force - ld.slider_viscous * hub.xbd;
        let applied_phi = self.law.at_sin(hub.sphi) + command - ld.crank_viscous * zd[0];
        res[0] = self.fc.f_theta - applied_phi;
        for k in 0..4 {
            let proj = hub.jr[0][k] * fr_global[0]
                + hub.jr[1][k] * fr_global[1]
                + hub.jpsi[k] * self.fr.f_theta;
            res[self.hub_at[k]] += proj - fx * hub.jxb[k];
        }
        Ok(hub)
    }

    /// Newton's correction Δz̈ = −J⁻¹ res (in `res`), with the matrix of
    /// the module documentation at the hub geometry `hub`.
    fn correct(&mut self, hub: &Hub) -> Result<(), NotPositiveDefinite> {
        let gdt = self.scheme.gamma * self.dt;
        let z = &self.zn;
        // Right-hand sides r = −res of both interiors, condensed.
        for part in [&mut self.crank, &mut self.rod] {
            for (ri, &zi) in part.ri.iter_mut().zip(&part.interior) {
                *ri = -self.res[zi];
            }
            part.cond.solve_core(&mut part.ri, &mut part.t);
        }
        // The hub matrix D and right-hand side s = −res_ξ.
        let mut d = [[0.0; 4]; 4];
        let mut s = self.hub_at.map(|i| -self.res[i]);
        let cb = &self.crank.body;
        let qc = self.crank.coords(z);
        let jq = cb.j0 + 2.0 * dot(&cb.j, qc) + quad_mass(cb, qc);
        // The velocity terms (∂res/∂ż γΔt, e.g. the rigid mechanism's
        // J′φ̇ γΔt) are left out of the matrix: adding J′φ̇ γΔt from the rigid
        // mechanism alone was tried and slows the contraction (the error
        // after two iterations grows from ~1e-9 to ~3e-8 of φ at 1 s, n_rod
        // = 8), since the hub's own velocity terms are not in it. The
        // residual is exact, so only the rate of convergence is at stake.
        d[0][0] += jq + gdt * self.load.crank_viscous;
        let (pa, va) = (self.hub_at[1] - 1, self.hub_at[2] - 1);
        d[0][1] += cb.s[pa];
        d[0][2] += cb.s[va];
        d[1][0] += cb.s[pa];
        d[2][0] += cb.s[va];
        for i in 0..2 {
            for j in 0..2 {
                d[1 + i][1 + j] += self.crank.e_bb[i * 2 + j];
            }
        }
        // The rod: T_hᵀ M_h T_h over (aₓ, a_y, ψ̈, p̈_B).
        let rb = &self.rod.body;
        let pb = self.hub_at[3] - self.rod.offset;
        let [sx, sy] = self.fr.s;
        let jr = self.fr.j;
        let mh = [
            [rb.mass, 0.0, -sy, rb.sbar_a[pb]],
            [0.0, rb.mass, sx, rb.sbar_t[pb]],
            [-sy, sx, jr, rb.s[pb]],
            [rb.sbar_a[pb], rb.sbar_t[pb], rb.s[pb], self.rod.e_bb[0]],
        ];
        // Rows of T_h: a = A(ψ)ᵀ J_R, ψ̈ = J_ψ, p̈_B.
        let mut th = [[0.0; 4]; 4];
        for k in 0..4 {
            let a = hub.to_rod([hub.jr[0][k], hub.jr[1][k]]);
            th[0][k] = a[0];
            th[1][k] = a[1];
            th[2][k] = hub.jpsi[k];
        }
        th[3][3] = 1.0;
        let mut mt = [[0.0; 4]; 4];
        for i in 0..4 {
            for k in 0..4 {
                mt[i][k] = (0..4).map(|j| mh[i][j] * th[j][k]).sum();
            }
        }
        let cs = self.load.slider_viscous * gdt;
        for i in 0..4 {
            for k in 0..4 {
                d[i][k] +=
                    (0..4).map(|j| th[j][i] * mt[j][k]).sum::<f64>() + cs * hub.jxb[i] * hub.jxb[k];
            }
        }
        // Condensation: crank columns (s̄, E_pA, E_vA) ↔ (φ, p_A, v_A);
        // rod columns (S̄ₐ, S̄ₜ, s̄, E_pB) ↔ rows of T_h.
        let cc: [[f64; 4]; 3] = [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ];
        let cr: [[f64; 4]; 4] = th;
        schur(&mut d, &mut s, &self.crank.cond, &cc, &self.crank.t);
        schur(&mut d, &mut s, &self.rod.cond, &cr, &self.rod.t);
        let prescribed = self.options.drive.is_some();
        if prescribed {
            // φ̈ is imposed: no correction of it.
            for k in 1..4 {
                d[k][0] = 0.0;
                d[0][k] = 0.0;
            }
            d[0][0] = 1.0;
            s[0] = 0.0;
        }
        ldlt_solve(&mut d, &mut s)?;
        let dxi = s;
        for (k, &i) in self.hub_at.iter().enumerate() {
            self.res[i] = dxi[k];
        }
        // The interiors: Δ = E⁻¹ r − (E⁻¹U) C Δξ.
        for (part, c) in [(&mut self.crank, &cc[..]), (&mut self.rod, &cr[..])] {
            for (cj, row) in part.c.iter_mut().zip(c) {
                *cj = row.iter().zip(&dxi).map(|(a, b)| a * b).sum();
            }
            part.cond.back_substitute(&mut part.ri, &part.c);
            for (&zi, &v) in part.interior.iter().zip(&part.ri) {
                self.res[zi] = v;
            }
        }
        Ok(())
    }

    /// Generalized mass M̂(z) (dense) at the committed configuration, by
    /// the residual's linearity in z̈ at ż = 0.
    fn mass_matrix(&mut self) -> Result<DMatrix<f64>, hub::NoClosure> {
        let n = self.z.len();
        let saved = (self.zd.clone(), self.zdd.clone(), self.load, self.law);
        self.zd.fill(0.0);
        self.zdd.fill(0.0);
        self.load = LoadConfig::default();
        self.law = TorqueLaw { mt0: 0.0, mt1: 0.0 };
        self.residual(Which::Committed, 0.0)?;
        let base = self.res.clone();
        let mut m = DMatrix::zeros(n, n);
        for j in 0..n {
            self.zdd.fill(0.0);
            self.zdd[j] = 1.0;
            self.residual(Which::Committed, 0.0)?;
            for i in 0..n {
                m[(i, j)] = self.res[i] - base[i];
            }
        }
        (self.zd, self.zdd, self.load, self.law) = saved;
        Ok((&m + m.transpose()) * 0.5)
    }

    /// The elastic stiffness over z (dense): both links' K, none on φ.
    fn stiffness_matrix(&self) -> DMatrix<f64> {
        let n = self.z.len();
        let mut k = DMatrix::zeros(n, n);
        for part in [&self.crank, &self.rod] {
            let b = &part.body;
            for e in 0..b.elements {
                for i in 0..6 {
                    for j in 0..6 {
                        let (ci, cj) = (b.coord[3 * e + i], b.coord[3 * e + j]);
                        if ci != HELD && cj != HELD {
                            k[(part.offset + ci, part.offset + cj)] += b.k_e[i][j];
                        }
                    }
                }
            }
        }
        k
    }

    /// Natural modes linearised about the rest configuration at crank
    /// angle `phi`, the crank free: the rigid-body (zero-frequency) modes
    /// are counted and dropped.
    ///
    /// # Errors
    /// [`ModesError`] if the frozen system is not a valid eigenproblem.
    pub fn modes(config: &ModelConfig, phi: f64) -> Result<ModalAnalysis, ModesError> {
        let cfg = config
            .edited(|r| {
                r.initial.angle = phi;
                r.initial.speed = 0.0;
            })
            .map_err(|_| ModesError::MassNotPositiveDefinite)?;
        let mut c = Coupled::new(&cfg).map_err(|_| ModesError::MassNotPositiveDefinite)?;
        c.z.fill(0.0);
        c.z[0] = phi;
        let m = c
            .mass_matrix()
            .map_err(|_| ModesError::MassNotPositiveDefinite)?;
        let k = c.stiffness_matrix();
        let n = m.nrows();
        let band = |a: &DMatrix<f64>| {
            let mut s = SymBand::new(n, n - 1);
            for i in 0..n {
                for j in 0..=i {
                    s.add(i, j, a[(i, j)]);
                }
            }
            s
        };
        let all = natural_modes(&band(&m), &band(&k))?;
        let top = all.last().map_or(0.0, |m| m.omega);
        // Zero frequencies come out at round-off of the largest ω²: below
        // 10⁻⁶ of the largest ω is a rigid-body mode.
        let rigid = all.iter().filter(|m| m.omega < 1e-6 * top).count();
        Ok(ModalAnalysis {
            modes: all.into_iter().skip(rigid).collect(),
            rigid_modes_dropped: rigid,
            damping: cfg.rayleigh(),
            // The shapes are over z = (φ, q_crank, q_rod).
            dof_names: std::iter::once("phi".to_string())
                .chain(c.dof_names.iter().cloned())
                .collect(),
        })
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

    /// The power the Rayleigh damping dissipates, q̇ᵀ C q̇, W.
    pub fn damping_power(&self) -> f64 {
        let (alpha, beta) = (self.damping.alpha, self.damping.beta);
        [&self.crank, &self.rod]
            .iter()
            .map(|p| p.body.damping_power(p.coords(&self.zd), alpha, beta))
            .sum()
    }

    /// Total mechanical energy: kinetic (½ żᵀM̂ż) plus strain (with the
    /// geometric part), J. Allocates (a check, not a step).
    ///
    /// # Errors
    /// If the configuration does not close.
    pub fn energy(&mut self) -> Result<(f64, f64), hub::NoClosure> {
        let m = self.mass_matrix()?;
        let zd = DVector::from_column_slice(&self.zd);
        let t = 0.5 * zd.dot(&(&m * &zd));
        let u = self.crank.body.strain_energy(self.crank.coords(&self.z))
            + self.rod.body.strain_energy(self.rod.coords(&self.z));
        Ok((t, u))
    }
}

/// Which state the residual is evaluated at.
#[derive(Debug, Clone, Copy)]
enum Which {
    New,
    Committed,
}

/// qᵀ M q of a body (elements plus the tip mass).
fn quad_mass(b: &Body, q: &[f64]) -> f64 {
    let mut s = 0.0;
    for e in 0..b.elements {
        let mut qe = [0.0; 6];
        for (o, &c) in qe.iter_mut().zip(&b.coord[3 * e..3 * e + 6]) {
            if c != HELD {
                *o = q[c];
            }
        }
        let mq = crate::fem::beam::mul_decoupled(&b.m_e, &qe);
        s += qe.iter().zip(&mq).map(|(a, b)| a * b).sum::<f64>();
    }
    if b.tip_p != HELD {
        s += b.tip_mass * q[b.tip_p] * q[b.tip_p];
    }
    s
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

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// D −= Cᵀ Γ C and s −= Cᵀ t for a link's condensation, C (k × 4) the
/// hub coefficients of its k coupling columns.
fn schur(d: &mut [[f64; 4]; 4], s: &mut [f64; 4], cond: &Condensed, c: &[[f64; 4]], t: &[f64]) {
    let k = cond.columns();
    debug_assert_eq!(c.len(), k);
    for i in 0..k {
        for a in 0..4 {
            s[a] -= c[i][a] * t[i];
        }
    }
    // D −= Cᵀ (Γ C): Γ C first (k × k × 4), then the rows of C that are
    // not zero (the crank's C is a selection).
    let mut gc = [[0.0; 4]; 4];
    for (i, row) in gc.iter_mut().enumerate().take(k) {
        for j in 0..k {
            let g = cond.gram(i, j);
            for b in 0..4 {
                row[b] += g * c[j][b];
            }
        }
    }
    for i in 0..k {
        for a in 0..4 {
            let ca = c[i][a];
            if ca != 0.0 {
                for b in 0..4 {
                    d[a][b] -= ca * gc[i][b];
                }
            }
        }
    }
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
        let n = self.z.len();
        self.z.fill(0.0);
        self.zd.fill(0.0);
        self.zdd.fill(0.0);
        self.z[0] = self.initial.0;
        self.zd[0] = self.initial.1;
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

    fn step(&mut self, time: f64, command: f64) -> Result<(), StepError> {
        let Newmark { gamma, beta } = self.scheme;
        let dt = self.dt;
        let (cx, cv) = ((0.5 - beta) * dt * dt, (1.0 - gamma) * dt);
        let (bx, gv) = (beta * dt * dt, gamma * dt);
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
            let c = self.ringing.learn(zdd, negligible);
            let ([h0, h1, h2, h3], last) = self.ringing.lags_and_last();
            let (h0, h1, h2, h3, last) = (&h0[..n], &h1[..n], &h2[..n], &h3[..n], &mut last[..n]);
            for i in 0..n {
                zt[i] = z[i] + dt * zd[i] + cx * zdd[i];
                zdt[i] = zd[i] + cv * zdd[i];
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
        for k in 0..most {
            let hub = self.residual(Which::New, command).map_err(closure)?;
            self.correct(&hub)
                .map_err(|e| fail(StepFailure::NotPositiveDefinite(e)))?;
            for (a, d) in self.zddn.iter_mut().zip(&self.res) {
                *a += d;
            }
            let size = max_abs(&self.res);
            update(self);
            self.iterations_taken += 1;
            if tol == 0.0 {
                continue;
            }
            if size == 0.0 {
                break;
            }
            if k > 0 {
                self.theta = size / last;
                self.theta_age = 0;
            }
            last = size;
            if k == 0 && due {
                continue;
            }
            // The corrections still to come sum to θ/(1 − θ) ‖Δ‖ at
            // contraction θ.
            let theta = self.theta;
            if theta < 1.0 && theta * size <= (1.0 - theta) * tol * scale {
                break;
            }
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
        // The chord frame: the midspan node's transverse coordinate is
        // its deflection from the chord A–B.
        let b = &self.rod.body;
        let mid = b.coord[3 * (b.elements / 2) + 1];
        s.mid_defl = self.rod.coords(&self.z)[mid];
    }

    fn dof_names(&self) -> &[String] {
        &self.dof_names
    }

    fn node_info(&self) -> &[NodeInfo] {
        &self.node_info
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Errors that are two decaying modes per coordinate, of amplitudes
    /// and phases varying with the coordinate: eₖ = Σ ρᵐᵏ cos(Ωₘk + φᵢₘ).
    fn two_modes(k: usize, i: usize) -> f64 {
        let (k, i) = (k as f64, i as f64);
        (1.0 + 0.3 * i) * 0.97f64.powf(k) * (1.0 * k + 0.4 * i).cos()
            + (0.5 - 0.1 * i) * 0.9f64.powf(k) * (2.6 * k + 1.1 * i).cos()
    }

    /// Feeds `Ringing` the z̈ whose extrapolation errors are `error(k, i)`
    /// (the extrapolation it was told of held at 0) and returns, after
    /// each step, the coefficients fitted.
    fn feed(
        n: usize,
        steps: usize,
        error: impl Fn(usize, usize) -> f64,
    ) -> (Ringing, Vec<[f64; ORDER]>) {
        let mut r = Ringing::new(n);
        r.reset(&vec![0.0; n]);
        let mut fits = Vec::new();
        for k in 0..steps {
            let zdd: Vec<f64> = (0..n).map(|i| error(k, i)).collect();
            fits.push(r.learn(&zdd, 0.0));
            r.last.fill(0.0);
        }
        (r, fits)
    }

    /// The normal equations formed by shifting the last step's equal
    /// those summed afresh over the weighted histories (to round-off:
    /// the same terms in another order), at every step.
    #[test]
    fn shifted_normal_equations_equal_the_direct_sums() {
        let n = 5;
        let error =
            |k: usize, i: usize| ((k * 7 + i * 3) % 11) as f64 - 4.7 + 0.01 * (k * k) as f64;
        let steps = 40;
        for upto in 1..steps {
            let (r, _) = feed(n, upto, error);
            // Direct: A = Σₛ f^(n−s) hₛhₛᵀ, b = Σₛ f^(n−s) eₛhₛ, with hₛ
            // the errors of steps s − 1 … s − 4 (zero before the first).
            let e = |k: isize, i: usize| if k < 0 { 0.0 } else { error(k as usize, i) };
            let (mut a, mut b) = ([[0.0; ORDER]; ORDER], [0.0; ORDER]);
            for s in 0..upto as isize {
                let w = FORGET.powi((upto as isize - 1 - s) as i32);
                for i in 0..n {
                    let h: [f64; ORDER] = std::array::from_fn(|j| e(s - 1 - j as isize, i));
                    for j in 0..ORDER {
                        b[j] += w * e(s, i) * h[j];
                        for k in 0..=j {
                            a[j][k] += w * h[j] * h[k];
                        }
                    }
                }
            }
            let scale = a[0][0].max(1.0);
            for j in 0..ORDER {
                assert!(
                    (r.b[j] - b[j]).abs() <= 1e-12 * scale,
                    "step {upto}: b[{j}]"
                );
                for k in 0..=j {
                    assert!(
                        (r.a[j][k] - a[j][k]).abs() <= 1e-12 * scale,
                        "step {upto}: A[{j}][{k}] {} against {}",
                        r.a[j][k],
                        a[j][k]
                    );
                }
            }
        }
    }

    /// Two decaying modes follow a recurrence of order 4 exactly, with the
    /// coefficients of (x − λ)(x − λ̄)(x − μ)(x − μ̄): the fit finds them,
    /// and the next error it predicts is the true one to 1e-8 of the
    /// errors' size (the ridge of 1e-12 of the trace and round-off).
    #[test]
    fn two_ringing_modes_are_predicted() {
        let n = 6;
        let (mut r, fits) = feed(n, 30, two_modes);
        let c = fits[29];
        // x⁴ − c₁x³ − c₂x² − c₃x − c₄ = Πₘ (x² − 2ρₘ cos Ωₘ x + ρₘ²).
        let (p1, q1) = (2.0 * 0.97 * 1.0f64.cos(), 0.97f64 * 0.97);
        let (p2, q2) = (2.0 * 0.9 * 2.6f64.cos(), 0.9f64 * 0.9);
        let want = [p1 + p2, -(q1 + q2 + p1 * p2), p1 * q2 + p2 * q1, -q1 * q2];
        for j in 0..ORDER {
            assert!(
                (c[j] - want[j]).abs() < 1e-6,
                "c[{j}] {} against {}",
                c[j],
                want[j]
            );
        }
        let (lags, _) = r.lags_and_last();
        for i in 0..n {
            let predicted: f64 = (0..ORDER).map(|j| c[j] * lags[j][i]).sum();
            let size = two_modes(29, i).abs().max(two_modes(28, i).abs());
            assert!(
                (predicted - two_modes(30, i)).abs() < 1e-8 * size.max(0.1),
                "coordinate {i}: {predicted} against {}",
                two_modes(30, i)
            );
        }
    }

    /// No history (a start) or none that varies leaves the plain
    /// extrapolation; a non-finite error too.
    #[test]
    fn a_singular_or_non_finite_fit_adds_nothing() {
        let (_, fits) = feed(4, 3, |_, _| 0.0);
        assert!(fits.iter().all(|c| *c == [0.0; ORDER]));
        let (_, fits) = feed(4, 6, |k, _| if k == 3 { f64::NAN } else { 1.0 + k as f64 });
        assert!(fits[3..].iter().all(|c| *c == [0.0; ORDER]), "{:?}", fits);
    }

    /// The spectral radius of the Newton iteration's error map,
    /// I − J⁻¹ J_fd, at the committed state (iterate z̈ = the committed
    /// z̈): J⁻¹ by `correct` on unit residuals, J_fd the exact Jacobian of
    /// the residual in z̈ (z = z̃ + β_NΔt² z̈, ż = ż̃ + γΔt z̈) by central
    /// differences. Returns the radius and φ̇.
    fn contraction(c: &mut Coupled, command: f64) -> (f64, f64) {
        let n = c.z.len();
        let Newmark { gamma, beta } = c.scheme;
        let dt = c.dt;
        for i in 0..n {
            c.zt[i] = c.z[i] + dt * c.zd[i] + (0.5 - beta) * dt * dt * c.zdd[i];
            c.zdt[i] = c.zd[i] + (1.0 - gamma) * dt * c.zdd[i];
        }
        let at = |c: &mut Coupled, zdd: &[f64]| {
            c.zddn.copy_from_slice(zdd);
            for i in 0..n {
                c.zn[i] = c.zt[i] + beta * dt * dt * zdd[i];
                c.zdn[i] = c.zdt[i] + gamma * dt * zdd[i];
            }
            c.residual(Which::New, command).unwrap()
        };
        let base = c.zdd.clone();
        let mut exact = DMatrix::zeros(n, n);
        for j in 0..n {
            let h = 1e-4 * base[j].abs().max(1.0);
            let mut side = |sign: f64| {
                let mut x = base.clone();
                x[j] += sign * h;
                at(c, &x);
                c.res.clone()
            };
            let (plus, minus) = (side(1.0), side(-1.0));
            for i in 0..n {
                exact[(i, j)] = (plus[i] - minus[i]) / (2.0 * h);
            }
        }
        let mut inverse = DMatrix::zeros(n, n);
        for j in 0..n {
            let hub = at(c, &base);
            c.res.fill(0.0);
            c.res[j] = -1.0;
            c.correct(&hub).unwrap();
            for i in 0..n {
                inverse[(i, j)] = c.res[i];
            }
        }
        let map = DMatrix::identity(n, n) - inverse * exact;
        let radius = map
            .complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max);
        (radius, c.zd[0])
    }

    /// The Newton matrix against the residual's own Jacobian, on the
    /// paper's mechanism driven by commands. At rest and unloaded every
    /// term it leaves out vanishes (velocity terms, geometric stiffness,
    /// the hub geometry's derivatives, S̃q), so it is the exact Jacobian:
    /// measured 2e-15, bound 1e-10 (the differences' round-off). Moving,
    /// the error contracts per iteration by the documented 10⁻³ or
    /// better; the omissions grow with the motion: measured 8.4e-7 one
    /// tick into 0.01 N·m from rest (φ̇ 0.008 rad/s), 6.0e-6 after 100
    /// ticks of it (0.69 rad/s), 3.8e-5 after 300 ticks of the 1.6-Hz
    /// sine of `examples/ticks ... smooth` (4.1 rad/s), the velocity
    /// terms' φ̇γΔt relative to the mass.
    #[test]
    fn newton_matrix_is_exact_at_rest_and_contracts_moving() {
        let cfg = ModelConfig::paper_max_stiffness()
            .edited(|r| {
                r.formulation = crate::model::config::FormulationKind::Coupled;
                r.torque.source = crate::model::config::TorqueSource::Command;
            })
            .unwrap();
        let run = |ticks: usize, command: &dyn Fn(usize) -> f64| {
            let mut c = Coupled::new(&cfg).unwrap();
            let mut k = 0u64;
            for tick in 0..ticks {
                for _ in 0..100 {
                    k += 1;
                    c.step(k as f64 * c.dt, command(tick)).unwrap();
                }
            }
            contraction(&mut c, command(ticks))
        };
        let (rest, w_rest) = run(3, &|_| 0.0);
        let (turning, w_turning) = run(300, &|k| 0.05 * (k as f64 * 0.01).sin());
        eprintln!("contraction {rest:.2e} at rest, {turning:.2e} at {w_turning:.2} rad/s");
        assert_eq!(w_rest, 0.0, "unloaded, the mechanism stays at rest");
        assert!(rest < 1e-10, "contraction {rest:e} at rest");
        assert!(w_turning.abs() > 2.0, "the crank turns: {w_turning} rad/s");
        assert!(turning < 1e-3, "contraction {turning:e} while turning");
    }
}
