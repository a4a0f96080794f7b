//! The finite element mesh of the slider-crank and its assembly.
//!
//! Nodes are numbered along the chain as in the paper: node 1 is the crank
//! pivot O, node `n_c + 1` the crank pin A, node `n_c + n_r + 1` the slider
//! B; the crank has `n_c` elements and the rod `n_r` (even, so that a node
//! sits at the rod's midspan). The elastic DOFs and constraints are those of
//! eq. 12, generalised to any mesh:
//!
//! - node O: none (translations fixed by the pivot, rotation fixed on the
//!   input side, where the drive holds the crank);
//! - interior nodes: u, w, θ;
//! - node A: u and w shared by crank and rod, a crank rotation and a rod
//!   rotation (the pin lets them differ);
//! - node B: u and θ (the guide holds w).
//!
//! For the paper's mesh (n_c = 1, n_r = 2) this is
//! x = [u₂, w₂, θ₂₁, θ₂₂, u₃, w₃, θ₃, u₄, θ₄] (eq. 12). Numbering along the
//! chain gives a half bandwidth of 6 whatever the mesh size.
//!
//! Assembly rotates each link's element matrices into the global frame with
//! the link's current angle (eq. 3–4) and adds the slider mass on u_B.
//!
//! The inertial load of eq. 6, −M ẍ₀, is assembled element by element
//! from the rigid acceleration field of each link. On a rigid link the
//! acceleration of the point at arc length s is
//! a(s) = a₀ + s (ϑ̈ n − ϑ̇² e) (e along the link, n = e turned +90°, ϑ the
//! link angle): linear in s. The element's shape functions (eq. 5)
//! reproduce a linear axial field exactly and a linear transverse field
//! exactly when the nodal rotation equals its slope ϑ̈. So with nodal
//! accelerations ẍ₀ = [a(s₁), ϑ̈, a(s₂), ϑ̈] the load −M_e ẍ₀ is the exact
//! consistent load −∫ Nᵀ ρA a(s) ds of the rigid motion, including at the
//! constrained DOFs of node O (whose rigid rotation is φ̈).

use super::band::SymBand;
use super::beam::{
    local_mass, local_stiffness, mul_decoupled, rotate_to_global, vec_to_global, vec_to_local,
    BeamProps, Mat6,
};
use super::system::{LinearSystem, Rayleigh};

/// Marks an element DOF that is constrained (not an unknown).
pub const FIXED: usize = usize::MAX;

/// Which link a node or element belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Link {
    /// The crank O–A.
    Crank,
    /// The connecting rod A–B.
    Rod,
}

/// A node as seen from one link (node A appears once for each link).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkNode {
    /// The link.
    pub link: Link,
    /// Chain node number, 1-based as in the paper.
    pub number: usize,
    /// Arc length from the link's first node, m.
    pub s: f64,
    /// Global DOF indices of u, w, θ ([`FIXED`] where constrained).
    pub dofs: [usize; 3],
}

/// Rigid motion of a link, for the inertial load.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkField {
    /// cos of the link angle.
    pub cos: f64,
    /// sin of the link angle.
    pub sin: f64,
    /// Acceleration of the link's first node along the link, m/s².
    pub a0_axial: f64,
    /// Acceleration of the link's first node along n, m/s².
    pub a0_transverse: f64,
    /// Link angular velocity, rad/s.
    pub ang_vel: f64,
    /// Link angular acceleration, rad/s².
    pub ang_acc: f64,
}

/// Physical description of the two links and the slider, for the mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshSpec {
    /// Crank length, m.
    pub crank_length: f64,
    /// Crank section and material.
    pub crank: BeamProps,
    /// Rod length, m.
    pub rod_length: f64,
    /// Rod section and material.
    pub rod: BeamProps,
    /// Slider mass on u_B, kg.
    pub slider_mass: f64,
    /// Crank elements, ≥ 1.
    pub n_crank: usize,
    /// Rod elements, ≥ 2 and even.
    pub n_rod: usize,
}

