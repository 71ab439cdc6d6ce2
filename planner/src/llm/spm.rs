//! SentencePiece-style tokenization from a GGUF's `llama` tokenizer metadata (Gemma 3's):
//! the vocabulary's scores decide which adjacent pieces merge, as llama.cpp's `spm`
//! tokenizer does.
//!
//! 1. The text is split at control and user-defined tokens (Gemma's runs of newlines,
//!    spaces and tabs, `<start_of_turn>`), longest first; each is one token.
//! 2. In the rest, spaces become `▁` and every character is a piece; the adjacent pair
//!    whose joined text is the vocabulary's highest-scoring token merges (ties: the
//!    leftmost), again and again until no pair is a token.
//! 3. A piece that is no token becomes its UTF-8 bytes' `<0xXX>` tokens.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

use super::token_error::TokenizerError;

/// Token types of the GGUF's `tokenizer.ggml.token_type`.
const CONTROL: i32 = 3;
const USER_DEFINED: i32 = 4;
const BYTE: i32 = 6;

/// A score-merging tokenizer.
#[derive(Clone, Debug)]
pub struct Spm {
    tokens: Vec<String>,
    scores: Vec<f32>,
    ids: HashMap<String, u32>,
    /// Control and user-defined tokens, longest first (matched whole in the raw text).
    special: Vec<(String, u32)>,
    /// The `<0xXX>` token of each byte.
    bytes: [Option<u32>; 256],
    /// Which token types each id has, for decoding.
    types: Vec<i32>,
}

/// An adjacent pair that could merge.
#[derive(Debug, PartialEq)]
struct Bigram {
    score: f32,
    left: usize,
    size: usize,
}

impl Eq for Bigram {}

impl Ord for Bigram {
    /// The higher score first; of equal scores the leftmost.
    fn cmp(&self, o: &Self) -> Ordering {
        self.score
            .total_cmp(&o.score)
            .then_with(|| o.left.cmp(&self.left))
    }
}

impl PartialOrd for Bigram {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// One piece of the text being merged: bytes `at..at + len`, in a linked list.
#[derive(Clone, Copy, Debug)]
struct Piece {
    at: usize,
    len: usize,
    prev: Option<usize>,
    next: Option<usize>,
}

impl Spm {
    /// The tokenizer of `tokens` with their `scores` and `types` (empty: all normal).
    pub fn new(
        tokens: Vec<String>,
        scores: Vec<f32>,
        types: Vec<i32>,
    ) -> Result<Spm, TokenizerError> {
        if scores.len() != tokens.len() || (!types.is_empty() && types.len() != tokens.len()) {
            return Err(TokenizerError::Vocabulary(format!(
                "{} tokens, {} scores, {} types",
                tokens.len(),
                scores.len(),
                types.len()
            )));
        }
        let types = match types.is_empty() {
            true => vec![1; tokens.len()],
            false => types,
        };
        let mut ids = HashMap::with_capacity(tokens.len());
        let mut special = Vec::new();
        let mut bytes = [None; 256];
        for (i, (t, &ty)) in tokens.iter().zip(&types).enumerate() {
            let id = i as u32;
            ids.entry(t.clone()).or_insert(id);
            match ty {
                CONTROL | USER_DEFINED if !t.is_empty() => special.push((t.clone(), id)),
                BYTE => {
                    if let Some(b) = t
                        .strip_prefix("<0x")
                        .and_then(|h| h.strip_suffix('>'))
                        .and_then(|h| u8::from_str_radix(h, 16).ok())
                    {
                        bytes[b as usize] = Some(id);
                    }
                }
                _ => {}
            }
        }
        // Longest first; of equal length the lower id (a fixed order).
        special.sort_by(|a, b| b.0.len().cmp(&a.0.len()).then(a.1.cmp(&b.1)));
        Ok(Spm {
            tokens,
            scores,
            ids,
            special,
            bytes,
            types,
        })
    }

    /// How many tokens the vocabulary has.
    pub fn vocab_size(&self) -> usize {
        self.tokens.len()
    }

    /// The id of `token`'s text, if it is one.
    pub fn id(&self, token: &str) -> Option<u32> {
        self.ids.get(token).copied()
    }

    /// The tokens of `text`.
    pub fn encode(&self, text: &str) -> Result<Vec<u32>, TokenizerError> {
        // Fragments: raw text, or a special token's id.
        let mut frags: Vec<Result<&str, u32>> = vec![Ok(text)];
        for (s, id) in &self.special {
            if !text.contains(s.as_str()) {
                continue;
            }
            let mut next = Vec::with_capacity(frags.len());
            for f in frags {
                let Ok(raw) = f else {
                    next.push(f);
                    continue;
                };
                let mut rest = raw;
                while let Some(at) = rest.find(s.as_str()) {
                    if at > 0 {
                        next.push(Ok(&rest[..at]));
                    }
                    next.push(Err(*id));
                    rest = &rest[at + s.len()..];
                }
                if !rest.is_empty() {
                    next.push(Ok(rest));
                }
            }
            frags = next;
        }
        let mut out = Vec::new();
        for f in frags {
            match f {
                Ok(raw) => self.encode_raw(raw, &mut out)?,
                Err(id) => out.push(id),
            }
        }
        Ok(out)
    }

