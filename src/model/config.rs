//! The physics of one simulation, checked once: the two links, the slider,
//! damping, the torque law, the mesh, the time step and the initial state.
//!
//! [`RawModel`] mirrors the YAML keys one to one (it is what a parameter
//! file holds under `ros__parameters`, minus the node's own `node:` map,
//! which the ROS layer owns); [`ModelConfig`] is a `RawModel` that passed
//! every rule, and can only be made by [`ModelConfig::try_from`] (or the
//! presets), so no unchecked value reaches the engine. Read it through
//! `Deref`; change it with [`ModelConfig::edited`], which checks again.
//!
//! The paper's mechanism (Table 1) is built in: [`ModelConfig::paper_max_stiffness`]
//! and [`ModelConfig::paper_min_stiffness`]; `config/paper-*.yaml` hold the
//! same numbers (a test keeps them equal).

use serde::{Deserialize, Serialize};

use crate::fem::beam::BeamProps;
use crate::fem::system::Rayleigh;
use crate::mechanism::TorqueLaw;
use crate::solver::newmark::Newmark;

/// A value that breaks a physical or numerical rule, with the key at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("config key `{key}` = {value}: {rule}")]
pub struct InvalidConfig {
    /// Dotted parameter name.
    pub key: String,
    /// The value given.
    pub value: String,
    /// The rule it breaks.
    pub rule: String,
}

/// Where the torque on the crank comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TorqueSource {
    /// The paper's law (eq. 13) alone; commands are ignored.
    Law,
    /// The torque supplied per step (a command) alone.
    Command,
    /// The law plus the supplied torque.
    LawPlusCommand,
}

impl TorqueSource {
    /// Whether the law contributes.
    pub fn uses_law(self) -> bool {
        matches!(self, TorqueSource::Law | TorqueSource::LawPlusCommand)
    }

    /// Whether the supplied torque contributes.
    pub fn uses_command(self) -> bool {
        matches!(self, TorqueSource::Command | TorqueSource::LawPlusCommand)
    }

    /// The name used in config files and messages.
    pub fn as_str(self) -> &'static str {
        match self {
            TorqueSource::Law => "law",
            TorqueSource::Command => "command",
            TorqueSource::LawPlusCommand => "law_plus_command",
        }
    }
}

/// Which formulation of the dynamics runs (`formulation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FormulationKind {
    /// The paper's kineto-elastodynamic model: the rigid motion drives the
    /// elastic response one way (the default: the paper's results).
    #[default]
    Ked,
    /// Rigid and elastic motion solved together: the drive feels the links.
    Coupled,
}

impl FormulationKind {
    /// The name used in config files and messages.
    pub fn as_str(self) -> &'static str {
        match self {
            FormulationKind::Ked => "ked",
            FormulationKind::Coupled => "coupled",
        }
    }
}

/// `load.*`: what the mechanism drives, so that a run can reach a steady
/// state. All zero by default: the paper's case has no friction and no
/// load.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LoadConfig {
    /// Viscous friction at the crank bearing, N·m·s/rad (torque −c φ̇).
    #[serde(default)]
    pub crank_viscous: f64,
    /// Viscous friction at the slider guide, N·s/m (force −c ẋ_B).
    #[serde(default)]
    pub slider_viscous: f64,
    /// A constant force on the slider along +x, N.
    #[serde(default)]
    pub slider_force: f64,
}

/// A uniform link: a straight Euler-Bernoulli beam (`crank.*`, `rod.*`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// Length, m.
    pub length: f64,
    /// Cross-section area, m².
    pub area: f64,
    /// Second moment of area, m⁴.
    pub second_moment: f64,
    /// Young's modulus, Pa.
    pub youngs_modulus: f64,
    /// Density, kg/m³.
    pub density: f64,
    /// Yield strength (0.2 % proof stress), Pa: where the outer fibre's
    /// strain reaches it, the link would yield ([`super::strength`]).
    #[serde(default = "default_yield_strength")]
    pub yield_strength: f64,
}