/// DOF layout and element matrices of the mechanism mesh.
#[derive(Debug, Clone)]
pub struct Mesh {
    spec: MeshSpec,
    n_dof: usize,
    half_bandwidth: usize,
    crank_elems: Vec<[usize; 6]>,
    rod_elems: Vec<[usize; 6]>,
    nodes: Vec<LinkNode>,
    dof_names: Vec<String>,
    slider_u: usize,
    /// Assembly plans of the crank's and the rod's elements, one after
    /// the other: (band storage index, 6·i + j) of each free entry of each
    /// element's lower triangle.
    crank_plan: Vec<(u32, u8)>,
    rod_plan: Vec<(u32, u8)>,
    slider_uu: usize,
    crank_k: Mat6,
    crank_m: Mat6,
    rod_k: Mat6,
    rod_m: Mat6,
}

impl Mesh {
    /// Lays out the DOFs and computes the element matrices.
    ///
    /// # Panics
    /// If `n_crank < 1` or `n_rod` is not even and ≥ 2 (the config layer
    /// rejects these before).
    pub fn new(spec: MeshSpec) -> Self {
        assert!(spec.n_crank >= 1 && spec.n_rod >= 2 && spec.n_rod.is_multiple_of(2));
        let (nc, nr) = (spec.n_crank, spec.n_rod);
        let mut names = Vec::new();
        let push = |names: &mut Vec<String>, name: String| {
            names.push(name);
            names.len() - 1
        };
        // Crank nodes 0..=nc (node number k + 1), rod nodes 0..=nr (number nc + 1 + j).
        let mut crank_nodes = Vec::with_capacity(nc + 1);
        let mut rod_nodes = Vec::with_capacity(nr + 1);
        let hc = spec.crank_length / nc as f64;
        let hr = spec.rod_length / nr as f64;
        crank_nodes.push([FIXED; 3]);
        for k in 1..nc {
            let n = k + 1;
            crank_nodes.push([
                push(&mut names, format!("u{n}")),
                push(&mut names, format!("w{n}")),
                push(&mut names, format!("theta{n}")),
            ]);
        }
        let na = nc + 1;
        let ua = push(&mut names, format!("u{na}"));
        let wa = push(&mut names, format!("w{na}"));
        let tac = push(&mut names, format!("theta{na}_crank"));
        let tar = push(&mut names, format!("theta{na}_rod"));
        crank_nodes.push([ua, wa, tac]);
        rod_nodes.push([ua, wa, tar]);
        for j in 1..nr {
            let n = nc + 1 + j;
            rod_nodes.push([
                push(&mut names, format!("u{n}")),
                push(&mut names, format!("w{n}")),
                push(&mut names, format!("theta{n}")),
            ]);
        }
        let nb = nc + nr + 1;
        let ub = push(&mut names, format!("u{nb}"));
        let tb = push(&mut names, format!("theta{nb}"));
        rod_nodes.push([ub, FIXED, tb]);

        let elems = |nodes: &[[usize; 3]]| -> Vec<[usize; 6]> {
            nodes
                .windows(2)
                .map(|w| [w[0][0], w[0][1], w[0][2], w[1][0], w[1][1], w[1][2]])
                .collect()
        };
        let crank_elems = elems(&crank_nodes);
        let rod_elems = elems(&rod_nodes);
        let half_bandwidth = crank_elems
            .iter()
            .chain(&rod_elems)
            .map(|e| {
                let free = e.iter().filter(|&&d| d != FIXED);
                let lo = free.clone().min().copied().unwrap_or(0);
                let hi = free.max().copied().unwrap_or(0);
                hi - lo
            })
            .max()
            .unwrap_or(0);
        let mut nodes = Vec::with_capacity(nc + nr + 2);
        for (k, d) in crank_nodes.iter().enumerate() {
            nodes.push(LinkNode {
                link: Link::Crank,
                number: k + 1,
                s: hc * k as f64,
                dofs: *d,
            });
        }
        for (j, d) in rod_nodes.iter().enumerate() {
            nodes.push(LinkNode {
                link: Link::Rod,
                number: nc + 1 + j,
                s: hr * j as f64,
                dofs: *d,
            });
        }
        let band = SymBand::new(names.len(), half_bandwidth);
        let plan = |elems: &[[usize; 6]]| -> Vec<(u32, u8)> {
            let mut plan = Vec::with_capacity(21 * elems.len());
            for e in elems {
                for (i, &di) in e.iter().enumerate() {
                    for (j, &dj) in e.iter().enumerate().take(i + 1) {
                        if di != FIXED && dj != FIXED {
                            let at = band
                                .index_of(di, dj)
                                .expect("element entries lie in the band");
                            let at = u32::try_from(at).expect("band storage below 2^32 entries");
                            plan.push((at, (6 * i + j) as u8));
                        }
                    }
                }
            }
            plan
        };
        let (crank_plan, rod_plan) = (plan(&crank_elems), plan(&rod_elems));
        let slider_uu = band.index_of(ub, ub).expect("diagonal");
        Mesh {
            spec,
            n_dof: names.len(),
            crank_plan,
            rod_plan,
            slider_uu,
            half_bandwidth,
            crank_elems,
            rod_elems,
            nodes,
            dof_names: names,
            slider_u: ub,
            crank_k: local_stiffness(&spec.crank, hc),
            crank_m: local_mass(&spec.crank, hc),
            rod_k: local_stiffness(&spec.rod, hr),
            rod_m: local_mass(&spec.rod, hr),
        }
    }

