//! The residual of the coupled equations of motion.
//!
//! The equations are the virtual-work projection of the two bodies'
//! Newton–Euler equations onto z = (φ, q_crank, q_rod):
//!
//!   res(z, ż, z̈) = f_inertial + f_elastic + f_damping − f_applied = 0.
//!
//! Each link's forces come from [`super::body`] in its own frame: the
//! crank's, clamped at O, turns with ω = φ̇, α = φ̈; the rod's chord frame
//! at the crank tip A turns with ψ̇, ψ̈ and moves with A's acceleration
//! r̈_A (from [`super::hub`]). The elastic rows are the links' own. The
//! hub rows ξ = (φ, p_A, v_A, p_B) add the rod's frame forces through
//! the joint's Jacobians, J_Rᵀ f_R + J_ψᵀ f_ψ, and subtract the applied
//! forces: on φ the drive torque τ(φ) + u − c_φ φ̇ (the torque law, the
//! command, bearing friction), and on the slider (F − c_x ẋ_B) ∂x_B/∂ξ.

use super::body::{Body, FrameMotion, HELD};
use super::hub::{self, Hub};
use super::Coupled;

impl Coupled {
    /// The hub coordinates and rates of a state.
    pub(super) fn xi(&self, z: &[f64], zd: &[f64]) -> ([f64; 4], [f64; 4]) {
        (self.hub_at.map(|i| z[i]), self.hub_at.map(|i| zd[i]))
    }

    /// The committed state's hub, from the committed angle (the guide
    /// closed there: checked when it was committed).
    pub(super) fn committed_hub(&self) -> Result<Hub, hub::NoClosure> {
        let (xi, xid) = self.xi(&self.z, &self.zd);
        Hub::at(self.r, self.l, self.e, xi, xid, &self.angle)
    }

    /// The drive torque at crank angle φ for the command.
    pub(super) fn torque(&self, phi: f64, command: f64) -> f64 {
        self.law.at_sin(phi.sin()) + command
    }

    /// The residual of the equations of motion at (z, ż, z̈): inertial,
    /// elastic and damping forces minus the applied ones, in z's order.
    /// Writes it into `res` and returns the hub geometry.
    pub(super) fn residual(&mut self, which: Which, command: f64) -> Result<Hub, hub::NoClosure> {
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
        // The period-correcting mass's part of the inertia, ΔM q̈, over
        // its nonzero rows: by columns (ΔM is symmetric), each row's sum
        // in the order of its columns, as a row's dot product would take
        // it, but every row at once (the rows are independent lanes).
        for part in [cp, rp] {
            let rows = &part.dm_rows;
            let m = rows.len();
            if m == 0 {
                continue;
            }
            let q = &zdd[part.offset..part.offset + part.body.n];
            let acc = &mut self.dmq[..m];
            acc.fill(-0.0);
            for (col, &j) in part.dm_sub.chunks_exact(m).zip(rows) {
                let qj = q[j];
                for (a, &d) in acc.iter_mut().zip(col) {
                    *a += d * qj;
                }
            }
            for (&i, &a) in rows.iter().zip(acc.iter()) {
                res[part.offset + i] += a;
            }
        }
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
}

/// Which state the residual is evaluated at.
#[derive(Debug, Clone, Copy)]
pub(super) enum Which {
    New,
    Committed,
}

/// qᵀ M q of a body (elements plus the tip mass).
pub(super) fn quad_mass(b: &Body, q: &[f64]) -> f64 {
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