/// Aluminium 6061-T6, the usual alloy of such tubes: tensile yield
/// strength 276 MPa (ASM Aerospace Specification Metals, "Aluminum
/// 6061-T6; 6061-T651" data sheet; ASTM B221 guarantees at least 240 MPa).
/// With the paper's E = 71 GPa the yield strain is 3.9·10⁻³.
pub const YIELD_STRENGTH_6061_T6: f64 = 276e6;

fn default_yield_strength() -> f64 {
    YIELD_STRENGTH_6061_T6
}

impl LinkConfig {
    /// Section and material for the beam element.
    pub fn props(&self) -> BeamProps {
        BeamProps {
            area: self.area,
            second_moment: self.second_moment,
            youngs_modulus: self.youngs_modulus,
            density: self.density,
        }
    }
}

/// `slider.*`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SliderConfig {
    /// Mass at B, kg (paper: 0.2).
    pub mass: f64,
    /// The slider runs on y = offset, m (default 0: the paper's guide
    /// passes through the crank pivot).
    #[serde(default)]
    pub offset: f64,
}

/// `damping.*`: Rayleigh C = αM + βK.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DampingConfig {
    /// α, 1/s (default 0: eq. 7 has no mass-proportional term).
    #[serde(default)]
    pub alpha: f64,
    /// β, s (paper: 9.03·10⁻⁷).
    pub beta: f64,
}

/// `torque.*`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueConfig {
    /// Where the torque comes from.
    pub source: TorqueSource,
    /// M_t0 of eq. 13, N·m.
    pub mt0: f64,
    /// M_t1 of eq. 13, N·m.
    pub mt1: f64,
}

/// `mesh.*`: elements per link.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MeshConfig {
    /// Crank elements, ≥ 1.
    pub n_crank: i64,
    /// Rod elements, ≥ 2 and even (a node at the midspan).
    pub n_rod: i64,
}

/// `initial.*`: the crank's initial state (elastic state starts at zero).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    /// Crank angle, rad (default 0, the paper's zero initial conditions).
    #[serde(default)]
    pub angle: f64,
    /// Crank speed, rad/s (default 0).
    #[serde(default)]
    pub speed: f64,
}

/// The model keys as written in a parameter file, unchecked.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawModel {
    /// The crank O–A.
    pub crank: LinkConfig,
    /// The connecting rod A–B.
    pub rod: LinkConfig,
    /// The slider at B.
    pub slider: SliderConfig,
    /// Rayleigh damping.
    pub damping: DampingConfig,
    /// The drive torque.
    pub torque: TorqueConfig,
    /// The finite element mesh.
    pub mesh: MeshConfig,
    /// Solver time step, s.
    pub dt: f64,
    /// The elastic integrator's spectral radius at infinite frequency,
    /// ρ∞ of generalized-α (Chung–Hulbert, in Arnold and Brüls' Newmark
    /// form): 1 (the default) is Newmark's average acceleration, no
    /// numerical damping; below 1, modes far above what the step resolves
    /// decay by ρ∞ a step, and the rule stays second order.
    #[serde(default = "newmark_radius")]
    pub spectral_radius: f64,
    /// The coupled formulation's rod takes the algorithmic mass
    /// M − (Δt²/6) K (M + ¼Δt² K)⁻¹ M over its bending coordinates
    /// ([`crate::solver::period`]), which cancels Newmark's period
    /// elongation of the resolved modes to the next order (docs/engine.md);
    /// false (the default) is the plain rule. Needs `formulation: coupled`
    /// and `spectral_radius: 1`.
    #[serde(default)]
    pub period_correction: bool,
    /// The coupled formulation's Newton tolerance: a step stops iterating
    /// when the corrections still to come are at most this × max(‖z̈‖∞, 1)
    /// (SI units; see [`crate::model::coupled`]). Absent: 10⁻⁹, which
    /// leaves ~10⁻¹² rad in φ. A looser one buys speed at large steps,
    /// where the rule's own error is far larger: at 1/3000 s with the
    /// period correction 10⁻⁶ takes 1.5 iterations a step instead of 2.5
    /// and moves mid_defl by 3.9·10⁻⁴ of its peak, against the step's own
    /// 7.9·10⁻⁴ (tests/coupled.rs). From 10⁻¹² to 10⁻³; coupled only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub newton_tolerance: Option<f64>,
    /// Initial crank state.
    #[serde(default)]
    pub initial: InitialConfig,
    /// Which formulation runs.
    #[serde(default)]
    pub formulation: FormulationKind,
    /// Friction and load.
    #[serde(default)]
    pub load: LoadConfig,
}