    /// The physical description.
    pub fn spec(&self) -> &MeshSpec {
        &self.spec
    }

    /// Number of elastic DOFs (3 n_c + 3 n_r).
    pub fn n_dof(&self) -> usize {
        self.n_dof
    }

    /// Half bandwidth of M and K.
    pub fn half_bandwidth(&self) -> usize {
        self.half_bandwidth
    }

    /// Names of the elastic DOFs, in order (`u2`, `w2`, `theta2_crank`, ...).
    pub fn dof_names(&self) -> &[String] {
        &self.dof_names
    }

    /// The nodes of the crank (first) then of the rod.
    pub fn nodes(&self) -> &[LinkNode] {
        &self.nodes
    }

    /// Index into [`Mesh::nodes`] of the rod's midspan node.
    pub fn rod_midspan(&self) -> usize {
        self.spec.n_crank + 1 + self.spec.n_rod / 2
    }

    /// Index into [`Mesh::nodes`] of the rod's first node (A).
    pub fn rod_start(&self) -> usize {
        self.spec.n_crank + 1
    }

    /// Index into [`Mesh::nodes`] of the slider node B.
    pub fn rod_end(&self) -> usize {
        self.nodes.len() - 1
    }

    /// DOF index of u at the slider.
    pub fn slider_u(&self) -> usize {
        self.slider_u
    }

    /// A link's element matrices in its own frame (mass, stiffness; the
    /// same for all its elements) and its element length, m.
    pub fn element_matrices(&self, link: Link) -> (Mat6, Mat6, f64) {
        match link {
            Link::Crank => (
                self.crank_m,
                self.crank_k,
                self.spec.crank_length / self.spec.n_crank as f64,
            ),
            Link::Rod => (
                self.rod_m,
                self.rod_k,
                self.spec.rod_length / self.spec.n_rod as f64,
            ),
        }
    }

    /// A band matrix of the right shape.
    pub fn new_band(&self) -> SymBand {
        SymBand::new(self.n_dof, self.half_bandwidth)
    }

    /// Assembles M and K for crank and rod angles given by their cos and sin.
    pub fn assemble(&self, crank: (f64, f64), rod: (f64, f64), m: &mut SymBand, k: &mut SymBand) {
        m.clear();
        k.clear();
        let parts = [
            (crank, &self.crank_plan, &self.crank_m, &self.crank_k),
            (rod, &self.rod_plan, &self.rod_m, &self.rod_k),
        ];
        for ((c, s), plan, ml, kl) in parts {
            let mg = rotate_to_global(ml, c, s);
            let kg = rotate_to_global(kl, c, s);
            let (mg, kg) = (mg.as_flattened(), kg.as_flattened());
            // Each symmetric pair of an element once: the band stores
            // (i, j) and (j, i) in one entry.
            for &(at, ij) in plan.iter() {
                let (at, ij) = (at as usize, usize::from(ij));
                m.add_at(at, mg[ij]);
                k.add_at(at, kg[ij]);
            }
        }
        m.add_at(self.slider_uu, self.spec.slider_mass);
    }

