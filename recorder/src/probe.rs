//! Reading just the header of a payload, cheaply: the sequence number, stamp and source.

use serde::Deserialize;

/// What the recorder needs from a payload's header.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct Probe {
    /// Header sequence number.
    pub seq: u64,
    /// Header wall time, ns.
    #[serde(default)]
    pub stamp_ns: u64,
    /// Sending actor.
    #[serde(default)]
    pub source: String,
}

#[derive(Deserialize)]
struct WithHeader {
    header: Probe,
}

/// The header of a sayzen payload, or `None` for a payload without one (Foxglove types,
/// malformed bytes).
///
/// sayzen's encoder writes the header first, so the fast path parses only the leading
/// `{"header":{...}` object; anything else falls back to a full parse.
pub fn probe(payload: &[u8]) -> Option<Probe> {
    const LEAD: &[u8] = br#"{"header":"#;
    if payload.starts_with(LEAD) {
        if let Some(end) = object_end(&payload[LEAD.len()..]) {
            if let Ok(p) = serde_json::from_slice::<Probe>(&payload[LEAD.len()..LEAD.len() + end]) {
                return Some(p);
            }
        }
    }
    serde_json::from_slice::<WithHeader>(payload)
        .ok()
        .map(|w| w.header)
}

/// Length of the JSON object at the start of `s` (through its closing brace), minding
/// strings and escapes.
fn object_end(s: &[u8]) -> Option<usize> {
    if s.first() != Some(&b'{') {
        return None;
    }
    let mut depth = 0usize;
    let mut in_str = false;
    let mut escaped = false;
    for (i, &c) in s.iter().enumerate() {
        if in_str {
            match (escaped, c) {
                (true, _) => escaped = false,
                (false, b'\\') => escaped = true,
                (false, b'"') => in_str = false,
                _ => {}
            }
            continue;
        }
        match c {
            b'"' => in_str = true,
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return Some(i + 1);
                }
            }
            _ => {}
        }
    }
    None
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
