//! The hub coordinates ξ = (φ, p_A, v_A, p_B) and the rod frame they fix.
//!
//! The crank tip A is at R = A(φ) w in the plane, w = (r + p_A, v_A) (its
//! position in the crank frame). The rod's chord frame has its origin at
//! A and its x axis through B, which the guide holds on y = e:
//! R_y + L sin ψ = e with L = l + p_B, cos ψ > 0. So R and ψ are functions
//! of ξ, and with Ṙ = J_R ξ̇, ψ̇ = J_ψ ξ̇:
//!
//! ```text
//! J_R = [A Ĩ w, A eₓ, A e_y, 0],          R̈ = J_R ξ̈ + κ_R,  κ_R = A (−φ̇² w + 2φ̇ Ĩ ẇ)
//! J_ψ = −(J_R,y + sin ψ e_pB)/(L cos ψ),  ψ̈ = J_ψ ξ̈ + κ_ψ,
//! κ_ψ = −(κ_R,y + 2 ṗ_B ψ̇ cos ψ − L ψ̇² sin ψ)/(L cos ψ)
//! ```
//!
//! (differentiating the guide twice). The slider is at x_B = R_x + L cos ψ.

// Small dense kernels index several arrays with the same offsets.
#![allow(clippy::needless_range_loop)]

use crate::mechanism::sin_cos_near;

/// The hub's geometry at (ξ, ξ̇).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Hub {
    /// φ, rad.
    pub phi: f64,
    /// cos φ, sin φ.
    pub cphi: f64,
    /// sin φ.
    pub sphi: f64,
    /// The crank tip in the plane, m.
    pub r: [f64; 2],
    /// Its velocity, m/s.
    pub rd: [f64; 2],
    /// cos ψ, sin ψ of the rod's chord.
    pub cpsi: f64,
    /// sin ψ.
    pub spsi: f64,
    /// ψ̇, rad/s.
    pub psid: f64,
    /// L = l + p_B, m.
    pub len: f64,
    /// ∂R/∂ξ (2 × 4).
    pub jr: [[f64; 4]; 2],
    /// ∂ψ/∂ξ.
    pub jpsi: [f64; 4],
    /// κ_R, m/s².
    pub kr: [f64; 2],
    /// κ_ψ, rad/s².
    pub kpsi: f64,
    /// ∂x_B/∂ξ.
    pub jxb: [f64; 4],
    /// ẋ_B, m/s.
    pub xbd: f64,
    /// x_B, m.
    pub xb: f64,
}

/// An angle with its sine and cosine: the committed crank angle, whose
/// sine and cosine come from libm, and which the next step's iterates
/// reach by angle addition ([`Hub::near`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Angle {
    /// The angle, rad.
    pub phi: f64,
    /// sin φ.
    pub sin: f64,
    /// cos φ.
    pub cos: f64,
}

impl Angle {
    /// `phi` with its sine and cosine from libm.
    pub fn new(phi: f64) -> Self {
        let (sin, cos) = phi.sin_cos();
        Angle { phi, sin, cos }
    }
}

/// Why the hub has no configuration.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the rod cannot reach the guide (sin ψ = {sin_psi})")]
pub struct NoClosure {
    /// The sine the guide asks for.
    pub sin_psi: f64,
}

impl Hub {
    /// The geometry for crank length `r`, rod length `l`, guide offset `e`
    /// at ξ = (φ, p_A, v_A, p_B) and its rates.
    ///
    /// # Errors
    /// [`NoClosure`] if |sin ψ| ≥ 1 (deflections beyond any physical range).
    pub fn new(r: f64, l: f64, e: f64, xi: [f64; 4], xid: [f64; 4]) -> Result<Self, NoClosure> {
        Self::at(r, l, e, xi, xid, &Angle::new(xi[0]))
    }

    /// As [`Hub::new`], with sin φ and cos φ from `base`'s by the angle
    /// addition of [`crate::mechanism::sin_cos_near`] (a step or a Newton
    /// iterate away: no libm call).
    ///
    /// # Errors
    /// As [`Hub::new`].
    pub fn near(
        base: &Angle,
        r: f64,
        l: f64,
        e: f64,
        xi: [f64; 4],
        xid: [f64; 4],
    ) -> Result<Self, NoClosure> {
        let (sin, cos) = sin_cos_near(xi[0], base.phi, base.sin, base.cos);
        Self::with_sin_cos(r, l, e, xi, xid, sin, cos)
    }

