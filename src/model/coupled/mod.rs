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
//! or after [`MAX_ITERATIONS`]; a step whose iterations are used up with
//! corrections that grow, or that leave more than the loosest tolerance
//! would (10⁻³), fails instead of committing an unconverged state (a step
//! too large for the motion: with the period correction at 6·10⁻⁴ s from
//! rest the third step leaves 6.7 % of the largest acceleration, and the
//! fourth would diverge). θ is measured whenever a step takes a second
//! iteration, and at least every 100 steps. On the paper's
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
//! The files follow the concepts: `step` holds the state and the step
//! (Newmark's update, the Newton loop and its stopping rule, the start
//! and the consistent initial accelerations), `residual` the equations of
//! motion, `newton` the Newton matrix with its condensation, `ringing`
//! the learnt part of Newton's start, and `modal` the linearisation
//! about rest (natural modes, energy). They are `impl Coupled` blocks
//! over the private state declared here: a child module sees its
//! parent's private fields. The bodies' kernels and the joint geometry
//! are in [`body`] and [`hub`].

// Small dense kernels index several arrays with the same offsets.
#![allow(clippy::needless_range_loop)]

pub mod body;
pub mod hub;
mod modal;
mod newton;
mod residual;
mod ringing;
mod step;

pub use self::body::Terms;
use self::body::{Body, Forces};
use self::hub::Angle;
use self::ringing::Ringing;
use super::config::LoadConfig;
use super::state::NodeInfo;
use crate::fem::system::Rayleigh;
use crate::mechanism::TorqueLaw;
use crate::solver::condensed::Condensed;
use crate::solver::newmark::Newmark;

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

/// A step that used up its iterations fails
/// ([`crate::model::StepError::NotConverged`]) where the corrections still
/// to come exceed this × the stopping rule's scale, or grow: the loosest
/// Newton tolerance a config may set (`newton_tolerance`).
const NOT_CONVERGED: f64 = 1e-3;

/// A step re-measures the contraction with a second iteration at least
/// this often.
const THETA_AGE: u32 = 100;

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
    /// The period-correcting mass ΔM = M′ − M ([`crate::solver::period`]),
    /// where the config asks for it: its nonzero rows (the bending
    /// coordinates, link-local) and ΔM over them (row-major, exactly
    /// symmetric; the rest of ΔM is zero). Empty without the correction.
    dm_rows: Vec<usize>,
    dm_sub: Vec<f64>,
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
    /// Generalized-α's algorithmic accelerations (unused where plain).
    zalg: Vec<f64>,
    /// The part of Newton's start that learns a ringing mode.
    ringing: Ringing,
    zt: Vec<f64>,
    zdt: Vec<f64>,
    zn: Vec<f64>,
    zdn: Vec<f64>,
    zddn: Vec<f64>,
    res: Vec<f64>,
    /// Scratch: ΔM q̈ over a link's corrected rows.
    dmq: Vec<f64>,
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

impl Part {
    /// The link's coordinates within z.
    fn coords<'a>(&self, z: &'a [f64]) -> &'a [f64] {
        &z[self.offset..self.offset + self.body.n]
    }

    /// The period correction's ΔM entry by entry, (i, j, ΔMᵢⱼ) over the
    /// link's coordinates, row by row; nothing without the correction.
    /// For the checks (`energy`): the residual keeps its own order.
    fn dm_entries(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        let rows = &self.dm_rows;
        self.dm_sub
            .chunks_exact(rows.len().max(1))
            .zip(rows)
            .flat_map(move |(sub, &i)| sub.iter().zip(rows).map(move |(&d, &j)| (i, j, d)))
    }
}
