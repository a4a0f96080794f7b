//! Strict decoding of what the node receives: a sample must be its
//! type's layout and nothing else.
//!
//! The CDR deserializer ros2-client subscribes with reads a message's
//! fields and ignores whatever follows them, so a sample of another
//! layout under our type's name (a string where std_msgs/Float64's f64
//! is, from a peer that claims the type) decodes as garbage, and garbage
//! that happens to be a finite number became torque. [`Strict`] is the
//! subscription's deserializer seed instead: it reads the message, then
//! counts the bytes left. At most 3, all zero, are the alignment padding
//! some writers add to a multiple of 4 (Fast DDS, Cyclone DDS); anything
//! else is a foreign layout, refused as [`Checked::Malformed`]. A sample
//! too short for the type fails in the deserializer itself (its reads
//! are bounded by the bytes there, and a sequence's claimed length is
//! never allocated ahead: serde's visitors grow with what decodes).

use std::fmt;
use std::marker::PhantomData;

use serde::de::{DeserializeOwned, DeserializeSeed, SeqAccess, Visitor};

/// The most trailing bytes looked at before a sample is called foreign
/// (enough to tell padding from a payload; the rest is not read).
const TRAILING_LOOKED_AT: usize = 8;

/// A received sample: the message, or why it is not one.
#[derive(Debug, Clone, PartialEq)]
pub enum Checked<M> {
    /// The message, exactly its type's layout.
    Valid(M),
    /// Another layout under the type's name.
    Malformed(String),
}

/// The seed that decodes `M` strictly (see the module documentation).
pub struct Strict<M>(PhantomData<fn() -> M>);

impl<M> Strict<M> {
    /// The seed.
    pub fn new() -> Self {
        Strict(PhantomData)
    }
}

impl<M> Default for Strict<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M> Clone for Strict<M> {
    fn clone(&self) -> Self {
        Self::new()
    }
}

impl<'de, M: DeserializeOwned> DeserializeSeed<'de> for Strict<M> {
    type Value = Checked<M>;

    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Checked<M>, D::Error> {
        // A tuple as long as there are bytes: the message, then what is
        // left, byte by byte, until the input ends.
        d.deserialize_tuple(usize::MAX, StrictVisitor::<M>(PhantomData))
    }
}

struct StrictVisitor<M>(PhantomData<fn() -> M>);

impl<'de, M: DeserializeOwned> Visitor<'de> for StrictVisitor<M> {
    type Value = Checked<M>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a message and nothing after it")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Checked<M>, A::Error> {
        let Some(m) = seq.next_element::<M>()? else {
            return Ok(Checked::Malformed("an empty sample".into()));
        };
        let mut trailing = Vec::new();
        while trailing.len() < TRAILING_LOOKED_AT {
            // The end of the input is an error of the deserializer's, and
            // here the expected one.
            match seq.next_element::<u8>() {
                Ok(Some(b)) => trailing.push(b),
                Ok(None) | Err(_) => break,
            }
        }
        Ok(if trailing.len() <= 3 && trailing.iter().all(|&b| b == 0) {
            Checked::Valid(m)
        } else if trailing.len() == TRAILING_LOOKED_AT {
            Checked::Malformed(format!(
                "{TRAILING_LOOKED_AT} or more bytes after the message's fields: another layout"
            ))
        } else {
            Checked::Malformed(format!(
                "{} bytes after the message's fields ({:02x?}), not alignment padding: another layout",
                trailing.len(),
                trailing
            ))
        })
    }
}

/// The most entries a JointState's arrays may hold when decoded: a
/// robot of 1024 joints, 45 kB of message. A sample that claims more (a
/// 10-MB JointState, or a length of 2³¹) is refused at the first entry
/// past it, with no more decoded than that.
pub const MAX_JOINTS: usize = 1024;

/// The longest joint name decoded, bytes (URDF names are identifiers).
pub const MAX_NAME: usize = 256;