    /// As [`Hub::new`], with the sine and cosine of `angle` (its angle
    /// must be ξ's φ).
    ///
    /// # Errors
    /// As [`Hub::new`].
    pub fn at(
        r: f64,
        l: f64,
        e: f64,
        xi: [f64; 4],
        xid: [f64; 4],
        angle: &Angle,
    ) -> Result<Self, NoClosure> {
        debug_assert_eq!(angle.phi.to_bits(), xi[0].to_bits());
        Self::with_sin_cos(r, l, e, xi, xid, angle.sin, angle.cos)
    }

    /// sin ψ of the rod's chord at ξ (for crank length `r`, rod length
    /// `l`, guide offset `e`), given sin φ and cos φ: the guide's closure
    /// alone, without the rest of the geometry.
    ///
    /// # Errors
    /// [`NoClosure`] if |sin ψ| ≥ 1.
    pub fn closure(
        r: f64,
        l: f64,
        e: f64,
        xi: &[f64; 4],
        sphi: f64,
        cphi: f64,
    ) -> Result<f64, NoClosure> {
        // The crank tip's height: the y row of A(φ) w, w = (r + p_A, v_A).
        let tip_y = sphi * (r + xi[1]) + cphi * xi[2];
        let spsi = (e - tip_y) / (l + xi[3]);
        if spsi.is_nan() || spsi.abs() >= 1.0 {
            return Err(NoClosure { sin_psi: spsi });
        }
        Ok(spsi)
    }

    fn with_sin_cos(
        r: f64,
        l: f64,
        e: f64,
        xi: [f64; 4],
        xid: [f64; 4],
        sphi: f64,
        cphi: f64,
    ) -> Result<Self, NoClosure> {
        let spsi = Self::closure(r, l, e, &xi, sphi, cphi)?;
        let w = [r + xi[1], xi[2]];
        let wd = [xid[1], xid[2]];
        let rot = |v: [f64; 2]| [cphi * v[0] - sphi * v[1], sphi * v[0] + cphi * v[1]];
        let pos = rot(w);
        let iw = [-w[1], w[0]]; // Ĩ w
        let a_iw = rot(iw);
        let jr = [[a_iw[0], cphi, -sphi, 0.0], [a_iw[1], sphi, cphi, 0.0]];
        let rd = [
            jr[0][0] * xid[0] + jr[0][1] * xid[1] + jr[0][2] * xid[2],
            jr[1][0] * xid[0] + jr[1][1] * xid[1] + jr[1][2] * xid[2],
        ];
        let wdot2 = xid[0] * xid[0];
        let kr_local = [
            -wdot2 * w[0] - 2.0 * xid[0] * wd[1],
            -wdot2 * w[1] + 2.0 * xid[0] * wd[0],
        ];
        let kr = rot(kr_local);
        let len = l + xi[3];
        let cpsi = (1.0 - spsi * spsi).sqrt();
        let lc = len * cpsi;
        let jpsi = [-jr[1][0] / lc, -jr[1][1] / lc, -jr[1][2] / lc, -spsi / lc];
        let psid = jpsi.iter().zip(&xid).map(|(a, b)| a * b).sum::<f64>();
        let kpsi = -(kr[1] + 2.0 * xid[3] * psid * cpsi - len * psid * psid * spsi) / lc;
        let mut jxb = [0.0; 4];
        for k in 0..4 {
            jxb[k] = jr[0][k] - len * spsi * jpsi[k];
        }
        jxb[3] += cpsi;
        let xbd = jxb.iter().zip(&xid).map(|(a, b)| a * b).sum::<f64>();
        Ok(Hub {
            phi: xi[0],
            cphi,
            sphi,
            r: pos,
            rd,
            cpsi,
            spsi,
            psid,
            len,
            jr,
            jpsi,
            kr,
            kpsi,
            jxb,
            xbd,
            xb: pos[0] + len * cpsi,
        })
    }

    /// R̈ for hub accelerations ξ̈.
    pub fn rdd(&self, xidd: &[f64; 4]) -> [f64; 2] {
        let row = |j: &[f64; 4]| j.iter().zip(xidd).map(|(a, b)| a * b).sum::<f64>();
        [row(&self.jr[0]) + self.kr[0], row(&self.jr[1]) + self.kr[1]]
    }

    /// ψ̈ for hub accelerations ξ̈.
    pub fn psidd(&self, xidd: &[f64; 4]) -> f64 {
        self.jpsi.iter().zip(xidd).map(|(a, b)| a * b).sum::<f64>() + self.kpsi
    }

