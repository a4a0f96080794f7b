//! One link's degrees of freedom in its own frame, where its element
//! matrices never change: which local DOFs are held, which are interior
//! (eliminated by static condensation, see `solver::condensed`, above),
//! and which are on the boundary (the joints), and the link's matrices
//! assembled over those sets.
//!
//! A link of `n` elements has nodes 0..=n with the local DOFs (p, v, θ)
//! each (eq. 2), numbered `3·node + component`. In the link frame the
//! beam's axial and bending parts do not couple (eq. 5: M_e and K_e are
//! block diagonal over p and (v, θ)), so the interior DOFs are numbered
//! axial first (the p's in node order), then bending (the (v, θ) pairs in
//! node order): the interior matrix is then two decoupled bands, of half
//! bandwidth 1 and 3, stored as one of half bandwidth 3 instead of 5 for
//! the node order. The factor keeps the zeros between the two blocks
//! exactly, which is what [`crate::solver::condensed`] relies on to skip
//! them. [`LinkLayout::assemble`] takes the half bandwidth from the
//! matrix it is given, so a matrix that did couple the parts would still
//! be assembled exactly (into a wider band).

use super::band::SymBand;
use super::beam::Mat6;

/// The part a local DOF plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Held (not an unknown of the link).
    Fixed,
    /// Eliminated inside the link; its index among the interior DOFs.
    Interior(usize),
    /// A joint DOF; its index among the boundary DOFs.
    Boundary(usize),
}

/// What the classifier says of a DOF.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Held.
    Fixed,
    /// Interior.
    Interior,
    /// Boundary.
    Boundary,
}

/// The DOF roles of a link of `elements` elements.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkLayout {
    elements: usize,
    roles: Vec<Role>,
    interior: Vec<usize>,
    boundary: Vec<usize>,
}

/// A link's matrix over its interior and boundary DOFs.
#[derive(Debug, Clone)]
pub struct Partitioned {
    /// Interior × interior, band (half bandwidth 3 for a beam, see the
    /// module documentation).
    pub ii: SymBand,
    /// Interior × boundary, column-major (column j: boundary DOF j).
    pub ib: Vec<f64>,
    /// Boundary × boundary, row-major.
    pub bb: Vec<f64>,
}

impl LinkLayout {
    /// Classifies each local DOF with `kind(node, component)`.
    pub fn new(elements: usize, kind: impl Fn(usize, usize) -> Kind) -> Self {
        let n = 3 * (elements + 1);
        let mut roles = vec![Role::Fixed; n];
        let (mut interior, mut boundary) = (Vec::new(), Vec::new());
        for (d, role) in roles.iter_mut().enumerate() {
            if kind(d / 3, d % 3) == Kind::Boundary {
                *role = Role::Boundary(boundary.len());
                boundary.push(d);
            }
        }
        // Interior: the axial DOFs, then the bending ones (module docs).
        let axial = (0..n).filter(|d| d % 3 == 0);
        let bending = (0..n).filter(|d| d % 3 != 0);
        for d in axial.chain(bending) {
            if kind(d / 3, d % 3) == Kind::Interior {
                roles[d] = Role::Interior(interior.len());
                interior.push(d);
            }
        }
        LinkLayout {
            elements,
            roles,
            interior,
            boundary,
        }
    }

    /// Number of elements.
    pub fn elements(&self) -> usize {
        self.elements
    }

    /// The role of local DOF `3·node + component`.
    pub fn role(&self, dof: usize) -> Role {
        self.roles[dof]
    }

    /// Local DOFs of the interior, in their order (axial, then bending).
    pub fn interior(&self) -> &[usize] {
        &self.interior
    }

    /// Local DOFs of the boundary, in node order.
    pub fn boundary(&self) -> &[usize] {
        &self.boundary
    }

    /// Assembles the element matrix `a` (the same for every element, in
    /// the link frame) over the roles.
    pub fn assemble(&self, a: &Mat6) -> Partitioned {
        let (ni, nb) = (self.interior.len(), self.boundary.len());
        // The half bandwidth: the widest interior pair an element couples.
        let mut b = 0;
        for e in 0..self.elements {
            for (i, ai) in a.iter().enumerate() {
                for (j, &v) in ai.iter().enumerate() {
                    if let (Role::Interior(p), Role::Interior(q), true) =
                        (self.roles[3 * e + i], self.roles[3 * e + j], v != 0.0)
                    {
                        b = b.max(p.abs_diff(q));
                    }
                }
            }
        }
        let mut ii = SymBand::new(ni, b);
        let mut ib = vec![0.0; ni * nb];
        let mut bb = vec![0.0; nb * nb];
        for e in 0..self.elements {
            for (i, ai) in a.iter().enumerate() {
                for (j, &v) in ai.iter().enumerate() {
                    match (self.roles[3 * e + i], self.roles[3 * e + j]) {
                        // Exact zeros may lie outside the band (between the
                        // axial and bending blocks): nothing to add there.
                        (Role::Interior(p), Role::Interior(q)) if q <= p && v != 0.0 => {
                            ii.add(p, q, v)
                        }
                        (Role::Interior(p), Role::Boundary(q)) => ib[q * ni + p] += v,
                        (Role::Boundary(p), Role::Boundary(q)) => bb[p * nb + q] += v,
                        _ => {}
                    }
                }
            }
        }
        Partitioned { ii, ib, bb }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::beam::{local_mass, local_stiffness, BeamProps};

    /// The partition of an assembled link is the assembled link: each
    /// block equals the dense assembly's entries.
    #[test]
    fn partition_reassembles_the_link() {
        let props = BeamProps {
            area: 1.225e-4,
            second_moment: 2.726e-9,
            youngs_modulus: 0.71e11,
            density: 2710.0,
        };
        let mut a = local_stiffness(&props, 0.1);
        let m = local_mass(&props, 0.1);
        for (ar, mr) in a.iter_mut().zip(&m) {
            for (x, y) in ar.iter_mut().zip(mr) {
                *x = 1e-8 * *x + y;
            }
        }
        // Four elements; node 0 held, node 4 a joint in p and v.
        let layout = LinkLayout::new(4, |node, c| match (node, c) {
            (0, _) => Kind::Fixed,
            (4, 0 | 1) => Kind::Boundary,
            _ => Kind::Interior,
        });
        let p = layout.assemble(&a);
        let n = 15;
        let mut dense = vec![vec![0.0; n]; n];
        for e in 0..4 {
            for i in 0..6 {
                for j in 0..6 {
                    dense[3 * e + i][3 * e + j] += a[i][j];
                }
            }
        }
        let (ii, bd) = (layout.interior(), layout.boundary());
        assert_eq!((ii.len(), bd.len()), (10, 2));
        // Axial then bending: the two bands of half bandwidth 1 and 3.
        assert_eq!(p.ii.half_bandwidth(), 3);
        assert_eq!(ii[..3], [3, 6, 9]);
        for (pi, &di) in ii.iter().enumerate() {
            for (qi, &dq) in ii.iter().enumerate() {
                assert_eq!(p.ii.get(pi, qi), dense[di][dq]);
            }
            for (qb, &dq) in bd.iter().enumerate() {
                assert_eq!(p.ib[qb * ii.len() + pi], dense[di][dq]);
            }
        }
        for (pb, &dp) in bd.iter().enumerate() {
            for (qb, &dq) in bd.iter().enumerate() {
                assert_eq!(p.bb[pb * bd.len() + qb], dense[dp][dq]);
            }
        }
    }
}