/// A sequence of at most `max` entries of `T`, decoded one by one.
struct Bounded<T> {
    field: &'static str,
    max: usize,
    item: PhantomData<fn() -> T>,
}

impl<'de, T: serde::Deserialize<'de>> Visitor<'de> for Bounded<T> {
    type Value = Vec<T>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a sequence of at most {} entries", self.max)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<T>, A::Error> {
        // The claimed length is a hint only: never more than the bound.
        let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(self.max).min(16));
        while let Some(v) = seq.next_element()? {
            if out.len() == self.max {
                return Err(serde::de::Error::custom(format!(
                    "JointState.{}: more than {} entries",
                    self.field, self.max
                )));
            }
            out.push(v);
        }
        Ok(out)
    }
}

/// A joint name of at most [`MAX_NAME`] bytes.
struct Name(String);

impl<'de> serde::Deserialize<'de> for Name {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Name;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "a joint name of at most {MAX_NAME} bytes")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Name, E> {
                if v.len() > MAX_NAME {
                    Err(E::custom(format!(
                        "JointState.name: a name of {} bytes, more than {MAX_NAME}",
                        v.len()
                    )))
                } else {
                    Ok(Name(v.to_owned()))
                }
            }
        }
        d.deserialize_str(V)
    }
}

/// `JointState.name`, bounded ([`MAX_JOINTS`] names of [`MAX_NAME`] bytes).
pub(super) fn joint_names<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
    let names: Vec<Name> = d.deserialize_seq(Bounded {
        field: "name",
        max: MAX_JOINTS,
        item: PhantomData,
    })?;
    Ok(names.into_iter().map(|n| n.0).collect())
}

/// A JointState's `field` of numbers, bounded ([`MAX_JOINTS`]).
fn joint_values<'de, D: serde::Deserializer<'de>>(
    d: D,
    field: &'static str,
) -> Result<Vec<f64>, D::Error> {
    d.deserialize_seq(Bounded {
        field,
        max: MAX_JOINTS,
        item: PhantomData,
    })
}

/// `JointState.position`, bounded ([`MAX_JOINTS`]).
pub(super) fn joint_positions<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Vec<f64>, D::Error> {
    joint_values(d, "position")
}

/// `JointState.velocity`, bounded ([`MAX_JOINTS`]).
pub(super) fn joint_velocities<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Vec<f64>, D::Error> {
    joint_values(d, "velocity")
}

/// `JointState.effort`, bounded ([`MAX_JOINTS`]).
pub(super) fn joint_efforts<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    joint_values(d, "effort")
}

#[cfg(test)]
mod tests {
    use super::super::{encode, Float64, Header, JointState, Time};
    use super::*;

    /// Decodes CDR payload bytes (after the 4-byte encapsulation header)
    /// as the DDS reader does, through the seed.
    pub(super) fn strict<M: DeserializeOwned>(payload: &[u8]) -> Result<Checked<M>, String> {
        use ros2_client::dds::rustdds::serialization::{
            deserialize_from_cdr_with_decoder_and_rep_id, RepresentationIdentifier,
        };
        deserialize_from_cdr_with_decoder_and_rep_id(
            payload,
            RepresentationIdentifier::CDR_LE,
            Strict::<M>::new(),
        )
        .map(|(v, _)| v)
        .map_err(|e| e.to_string())
    }

    fn body<M: serde::Serialize>(m: &M) -> Vec<u8> {
        encode(m).unwrap()[4..].to_vec()
    }

    fn joint() -> JointState {
        JointState {
            header: Header {
                stamp: Time { sec: 3, nanosec: 5 },
                frame_id: "x".into(),
            },
            name: vec!["crank_joint".into()],
            position: vec![],
            velocity: vec![],
            effort: vec![0.25],
        }
    }