    /// The elastic system at one instant: the link frames and rigid
    /// fields of the motion, the slider's acceleration ẍ_B and the force
    /// on the slider along x (both act on u_B).
    pub fn frame(
        &self,
        crank: LinkField,
        rod: LinkField,
        slider_acc: f64,
        slider_force: f64,
    ) -> MeshFrame<'_> {
        MeshFrame {
            mesh: self,
            crank,
            rod,
            slider_acc,
            slider_force,
        }
    }

    /// Writes the load f = −M ẍ₀ of the rigid motion of both links, with
    /// −m_s ẍ_B plus the slider force on u_B.
    pub fn inertial_load(
        &self,
        crank: LinkField,
        rod: LinkField,
        slider_acc: f64,
        slider_force: f64,
        f: &mut [f64],
    ) {
        let zeros = vec![0.0; self.n_dof];
        let none = Rayleigh {
            alpha: 0.0,
            beta: 0.0,
        };
        self.frame(crank, rod, slider_acc, slider_force)
            .residual(&zeros, &zeros, none, f);
    }
}

/// The mechanism's elastic system (eq. 6) at one instant, evaluated element
/// by element: the effective matrix is assembled from the rotated sums
/// cm·M_e + ck·K_e (one rotation per link), and the residual
/// f − M(αv) − K(βv + x) is formed in each element's frame, where the
/// element matrices are sparse, without assembling M or K.
#[derive(Debug, Clone, Copy)]
pub struct MeshFrame<'a> {
    mesh: &'a Mesh,
    crank: LinkField,
    rod: LinkField,
    slider_acc: f64,
    slider_force: f64,
}

