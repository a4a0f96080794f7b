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