/// `spectral_radius`'s default: Newmark's average acceleration.
fn newmark_radius() -> f64 {
    1.0
}

/// A checked [`RawModel`] (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct ModelConfig {
    raw: RawModel,
}

impl std::ops::Deref for ModelConfig {
    type Target = RawModel;
    fn deref(&self) -> &RawModel {
        &self.raw
    }
}

impl InvalidConfig {
    /// The value `value` of `key` breaks `rule`.
    pub fn new(key: &str, value: impl ToString, rule: &str) -> Self {
        InvalidConfig {
            key: key.to_string(),
            value: value.to_string(),
            rule: rule.to_string(),
        }
    }
}

fn invalid(key: &str, value: impl ToString, rule: &str) -> InvalidConfig {
    InvalidConfig::new(key, value, rule)
}

fn finite(key: &str, v: f64) -> Result<f64, InvalidConfig> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(key, v, "must be a finite number"))
    }
}

fn positive(key: &str, v: f64) -> Result<f64, InvalidConfig> {
    if finite(key, v)? > 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, v, "must be positive"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<f64, InvalidConfig> {
    if finite(key, v)? >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, v, "must be zero or positive"))
    }
}

fn check_link(name: &str, l: &LinkConfig) -> Result<(), InvalidConfig> {
    positive(&format!("{name}.length"), l.length)?;
    positive(&format!("{name}.area"), l.area)?;
    positive(&format!("{name}.second_moment"), l.second_moment)?;
    positive(&format!("{name}.youngs_modulus"), l.youngs_modulus)?;
    positive(&format!("{name}.density"), l.density)?;
    positive(&format!("{name}.yield_strength"), l.yield_strength)?;
    Ok(())
}

impl TryFrom<RawModel> for ModelConfig {
    type Error = InvalidConfig;

