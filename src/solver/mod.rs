//! Time integration and modal analysis.

pub mod modes;
pub mod newmark;
pub mod rigid;