impl LinearSystem for MeshFrame<'_> {
    fn effective_matrix(&self, cm: f64, ck: f64, s: &mut SymBand) {
        let mesh = self.mesh;
        s.clear();
        let parts = [
            (&self.crank, &mesh.crank_plan, &mesh.crank_m, &mesh.crank_k),
            (&self.rod, &mesh.rod_plan, &mesh.rod_m, &mesh.rod_k),
        ];
        for (field, plan, ml, kl) in parts {
            let mut sl = [[0.0; 6]; 6];
            for ((srow, mrow), krow) in sl.iter_mut().zip(ml).zip(kl) {
                for ((sv, mv), kv) in srow.iter_mut().zip(mrow).zip(krow) {
                    *sv = cm * mv + ck * kv;
                }
            }
            let sg = rotate_to_global(&sl, field.cos, field.sin);
            let sg = sg.as_flattened();
            // Each symmetric pair of an element once: the band stores
            // (i, j) and (j, i) in one entry.
            for &(at, ij) in plan.iter() {
                s.add_at(at as usize, sg[usize::from(ij)]);
            }
        }
        s.add_at(mesh.slider_uu, cm * mesh.spec.slider_mass);
    }

    fn residual(&self, x: &[f64], v: &[f64], damping: Rayleigh, r: &mut [f64]) {
        let mesh = self.mesh;
        r.fill(0.0);
        let parts = [
            (
                &self.crank,
                &mesh.crank_elems,
                &mesh.crank_m,
                &mesh.crank_k,
                mesh.spec.crank_length,
            ),
            (
                &self.rod,
                &mesh.rod_elems,
                &mesh.rod_m,
                &mesh.rod_k,
                mesh.spec.rod_length,
            ),
        ];
        let get = |a: &[f64], d: usize| if d == FIXED { 0.0 } else { a[d] };
        for (field, elems, ml, kl, len) in parts {
            let h = len / elems.len() as f64;
            let w2 = field.ang_vel * field.ang_vel;
            let (c, sn) = (field.cos, field.sin);
            for (i, e) in elems.iter().enumerate() {
                let mut y = [0.0; 6];
                let mut z = [0.0; 6];
                for ((&d, yi), zi) in e.iter().zip(&mut y).zip(&mut z) {
                    let vd = get(v, d);
                    *yi = damping.beta * vd + get(x, d);
                    *zi = damping.alpha * vd;
                }
                let y = vec_to_local(&y, c, sn);
                let mut z = vec_to_local(&z, c, sn);
                // Plus the rigid nodal accelerations ẍ₀ in the element frame.
                let (s1, s2) = (h * i as f64, h * (i + 1) as f64);
                z[0] += field.a0_axial - s1 * w2;
                z[1] += field.a0_transverse + s1 * field.ang_acc;
                z[2] += field.ang_acc;
                z[3] += field.a0_axial - s2 * w2;
                z[4] += field.a0_transverse + s2 * field.ang_acc;
                z[5] += field.ang_acc;
                let ky = mul_decoupled(kl, &y);
                let mz = mul_decoupled(ml, &z);
                let mut rl = [0.0; 6];
                for ((ri, a), b) in rl.iter_mut().zip(ky).zip(mz) {
                    *ri = a + b;
                }
                let rg = vec_to_global(&rl, c, sn);
                for (&d, val) in e.iter().zip(rg) {
                    if d != FIXED {
                        r[d] -= val;
                    }
                }
            }
        }
        let u = mesh.slider_u;
        r[u] -= mesh.spec.slider_mass * (self.slider_acc + damping.alpha * v[u]);
        r[u] += self.slider_force;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(nc: usize, nr: usize) -> MeshSpec {
        MeshSpec {
            crank_length: 0.1,
            crank: BeamProps {
                area: 1.107e-3,
                second_moment: 1.775e-7,
                youngs_modulus: 0.71e11,
                density: 2710.0,
            },
            rod_length: 0.4,
            rod: BeamProps {
                area: 1.225e-4,
                second_moment: 2.726e-9,
                youngs_modulus: 0.71e11,
                density: 2710.0,
            },
            slider_mass: 0.2,
            n_crank: nc,
            n_rod: nr,
        }
    }

    #[test]
    fn paper_mesh_has_the_nine_dofs_of_eq_12() {
        let m = Mesh::new(spec(1, 2));
        assert_eq!(
            m.dof_names(),
            [
                "u2",
                "w2",
                "theta2_crank",
                "theta2_rod",
                "u3",
                "w3",
                "theta3",
                "u4",
                "theta4"
            ]
        );
        assert_eq!(m.nodes()[m.rod_midspan()].number, 3);
        assert!(m.half_bandwidth() <= 6);
    }

    #[test]
    fn dof_count_and_bandwidth_scale() {
        for (nc, nr) in [(1, 2), (2, 8), (4, 32), (1, 128)] {
            let m = Mesh::new(spec(nc, nr));
            assert_eq!(m.n_dof(), 3 * nc + 3 * nr);
            assert_eq!(m.half_bandwidth(), 6);
        }
    }

    /// The assembled system is symmetric positive definite at any angle:
    /// the constraints of eq. 12 remove every rigid motion.
    #[test]
    fn assembled_system_is_positive_definite() {
        let mesh = Mesh::new(spec(2, 4));
        let (mut m, mut k) = (mesh.new_band(), mesh.new_band());
        for phi in [0.0f64, 1.0, 2.5, 4.0] {
            let psi = (-0.1 * phi.sin() / 0.4f64).asin();
            mesh.assemble(
                (phi.cos(), phi.sin()),
                (psi.cos(), psi.sin()),
                &mut m,
                &mut k,
            );
            let ek = k.to_dense().symmetric_eigenvalues();
            let em = m.to_dense().symmetric_eigenvalues();
            assert!(ek.min() > 0.0, "K singular at {phi}: {}", ek.min());
            assert!(em.min() > 0.0);
        }
    }
}