    fn try_from(raw: RawModel) -> Result<Self, InvalidConfig> {
        check_link("crank", &raw.crank)?;
        check_link("rod", &raw.rod)?;
        non_negative("slider.mass", raw.slider.mass)?;
        let e = finite("slider.offset", raw.slider.offset)?;
        if raw.crank.length + e.abs() >= raw.rod.length {
            return Err(invalid(
                "rod.length",
                raw.rod.length,
                &format!(
                    "must exceed crank.length + |slider.offset| = {} so that the crank turns fully",
                    raw.crank.length + e.abs()
                ),
            ));
        }
        non_negative("damping.alpha", raw.damping.alpha)?;
        non_negative("damping.beta", raw.damping.beta)?;
        finite("torque.mt0", raw.torque.mt0)?;
        finite("torque.mt1", raw.torque.mt1)?;
        if !(1..=10_000).contains(&raw.mesh.n_crank) {
            return Err(invalid(
                "mesh.n_crank",
                raw.mesh.n_crank,
                "must be an integer from 1 to 10000",
            ));
        }
        if !(2..=10_000).contains(&raw.mesh.n_rod) || raw.mesh.n_rod % 2 != 0 {
            return Err(invalid(
                "mesh.n_rod",
                raw.mesh.n_rod,
                "must be an even integer from 2 to 10000 (a node must sit at the rod's midspan)",
            ));
        }
        positive("dt", raw.dt)?;
        if raw.dt > 1e-2 {
            return Err(invalid(
                "dt",
                raw.dt,
                "must be at most 0.01 s (the rigid motion's RK4 and the elastic response need small steps)",
            ));
        }
        if !(0.0..=1.0).contains(&raw.spectral_radius) {
            return Err(invalid(
                "spectral_radius",
                raw.spectral_radius,
                "must be from 0 to 1 (1: Newmark's average acceleration, no numerical damping)",
            ));
        }
        if raw.period_correction && raw.formulation != FormulationKind::Coupled {
            return Err(invalid(
                "period_correction",
                raw.period_correction,
                "needs formulation: coupled (KED's error is its model's, not its step's)",
            ));
        }
        if raw.period_correction && raw.spectral_radius != 1.0 {
            return Err(invalid(
                "period_correction",
                raw.period_correction,
                "needs spectral_radius: 1 (its coefficient is Newmark's average acceleration's period error)",
            ));
        }
        if let Some(t) = raw.newton_tolerance {
            if raw.formulation != FormulationKind::Coupled {
                return Err(invalid(
                    "newton_tolerance",
                    t,
                    "needs formulation: coupled (KED's step solves a linear system, without iterations)",
                ));
            }
            if !(1e-12..=1e-3).contains(&t) {
                return Err(invalid(
                    "newton_tolerance",
                    t,
                    "must be from 1e-12 to 1e-3 (relative to the largest acceleration)",
                ));
            }
        }
        finite("initial.angle", raw.initial.angle)?;
        finite("initial.speed", raw.initial.speed)?;
        non_negative("load.crank_viscous", raw.load.crank_viscous)?;
        non_negative("load.slider_viscous", raw.load.slider_viscous)?;
        finite("load.slider_force", raw.load.slider_force)?;
        Ok(ModelConfig { raw })
    }
}

/// The paper's Table 1 and section 3, the values the presets are built from.
pub mod paper {
    /// Crank length, m.
    pub const CRANK_LENGTH: f64 = 0.1;
    /// Crank (nominal) section: area m², second moment m⁴.
    pub const CRANK_SECTION: (f64, f64) = (1.107e-3, 1.775e-7);
    /// Rod length, m.
    pub const ROD_LENGTH: f64 = 0.4;
    /// Rod section at minimal stiffness: area m², second moment m⁴.
    pub const ROD_SECTION_MIN: (f64, f64) = (1.169e-4, 2.584e-9);
    /// Rod section at maximal stiffness: area m², second moment m⁴.
    pub const ROD_SECTION_MAX: (f64, f64) = (1.225e-4, 2.726e-9);
    /// Young's modulus of both links, Pa (aluminium).
    pub const YOUNGS_MODULUS: f64 = 0.71e11;
    /// Density of both links, kg/m³.
    pub const DENSITY: f64 = 2710.0;
    /// "At point 4 there is attached mass m = 0.2 kg".
    pub const SLIDER_MASS: f64 = 0.2;
    /// Stiffness-proportional damping β, s (section 3).
    pub const BETA: f64 = 9.03e-7;
    /// M_t0 and M_t1 of eq. 13, N·m.
    pub const TORQUE: (f64, f64) = (0.1, 0.1);
    /// The solver step of the presets, s: 420 steps per period of the
    /// first mode (238 Hz); the implicit integrator stays stable for the
    /// 34 kHz axial mode (ωΔt = 2.1).
    pub const DT: f64 = 1.0e-5;
}