    /// A global vector in the rod frame: A(ψ)ᵀ v.
    pub fn to_rod(&self, v: [f64; 2]) -> [f64; 2] {
        [
            self.cpsi * v[0] + self.spsi * v[1],
            -self.spsi * v[0] + self.cpsi * v[1],
        ]
    }

    /// A rod-frame vector in the plane: A(ψ) v.
    pub fn from_rod(&self, v: [f64; 2]) -> [f64; 2] {
        [
            self.cpsi * v[0] - self.spsi * v[1],
            self.spsi * v[0] + self.cpsi * v[1],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Jacobians and κ terms against finite differences of the
    /// geometry along a smooth path ξ(t).
    #[test]
    fn rates_and_accelerations_match_differences() {
        let (r, l, e) = (0.1, 0.4, 0.02);
        let path = |t: f64| {
            [
                0.7 + 30.0 * t + 400.0 * t * t,
                1e-4 * (50.0 * t).sin(),
                2e-4 * (80.0 * t).cos(),
                -3e-4 * (60.0 * t).sin(),
            ]
        };
        let h = 1e-5;
        let at = |t: f64| {
            let (a, b, c) = (path(t - h), path(t), path(t + h));
            let xid: [f64; 4] = std::array::from_fn(|k| (c[k] - a[k]) / (2.0 * h));
            let xidd: [f64; 4] = std::array::from_fn(|k| (c[k] - 2.0 * b[k] + a[k]) / (h * h));
            (b, xid, xidd)
        };
        let t = 0.013;
        let (xi, xid, xidd) = at(t);
        let hub = Hub::new(r, l, e, xi, xid).unwrap();
        // The guide holds: R_y + L sin ψ = e.
        assert!((hub.r[1] + hub.len * hub.spsi - e).abs() < 1e-15);
        let psi = |t: f64| {
            let (x, d, _) = at(t);
            let hb = Hub::new(r, l, e, x, d).unwrap();
            (hb.spsi.atan2(hb.cpsi), hb.r, hb.xb)
        };
        let (p0, r0, x0) = psi(t - h);
        let (p1, r1, x1) = psi(t);
        let (p2, r2, x2) = psi(t + h);
        let d1 = |a: f64, b: f64| (b - a) / (2.0 * h);
        let d2 = |a: f64, b: f64, c: f64| (c - 2.0 * b + a) / (h * h);
        assert!((hub.psid - d1(p0, p2)).abs() < 1e-6 * hub.psid.abs().max(1.0));
        assert!((hub.xbd - d1(x0, x2)).abs() < 1e-6);
        for k in 0..2 {
            assert!((hub.rd[k] - d1(r0[k], r2[k])).abs() < 1e-6);
            assert!(
                (hub.rdd(&xidd)[k] - d2(r0[k], r1[k], r2[k])).abs() < 1e-3,
                "R̈ {k}"
            );
        }
        let psidd = d2(p0, p1, p2);
        assert!(
            (hub.psidd(&xidd) - psidd).abs() < 1e-3 * psidd.abs().max(1.0),
            "ψ̈"
        );
        let _ = x1;
    }

    /// A hub from a nearby one's sin φ, cos φ equals the direct one to a
    /// few ulps (the series' truncation is below half an ulp; its terms and
    /// the angle addition round), and past NEAR is the direct one.
    #[test]
    fn near_hub_is_the_direct_one_to_round_off() {
        let (r, l, e) = (0.1, 0.4, 0.01);
        let xid = [30.0, 1e-3, -2e-3, 5e-4];
        for phi0 in [0.0, 0.7, 2.0, -2.9, 4.4] {
            let xi0 = [phi0, 1e-6, -2e-5, 3e-6];
            let base = Angle::new(xi0[0]);
            for d in [1e-9, -3e-6, 3e-4, -0.02, 0.049, 0.06] {
                let xi = [phi0 + d, 2e-6, -1e-5, 4e-6];
                let (a, b) = (
                    Hub::near(&base, r, l, e, xi, xid).unwrap(),
                    Hub::new(r, l, e, xi, xid).unwrap(),
                );
                if d.abs() > crate::mechanism::NEAR {
                    assert_eq!(a, b);
                    continue;
                }
                let close = |x: f64, y: f64| (x - y).abs() <= 4.0 * f64::EPSILON * y.abs().max(1.0);
                assert!(
                    close(a.sphi, b.sphi) && close(a.cphi, b.cphi),
                    "φ₀ {phi0}, δ {d}"
                );
                assert!(close(a.spsi, b.spsi) && close(a.xb, b.xb) && close(a.psid, b.psid));
            }
        }
    }
}
