//! Time integration and modal analysis.

pub mod condensed;
pub mod dense;
pub mod modes;
pub mod newmark;
pub mod panel;
pub mod period;
pub mod rigid;
