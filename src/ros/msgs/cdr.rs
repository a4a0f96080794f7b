//! The serialized form of a message as it goes on the wire and into bags:
//! the 4-byte CDR little-endian encapsulation header, then CDR (through
//! RustDDS's encoder, the one ros2-client publishes with, so a recorded
//! sample is byte for byte what was sent).

use ros2_client::dds::rustdds::cdr_encoding;

/// The CDR little-endian encapsulation header that starts every sample.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A message that cannot be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// The sample does not start with the little-endian CDR header.
    #[error("not little-endian CDR (encapsulation header {0:02x?})")]
    Header(Vec<u8>),
    /// The CDR codec refused the value or the bytes.
    #[error("CDR")]
    Codec(#[source] cdr_encoding::Error),
}

/// Serializes a message: encapsulation header + CDR.
///
/// # Errors
/// If serde refuses the value (not for the node's own types).
pub fn encode<M: serde::Serialize>(msg: &M) -> Result<Vec<u8>, CdrError> {
    let body = cdr_encoding::to_vec::<M, byteorder::LittleEndian>(msg).map_err(CdrError::Codec)?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Decodes a serialized sample.
///
/// # Errors
/// A sample that is not little-endian CDR of `M`.
pub fn decode<M: serde::de::DeserializeOwned>(data: &[u8]) -> Result<M, CdrError> {
    if data.len() < 4 || data[..2] != CDR_LE_HEADER[..2] {
        return Err(CdrError::Header(data.iter().take(4).copied().collect()));
    }
    cdr_encoding::from_bytes::<M, byteorder::LittleEndian>(&data[4..])
        .map(|(m, _)| m)
        .map_err(CdrError::Codec)
}

/// A message sent with zero bytes after its CDR up to a multiple of 4
/// bytes, as Fast DDS 2.14 (ROS 2 Jazzy) sends every sample. Under a
/// governance that protects payloads, RustDDS 0.15.1 readers drop an
/// encrypted payload whose length is not a multiple of 4
/// (docs/security.md); padded, none is. CDR readers leave the padding
/// unread; decoding one reads the message alone.
#[derive(Clone, Debug, PartialEq)]
pub struct Padded<M> {
    /// The message.
    pub msg: M,
    /// Zero bytes after it: 0–3.
    pad: u8,
}

impl<M: serde::Serialize> Padded<M> {
    /// `msg`, padded to a multiple of 4 bytes where `pad`, else as it is.
    pub fn new(msg: M, pad: bool) -> Self {
        let pad = if pad { padding(&msg) } else { 0 };
        Padded { msg, pad }
    }
}

/// The zero bytes that bring `msg`'s serialized sample (header and CDR)
/// to a multiple of 4 bytes; 0 for a value serde refuses (it is refused
/// again when sent).
pub fn padding<M: serde::Serialize>(msg: &M) -> u8 {
    /// Counts what is written, and keeps none of it.
    struct Count(usize);
    impl std::io::Write for Count {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0 += b.len();
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let mut n = Count(CDR_LE_HEADER.len());
    match cdr_encoding::to_writer::<M, byteorder::LittleEndian, _>(&mut n, msg) {
        // n.0 % 4 < 4, so the cast is exact.
        Ok(()) => ((4 - n.0 % 4) % 4) as u8,
        Err(_) => 0,
    }
}

impl<M: serde::Serialize> serde::Serialize for Padded<M> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        // CDR writes a tuple's elements one after the other, and a u8
        // needs no alignment: the message, then the zero bytes.
        let mut t = s.serialize_tuple(1 + usize::from(self.pad))?;
        t.serialize_element(&self.msg)?;
        for _ in 0..self.pad {
            t.serialize_element(&0u8)?;
        }
        t.end()
    }
}

impl<M: ros2_client::Message> ros2_client::Message for Padded<M> {}

impl<'de, M: serde::Deserialize<'de>> serde::Deserialize<'de> for Padded<M> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        M::deserialize(d).map(|msg| Padded { msg, pad: 0 })
    }
}

#[cfg(test)]
mod tests {
    use super::super::{DiagnosticArray, DiagnosticStatus, JointState, KeyValue, StringMsg};
    use super::*;

    /// Strings of every length 0–7: serialized samples of every length
    /// mod 4, each padded to a multiple of 4 with 0–3 zero bytes after
    /// the bytes encode() gives, and decoded back to the same message.
    #[test]
    fn padding_brings_every_length_to_a_multiple_of_4() {
        let mut residues = [false; 4];
        for n in 0..8 {
            let m = StringMsg {
                data: "x".repeat(n),
            };
            let plain = encode(&m).unwrap();
            // 4 header + 4 length + n + 1 terminator.
            assert_eq!(plain.len(), 9 + n);
            residues[plain.len() % 4] = true;
            let padded = encode(&Padded::new(m.clone(), true)).unwrap();
            assert_eq!(padded.len() % 4, 0, "{n} characters");
            assert_eq!(padded.len() - plain.len(), (4 - plain.len() % 4) % 4);
            assert_eq!(padded[..plain.len()], plain[..]);
            assert!(padded[plain.len()..].iter().all(|&b| b == 0));
            assert_eq!(decode::<Padded<StringMsg>>(&padded).unwrap().msg, m);
            assert_eq!(decode::<StringMsg>(&padded).unwrap(), m);
            // Off, the sample is encode()'s.
            assert_eq!(encode(&Padded::new(m, false)).unwrap(), plain);
        }
        assert_eq!(residues, [true; 4]);
    }

    /// A nested message whose strings end it (a diagnostics report): its
    /// padding is counted from the whole sample, not from the last field.
    #[test]
    fn a_report_ending_in_strings_is_padded_as_a_whole() {
        for v in ["", "1", "12", "123"] {
            let m = DiagnosticArray {
                status: vec![DiagnosticStatus {
                    values: vec![KeyValue {
                        key: "k".into(),
                        value: v.into(),
                    }],
                    ..Default::default()
                }],
                ..Default::default()
            };
            let plain = encode(&m).unwrap().len();
            let padded = encode(&Padded::new(m, true)).unwrap().len();
            assert_eq!(padded % 4, 0);
            assert!(padded - plain < 4);
        }
    }

    /// A JointState sample always ends 4-aligned (its last field is a
    /// sequence of doubles or an empty one's 4-byte count), so the
    /// commands the node receives on joint_commands and sends on
    /// joint_states need no padding, whatever the names' lengths.
    #[test]
    fn a_joint_state_is_always_a_multiple_of_4() {
        for n in 0..8 {
            for efforts in 0..3 {
                let m = JointState {
                    name: vec!["j".repeat(n), "k".repeat(n + 1)],
                    effort: vec![0.5; efforts],
                    ..Default::default()
                };
                assert_eq!(encode(&m).unwrap().len() % 4, 0, "{n} {efforts}");
                assert_eq!(padding(&m), 0);
            }
        }
    }
}