    /// A message as the node's own encoder writes it decodes, and so does
    /// one with up to 3 bytes of zero padding.
    #[test]
    fn a_message_of_its_layout_is_valid() {
        let f = body(&Float64 { data: 1.5 });
        assert_eq!(
            strict::<Float64>(&f),
            Ok(Checked::Valid(Float64 { data: 1.5 }))
        );
        let mut padded = f.clone();
        padded.extend([0, 0, 0]);
        assert_eq!(
            strict::<Float64>(&padded),
            Ok(Checked::Valid(Float64 { data: 1.5 }))
        );
        let j = body(&joint());
        assert_eq!(strict::<JointState>(&j), Ok(Checked::Valid(joint())));
    }

    /// A hostile peer's layouts under Float64's name: a string where the
    /// f64 is (its bytes would decode as a huge finite number), a
    /// JointState, 4 bytes of non-zero trailing data; all refused. One
    /// byte, and a JointState whose name sequence claims 2³¹ − 1 entries
    /// in a short payload, fail in the deserializer (no allocation of the
    /// claimed length: the test would abort).
    #[test]
    fn foreign_layouts_are_refused() {
        #[derive(serde::Serialize)]
        struct S {
            data: String,
        }
        let s = body(&S {
            data: "hello world".into(),
        });
        assert!(matches!(strict::<Float64>(&s), Ok(Checked::Malformed(_))));
        assert!(matches!(
            strict::<Float64>(&body(&joint())),
            Ok(Checked::Malformed(_))
        ));
        let mut f = body(&Float64 { data: 1.5 });
        f.extend([1, 2, 3, 4]);
        assert!(matches!(strict::<Float64>(&f), Ok(Checked::Malformed(_))));
        assert!(strict::<Float64>(&[7]).is_err());
        let mut huge = body(&Header::default());
        huge.extend(0x7fff_ffffu32.to_le_bytes());
        huge.extend([b'a'; 16]);
        assert!(strict::<JointState>(&huge).is_err());
    }

    #[test]
    fn joint_states_beyond_the_bounds_are_refused_at_the_first_entry_past_them() {
        // 1024 joints decode; 1025 do not, nor a 10-MB JointState (the
        // refusal names the field), nor a name one byte over.
        let mut j = joint();
        j.position = vec![0.5; MAX_JOINTS];
        assert_eq!(
            strict::<JointState>(&body(&j)),
            Ok(Checked::Valid(j.clone()))
        );
        j.position.push(0.5);
        let err = strict::<JointState>(&body(&j)).unwrap_err();
        assert!(
            err.contains("JointState.position: more than 1024 entries"),
            "{err}"
        );
        let mut e = joint();
        e.effort = vec![0.0; MAX_JOINTS + 1];
        let err = strict::<JointState>(&body(&e)).unwrap_err();
        assert!(
            err.contains("JointState.effort: more than 1024 entries"),
            "{err}"
        );
        j.position = vec![0.25; 10 * 1024 * 1024 / 8];
        let err = strict::<JointState>(&body(&j)).unwrap_err();
        assert!(err.contains("JointState.position"), "{err}");
        let mut j = joint();
        j.name[0] = "n".repeat(MAX_NAME);
        assert!(matches!(
            strict::<JointState>(&body(&j)),
            Ok(Checked::Valid(_))
        ));
        j.name[0].push('n');
        let err = strict::<JointState>(&body(&j)).unwrap_err();
        assert!(err.contains("a name of 257 bytes"), "{err}");
    }
}