impl ModelConfig {
    /// The paper's mechanism with the rod section `(area, second_moment)`:
    /// one crank element and two rod elements, the law of eq. 13 alone,
    /// zero initial conditions.
    fn paper(rod_section: (f64, f64)) -> Self {
        let link = |length: f64, (area, second_moment): (f64, f64)| LinkConfig {
            length,
            area,
            second_moment,
            youngs_modulus: paper::YOUNGS_MODULUS,
            density: paper::DENSITY,
            // The paper names no alloy or strength.
            yield_strength: YIELD_STRENGTH_6061_T6,
        };
        let raw = RawModel {
            crank: link(paper::CRANK_LENGTH, paper::CRANK_SECTION),
            rod: link(paper::ROD_LENGTH, rod_section),
            slider: SliderConfig {
                mass: paper::SLIDER_MASS,
                offset: 0.0,
            },
            damping: DampingConfig {
                alpha: 0.0,
                beta: paper::BETA,
            },
            torque: TorqueConfig {
                source: TorqueSource::Law,
                mt0: paper::TORQUE.0,
                mt1: paper::TORQUE.1,
            },
            mesh: MeshConfig {
                n_crank: 1,
                n_rod: 2,
            },
            dt: paper::DT,
            spectral_radius: 1.0,
            period_correction: false,
            newton_tolerance: None,
            initial: InitialConfig::default(),
            formulation: FormulationKind::Ked,
            load: LoadConfig::default(),
        };
        ModelConfig::try_from(raw).expect("the paper's values pass the checks (tested)")
    }

    /// The paper's mechanism, rod at the maximal stiffness its tolerances
    /// admit (Table 1, config/paper-max-stiffness.yaml).
    pub fn paper_max_stiffness() -> Self {
        Self::paper(paper::ROD_SECTION_MAX)
    }

    /// The paper's mechanism, rod at the minimal stiffness
    /// (config/paper-min-stiffness.yaml).
    pub fn paper_min_stiffness() -> Self {
        Self::paper(paper::ROD_SECTION_MIN)
    }

    /// The unchecked values, to edit and check again.
    pub fn to_raw(&self) -> RawModel {
        self.raw.clone()
    }

    /// This config with `edit` applied, checked again.
    ///
    /// # Errors
    /// [`InvalidConfig`] if the edited values break a rule.
    pub fn edited(&self, edit: impl FnOnce(&mut RawModel)) -> Result<Self, InvalidConfig> {
        let mut raw = self.to_raw();
        edit(&mut raw);
        ModelConfig::try_from(raw)
    }

    /// Crank elements.
    pub fn n_crank(&self) -> usize {
        self.raw.mesh.n_crank as usize
    }

    /// Rod elements (even).
    pub fn n_rod(&self) -> usize {
        self.raw.mesh.n_rod as usize
    }

    /// The largest rod midspan deflection the small-strain theory of both
    /// formulations is used for, m: 1 % of the rod's length. Beyond it the
    /// linear strain of eq. 5 (and, in KED, the frozen link frames) are no
    /// longer a good model: bending strains reach ~1e-3 and the chord
    /// shortens by ~(8/3)(δ/l)² ≈ 3e-4 of l, the size of the elastic axial
    /// deformation itself.
    pub fn deflection_limit(&self) -> f64 {
        0.01 * self.raw.rod.length
    }

    /// The elastic integrator's rule: generalized-α at `spectral_radius`
    /// (Newmark's average acceleration at 1).
    pub fn scheme(&self) -> Newmark {
        Newmark::generalized_alpha(self.raw.spectral_radius)
    }

    /// The coupled formulation's Newton tolerance, if the config sets one.
    pub fn newton_tolerance(&self) -> Option<f64> {
        self.raw.newton_tolerance
    }

    /// Whether the coupled links take the period-correcting mass.
    pub fn period_correction(&self) -> bool {
        self.raw.period_correction
    }

    /// Rayleigh damping.
    pub fn rayleigh(&self) -> Rayleigh {
        Rayleigh {
            alpha: self.raw.damping.alpha,
            beta: self.raw.damping.beta,
        }
    }