    /// SentencePiece merging of a text with no special tokens in it.
    fn encode_raw(&self, raw: &str, out: &mut Vec<u32>) -> Result<(), TokenizerError> {
        let text = raw.replace(' ', "\u{2581}");
        let n = text.chars().count();
        let mut pieces: Vec<Piece> = text
            .char_indices()
            .enumerate()
            .map(|(i, (at, c))| Piece {
                at,
                len: c.len_utf8(),
                prev: i.checked_sub(1),
                next: (i + 1 < n).then_some(i + 1),
            })
            .collect();
        let mut queue = BinaryHeap::new();
        let bigram = |pieces: &[Piece], l: Option<usize>, r: Option<usize>| {
            let (l, r) = (l?, r?);
            let size = pieces[l].len + pieces[r].len;
            let id = self.id(&text[pieces[l].at..pieces[l].at + size])?;
            Some(Bigram {
                score: self.scores[id as usize],
                left: l,
                size,
            })
        };
        for i in 1..n {
            queue.extend(bigram(&pieces, Some(i - 1), Some(i)));
        }
        while let Some(b) = queue.pop() {
            let l = b.left;
            let Some(r) = pieces[l].next else { continue };
            // Stale: one side merged since this pair was queued.
            if pieces[l].len == 0 || pieces[r].len == 0 || pieces[l].len + pieces[r].len != b.size {
                continue;
            }
            pieces[l].len = b.size;
            pieces[r].len = 0;
            pieces[l].next = pieces[r].next;
            if let Some(nn) = pieces[r].next {
                pieces[nn].prev = Some(l);
            }
            queue.extend(bigram(&pieces, pieces[l].prev, Some(l)));
            queue.extend(bigram(&pieces, Some(l), pieces[l].next));
        }
        let mut at = (n > 0).then_some(0);
        while let Some(i) = at {
            let p = pieces[i];
            let s = &text[p.at..p.at + p.len];
            match self.id(s) {
                Some(id) => out.push(id),
                None => {
                    for b in s.bytes() {
                        out.push(self.bytes[b as usize].ok_or(TokenizerError::NoByte(b))?);
                    }
                }
            }
            at = p.next;
        }
        Ok(())
    }

    /// The text of `ids` (byte tokens joined back into UTF-8, `▁` as spaces).
    pub fn decode(&self, ids: &[u32]) -> Result<String, TokenizerError> {
        let mut bytes = Vec::new();
        for &id in ids {
            let t = self
                .tokens
                .get(id as usize)
                .ok_or(TokenizerError::UnknownToken(id))?;
            match self.types[id as usize] {
                BYTE => match self.bytes.iter().position(|b| *b == Some(id)) {
                    Some(b) => bytes.push(b as u8),
                    None => bytes.extend_from_slice(t.as_bytes()),
                },
                _ => bytes.extend_from_slice(t.replace('\u{2581}', " ").as_bytes()),
            }
        }
        Ok(String::from_utf8_lossy(&bytes).into_owned())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small vocabulary: bytes, a few merges, one user-defined token.
    fn spm() -> Spm {
        let mut tokens = vec!["<pad>".to_string(), "<bos>".to_string(), "\n".to_string()];
        let mut types = vec![CONTROL, CONTROL, USER_DEFINED];
        for b in 0..=255u8 {
            tokens.push(format!("<0x{b:02X}>"));
            types.push(BYTE);
        }
        for t in [
            "▁", "p", "i", "c", "k", "▁p", "ic", "pick", "▁pick", "ck", "u", "▁u",
        ] {
            tokens.push(t.to_string());
            types.push(1);
        }
        // Scores: "▁pick" best, then "ic", "▁p", "ck"; "pick" never reachable from "▁p".
        let scores = tokens
            .iter()
            .map(|t| match t.as_str() {
                "▁pick" => -1.0,
                "ic" => -2.0,
                "▁p" => -3.0,
                "ck" => -4.0,
                "pick" => -5.0,
                _ => -10.0,
            })
            .collect();
        Spm::new(tokens, scores, types).unwrap()
    }

    #[test]
    fn pieces_merge_by_score_and_specials_stay_whole() {
        let t = spm();
        let ids = t.encode(" pick\npick").unwrap();
        let text: Vec<&str> = ids.iter().map(|&i| t.tokens[i as usize].as_str()).collect();
        // "ic" merges first, then "▁p"; "▁pic" and "ick" are no tokens, so "▁pick"
        // never forms. The newline is its own token, and the merging starts again after it.
        assert_eq!(text, ["▁p", "ic", "k", "\n", "p", "ic", "k"]);
        assert_eq!(t.decode(&ids).unwrap(), " pick\npick");
    }

    #[test]
    fn unknown_characters_fall_back_to_bytes() {
        let t = spm();
        let ids = t.encode("é u").unwrap();
        let text: Vec<&str> = ids.iter().map(|&i| t.tokens[i as usize].as_str()).collect();
        assert_eq!(text, ["<0xC3>", "<0xA9>", "▁u"]);
        assert_eq!(t.decode(&ids).unwrap(), "é u");
        assert!(Spm::new(vec!["a".into()], vec![], vec![]).is_err());
    }
}