#[cfg(test)]
mod fuzz {
    use super::super::{encode, Float64, Header, InjectFaultRequest, JointState, Time};
    use super::tests::strict;
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Inputs per run: a few thousand in the suite;
    /// `FLEXCRANK_FUZZ_INPUTS=1000000 cargo test --release --lib fuzz` for
    /// the long run.
    fn inputs() -> usize {
        std::env::var("FLEXCRANK_FUZZ_INPUTS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(3000)
    }

    /// A valid payload mutated: bytes flipped, overwritten with random or
    /// extreme values (lengths of 2³¹ − 1 and 2³² − 1), cut, extended,
    /// or wholly random.
    fn mutate(rng: &mut ChaCha8Rng, good: &[u8]) -> Vec<u8> {
        let mut b = good.to_vec();
        match rng.random_range(0..6) {
            0 => {
                let i = rng.random_range(0..b.len().max(1));
                if let Some(x) = b.get_mut(i) {
                    *x ^= 1 << rng.random_range(0..8);
                }
            }
            1 => {
                let i = rng.random_range(0..b.len().max(1)) & !3;
                let v: u32 = if rng.random() { 0x7fff_ffff } else { u32::MAX };
                for (k, byte) in v.to_le_bytes().iter().enumerate() {
                    if let Some(x) = b.get_mut(i + k) {
                        *x = *byte;
                    }
                }
            }
            2 => b.truncate(rng.random_range(0..b.len().max(1))),
            3 => b.extend((0..rng.random_range(1..16)).map(|_| rng.random::<u8>())),
            4 => {
                let n = rng.random_range(0..64);
                b = (0..n).map(|_| rng.random()).collect();
            }
            _ => {
                let i = rng.random_range(0..b.len().max(1));
                let n = rng.random_range(1..8);
                for x in b.iter_mut().skip(i).take(n) {
                    *x = rng.random();
                }
            }
        }
        b
    }

    /// Every decoder of what the node receives (torque_command's Float64,
    /// joint_commands' JointState, ~/inject_fault's request) over mutated
    /// and random payloads: nothing panics or allocates a claimed length
    /// (either would end the test process), and each input is a message,
    /// a refusal, or a decode error (the node counts the last two). An
    /// unchanged payload is always valid.
    #[test]
    fn decoders_survive_mutated_payloads() {
        let float = encode(&Float64 { data: 0.5 }).unwrap()[4..].to_vec();
        let joint = encode(&JointState {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "base".into(),
            },
            name: vec!["crank_joint".into(), "rod_joint".into()],
            position: vec![0.1, 0.2],
            velocity: vec![],
            effort: vec![0.3],
        })
        .unwrap()[4..]
            .to_vec();
        let inject = encode(&InjectFaultRequest {
            channel: "encoder".into(),
            kind: "offset".into(),
            value: 0.25,
            duration: 1.0,
        })
        .unwrap()[4..]
            .to_vec();
        assert!(matches!(strict::<Float64>(&float), Ok(Checked::Valid(_))));
        assert!(matches!(
            strict::<JointState>(&joint),
            Ok(Checked::Valid(_))
        ));
        assert!(matches!(
            strict::<InjectFaultRequest>(&inject),
            Ok(Checked::Valid(_))
        ));
        let mut rng = ChaCha8Rng::seed_from_u64(29);
        let (mut valid, mut refused, mut errors) = (0usize, 0usize, 0usize);
        for i in 0..inputs() {
            let tally = |r: Result<Checked<()>, String>| match r {
                Ok(Checked::Valid(())) => (1, 0, 0),
                Ok(Checked::Malformed(_)) => (0, 1, 0),
                Err(_) => (0, 0, 1),
            };
            fn erase<M>(c: Checked<M>) -> Checked<()> {
                match c {
                    Checked::Valid(_) => Checked::Valid(()),
                    Checked::Malformed(w) => Checked::Malformed(w),
                }
            }
            let t = match i % 3 {
                0 => tally(strict::<Float64>(&mutate(&mut rng, &float)).map(erase)),
                1 => tally(strict::<JointState>(&mutate(&mut rng, &joint)).map(erase)),
                _ => tally(strict::<InjectFaultRequest>(&mutate(&mut rng, &inject)).map(erase)),
            };
            valid += t.0;
            refused += t.1;
            errors += t.2;
        }
        eprintln!(
            "{} inputs: {valid} valid, {refused} refused, {errors} decode errors",
            inputs()
        );
        assert_eq!(valid + refused + errors, inputs());
        assert!(
            refused > 0 && errors > 0,
            "the mutations reach both kinds of refusal"
        );
    }
}