    /// The torque law as the engine applies it: eq. 13 when the source
    /// includes the law, zero otherwise (resolved once, not per call).
    pub fn applied_law(&self) -> TorqueLaw {
        if self.raw.torque.source.uses_law() {
            TorqueLaw {
                mt0: self.raw.torque.mt0,
                mt1: self.raw.torque.mt1,
            }
        } else {
            TorqueLaw { mt0: 0.0, mt1: 0.0 }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_hold_table_1() {
        let max = ModelConfig::paper_max_stiffness();
        let min = ModelConfig::paper_min_stiffness();
        assert_eq!(max.crank, min.crank);
        assert_eq!(max.crank.area, 1.107e-3);
        assert_eq!(max.crank.second_moment, 1.775e-7);
        assert_eq!(max.rod.area, 1.225e-4);
        assert_eq!(max.rod.second_moment, 2.726e-9);
        assert_eq!(min.rod.area, 1.169e-4);
        assert_eq!(min.rod.second_moment, 2.584e-9);
        assert_eq!(max.damping.beta, 9.03e-7);
        assert_eq!((max.torque.mt0, max.torque.mt1), (0.1, 0.1));
        assert_eq!(max.slider.mass, 0.2);
        assert_eq!((max.n_crank(), max.n_rod()), (1, 2));
    }

    #[test]
    fn impossible_values_name_their_key() {
        let base = ModelConfig::paper_max_stiffness();
        type Edit = fn(&mut RawModel);
        let cases: [(Edit, &str); 22] = [
            (|r| r.crank.length = -0.1, "crank.length"),
            (|r| r.rod.area = 0.0, "rod.area"),
            (|r| r.rod.youngs_modulus = f64::NAN, "rod.youngs_modulus"),
            (|r| r.rod.length = 0.1, "rod.length"),
            (|r| r.slider.offset = 0.35, "rod.length"),
            (|r| r.mesh.n_rod = 3, "mesh.n_rod"),
            (|r| r.mesh.n_crank = 0, "mesh.n_crank"),
            (|r| r.dt = 0.0, "dt"),
            (|r| r.dt = -1e-5, "dt"),
            (|r| r.spectral_radius = 1.5, "spectral_radius"),
            (|r| r.spectral_radius = -0.1, "spectral_radius"),
            (|r| r.spectral_radius = f64::NAN, "spectral_radius"),
            (|r| r.period_correction = true, "period_correction"),
            (
                |r| {
                    r.period_correction = true;
                    r.formulation = FormulationKind::Coupled;
                    r.spectral_radius = 0.8;
                },
                "period_correction",
            ),
            (|r| r.newton_tolerance = Some(1e-6), "newton_tolerance"),
            (
                |r| {
                    r.formulation = FormulationKind::Coupled;
                    r.newton_tolerance = Some(0.0);
                },
                "newton_tolerance",
            ),
            (
                |r| {
                    r.formulation = FormulationKind::Coupled;
                    r.newton_tolerance = Some(f64::NAN);
                },
                "newton_tolerance",
            ),
            (
                |r| {
                    r.formulation = FormulationKind::Coupled;
                    r.newton_tolerance = Some(1e-2);
                },
                "newton_tolerance",
            ),
            (|r| r.damping.beta = -1.0, "damping.beta"),
            (|r| r.slider.mass = -0.2, "slider.mass"),
            (|r| r.load.crank_viscous = -1e-3, "load.crank_viscous"),
            (|r| r.load.slider_force = f64::INFINITY, "load.slider_force"),
        ];
        for (edit, named) in cases {
            let err = base.edited(edit).unwrap_err();
            assert_eq!(err.key, named, "{err}");
        }
    }

    #[test]
    fn the_law_is_resolved_once_from_the_source() {
        let law = ModelConfig::paper_max_stiffness();
        assert_eq!(law.applied_law(), TorqueLaw { mt0: 0.1, mt1: 0.1 });
        let cmd = law
            .edited(|r| r.torque.source = TorqueSource::Command)
            .unwrap();
        assert_eq!(cmd.applied_law(), TorqueLaw { mt0: 0.0, mt1: 0.0 });
    }
}
