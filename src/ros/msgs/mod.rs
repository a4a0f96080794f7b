//! Wire types: Rust mirrors of the ROS 2 messages the node speaks, field
//! for field in the order of their `.msg` definitions (CDR serialises
//! fields in declaration order, so the order is the layout), apart from
//! the engine's own types; and their CDR encoding.
//!
//! `tests/msg_layout.rs` checks every struct against its `.msg` file.

mod cdr;
mod flexcrank;
mod geometry;
mod std;
mod strict;
mod viz;

pub use self::cdr::{decode, encode, padding, CdrError, Padded, CDR_LE_HEADER};
pub use self::flexcrank::*;
pub use self::geometry::*;
pub use self::std::*;
pub use self::strict::{Checked, Strict};
pub use self::viz::*;
