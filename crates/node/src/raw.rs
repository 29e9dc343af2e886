//! Messages cross DDS as the CDR bytes `trav-rosbag`'s codecs read and write: the same
//! code decodes a bag and the wire, and nothing is serialised twice.

use bytes::Bytes;
use rustdds::no_key::{Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter};
use rustdds::RepresentationIdentifier;

/// One serialized message, the 4-byte encapsulation header included (as in a bag).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawCdr(pub Vec<u8>);

/// The (de)serializer adapter RustDDS readers and writers of [`RawCdr`] use.
pub struct RawCdrAdapter;

/// A payload in an encoding other than plain CDR (XCDR2, parameter lists), or a
/// message too short to carry one.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct RawCdrError(String);

const CDR_BE: [u8; 4] = [0, 0, 0, 0];
const CDR_LE: [u8; 4] = [0, 1, 0, 0];

impl SerializerAdapter<RawCdr> for RawCdrAdapter {
    type Error = RawCdrError;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    /// RustDDS writes the encapsulation header itself: only little-endian CDR (what
    /// `CdrWriter` makes) can go out under it.
    fn to_bytes(value: &RawCdr) -> Result<Bytes, RawCdrError> {
        match value.0.get(..4) {
            Some(h) if h[..2] == CDR_LE[..2] => Ok(Bytes::copy_from_slice(&value.0[4..])),
            _ => Err(RawCdrError(
                "only little-endian CDR messages can be written".into(),
            )),
        }
    }
}

#[derive(Clone)]
pub struct RawCdrDecoder;

impl Decode<'_, RawCdr> for RawCdrDecoder {
    type Error = RawCdrError;

    fn decode_bytes(
        self,
        input: &[u8],
        encoding: RepresentationIdentifier,
    ) -> Result<RawCdr, RawCdrError> {
        let header = if encoding == RepresentationIdentifier::CDR_LE {
            CDR_LE
        } else if encoding == RepresentationIdentifier::CDR_BE {
            CDR_BE
        } else {
            return Err(RawCdrError(format!(
                "payload encoding {encoding:?} is not plain CDR"
            )));
        };
        let mut bytes = Vec::with_capacity(input.len() + 4);
        bytes.extend_from_slice(&header);
        bytes.extend_from_slice(input);
        Ok(RawCdr(bytes))
    }
}

impl DeserializerAdapter<RawCdr> for RawCdrAdapter {
    type Error = RawCdrError;
    type Decoded = RawCdr;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[
            RepresentationIdentifier::CDR_LE,
            RepresentationIdentifier::CDR_BE,
        ]
    }

    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

impl DefaultDecoder<RawCdr> for RawCdrAdapter {
    type Decoder = RawCdrDecoder;
    const DECODER: RawCdrDecoder = RawCdrDecoder;
}

#[cfg(test)]
mod tests {
    use super::*;
    use trav_rosbag::msg::{RosMessage, StringMsg};

    #[test]
    fn bytes_cross_the_adapter_unchanged_and_foreign_encodings_are_refused() {
        let msg = StringMsg {
            data: "trav".into(),
        }
        .encode();
        let payload = RawCdrAdapter::to_bytes(&RawCdr(msg.clone())).unwrap();
        assert_eq!(&payload[..], &msg[4..]);
        let back = RawCdrDecoder
            .decode_bytes(&payload, RepresentationIdentifier::CDR_LE)
            .unwrap();
        assert_eq!(back.0, msg);
        assert_eq!(StringMsg::decode(&back.0).unwrap().data, "trav");
        let be = RawCdrDecoder
            .decode_bytes(&payload, RepresentationIdentifier::CDR_BE)
            .unwrap();
        assert_eq!(&be.0[..4], &[0, 0, 0, 0]);
        assert!(RawCdrDecoder
            .decode_bytes(&payload, RepresentationIdentifier::PL_CDR_LE)
            .is_err());
        assert!(RawCdrAdapter::to_bytes(&RawCdr(vec![0, 0, 0, 0, 1])).is_err());
        assert!(RawCdrAdapter::to_bytes(&RawCdr(vec![0])).is_err());
    }
}
