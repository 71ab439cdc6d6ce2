//! Reading just the header of a payload, cheaply: the sequence number, stamp and source.

use std::borrow::Cow;

use serde::Deserialize;

/// What the recorder needs from a payload's header.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct Probe<'a> {
    /// Header sequence number.
    pub seq: u64,
    /// Header wall time, ns.
    #[serde(default)]
    pub stamp_ns: u64,
    /// Sending actor (borrowed from the payload unless it holds escapes).
    #[serde(default, borrow)]
    pub source: Cow<'a, str>,
}

#[derive(Deserialize)]
struct WithHeader<'a> {
    #[serde(borrow)]
    header: Probe<'a>,
}

/// The header of a sayzen payload, or `None` for a payload without one (Foxglove types,
/// malformed bytes).
///
/// sayzen's encoder writes the header first, so the fast path parses only the leading
/// `{"header":{...}` object and stops there, never reading the rest of the payload;
/// anything else falls back to a full parse.
pub fn probe(payload: &[u8]) -> Option<Probe<'_>> {
    const LEAD: &[u8] = br#"{"header":"#;
    if let Some(rest) = payload.strip_prefix(LEAD) {
        let mut de = serde_json::Deserializer::from_slice(rest);
        if let Ok(p) = Probe::deserialize(&mut de) {
            return Some(p);
        }
    }
    serde_json::from_slice::<WithHeader>(payload)
        .ok()
        .map(|w| w.header)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_header_fast_and_slow() {
        let fast =
            br#"{"header":{"version":1,"seq":7,"tick":0,"stamp_ns":9,"source":"a}\"b"},"x":1}"#;
        assert_eq!(
            probe(fast),
            Some(Probe {
                seq: 7,
                stamp_ns: 9,
                source: "a}\"b".into()
            })
        );
        let slow = br#"{"x": 1, "header": {"seq": 3, "source": "s"}}"#;
        assert_eq!(probe(slow).map(|p| p.seq), Some(3));
        assert_eq!(probe(b"{\"timestamp\":{}}"), None);
        assert_eq!(probe(&[0xff, 0x00]), None);
        assert_eq!(probe(br#"{"header":{"seq":"#), None);
    }
}
