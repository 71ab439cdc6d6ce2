//! Recorder throughput beside a bare `mcap::Writer` loop, in one process.
//!
//! Both loops write the same payloads (a sayzen header, then data taken from a pool of
//! seeded random bytes so zstd cannot just repeat the previous message) to 10 channels,
//! with zstd chunks of the recorder's default size, into a sink that discards the bytes
//! (so the page cache does not add its noise). The recorder also parses each header,
//! counts gaps, keeps per-channel stats and flushes on its one-second timer.
//!
//! `cargo bench -p sayzen-recorder --bench recorder [-- --quick]`

use std::collections::BTreeMap;
use std::io::{Seek, SeekFrom, Write};
use std::time::Instant;

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions, Writer};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sayzen_recorder::{Recorder, RecorderConfig};

const CHANNELS: usize = 10;
const SEQ_WIDTH: usize = 20;

/// A reusable payload: `{"header":{"seq":<padded>,"stamp_ns":<padded>,"source":"bench"},"data":"…"}`.
struct Payload {
    buf: Vec<u8>,
    seq_at: usize,
    stamp_at: usize,
    data_at: usize,
    data_len: usize,
}

impl Payload {
    fn new(size: usize) -> Payload {
        let head = format!(
            r#"{{"header":{{"version":1,"seq":{:>w$},"tick":0,"stamp_ns":{:>w$},"source":"bench"}},"data":""#,
            0,
            0,
            w = SEQ_WIDTH
        );
        let seq_at = head.find(r#""seq":"#).unwrap() + 6;
        let stamp_at = head.find(r#""stamp_ns":"#).unwrap() + 11;
        let tail = "\"}";
        let data_len = size.saturating_sub(head.len() + tail.len()).max(1);
        let mut buf = head.into_bytes();
        let data_at = buf.len();
        buf.resize(data_at + data_len, b'a');
        buf.extend_from_slice(tail.as_bytes());
        Payload {
            buf,
            seq_at,
            stamp_at,
            data_at,
            data_len,
        }
    }

    /// Writes `seq`, `stamp` and the next slice of `pool` into the buffer.
    fn fill(&mut self, seq: u64, stamp: u64, pool: &[u8], offset: usize) -> &[u8] {
        write_padded(&mut self.buf[self.seq_at..self.seq_at + SEQ_WIDTH], seq);
        write_padded(
            &mut self.buf[self.stamp_at..self.stamp_at + SEQ_WIDTH],
            stamp,
        );
        let start = offset % (pool.len() - self.data_len);
        self.buf[self.data_at..self.data_at + self.data_len]
            .copy_from_slice(&pool[start..start + self.data_len]);
        &self.buf
    }
}

/// Right-aligns `v` in `out`, padded with spaces (valid JSON whitespace).
fn write_padded(out: &mut [u8], mut v: u64) {
    let mut i = out.len();
    loop {
        i -= 1;
        out[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 || i == 0 {
            break;
        }
    }
    for b in &mut out[..i] {
        *b = b' ';
    }
}

fn pool(len: usize) -> Vec<u8> {
    const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    (0..len)
        .map(|_| ALPHABET[rng.gen_range(0..ALPHABET.len())])
        .collect()
}

struct Run {
    seconds: f64,
    messages: u64,
    bytes: u64,
}

impl Run {
    fn rate(&self) -> f64 {
        self.messages as f64 / self.seconds
    }
    fn mb_per_s(&self) -> f64 {
        self.bytes as f64 / self.seconds / 1e6
    }
}

/// A sink that keeps no bytes, only its length: both loops write here, so the table
/// compares CPU work (encoding, zstd, bookkeeping) without the page cache's noise.
#[derive(Default)]
struct Null {
    pos: u64,
    len: u64,
}

impl Write for Null {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.pos += buf.len() as u64;
        self.len = self.len.max(self.pos);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for Null {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.pos = match to {
            SeekFrom::Start(p) => p,
            SeekFrom::End(d) => self.len.saturating_add_signed(d),
            SeekFrom::Current(d) => self.pos.saturating_add_signed(d),
        };
        Ok(self.pos)
    }
}

fn bare(size: usize, n: u64, pool: &[u8]) -> Run {
    let file = Null::default();
    let defaults = RecorderConfig::default();
    let opts = WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .chunk_size(Some(defaults.chunk_size))
        .profile("");
    let mut w = Writer::with_options(file, opts).unwrap();
    let schema = w
        .add_schema("bench", "jsonschema", br#"{"type":"object"}"#)
        .unwrap();
    let ids: Vec<u16> = (0..CHANNELS)
        .map(|k| {
            w.add_channel(
                schema,
                &format!("sayzen/bot/bench/ch{k}"),
                "json",
                &BTreeMap::new(),
            )
            .unwrap()
        })
        .collect();
    let mut payloads: Vec<Payload> = (0..CHANNELS).map(|_| Payload::new(size)).collect();
    let start = Instant::now();
    let mut bytes = 0;
    for i in 0..n {
        let k = (i as usize) % CHANNELS;
        let t = start.elapsed().as_nanos() as u64;
        let p = payloads[k].fill(i / CHANNELS as u64, t, pool, i as usize * 977);
        bytes += p.len() as u64;
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: ids[k],
                sequence: i as u32,
                log_time: t,
                publish_time: t,
            },
            p,
        )
        .unwrap();
    }
    w.finish().unwrap();
    Run {
        seconds: start.elapsed().as_secs_f64(),
        messages: n,
        bytes,
    }
}

fn recorder(size: usize, n: u64, pool: &[u8]) -> Run {
    let mut rec = Recorder::new(Null::default(), "null", RecorderConfig::default()).unwrap();
    let keys: Vec<String> = (0..CHANNELS)
        .map(|k| format!("sayzen/bot/bench/ch{k}"))
        .collect();
    let mut payloads: Vec<Payload> = (0..CHANNELS).map(|_| Payload::new(size)).collect();
    let start = Instant::now();
    let mut bytes = 0;
    for i in 0..n {
        let k = (i as usize) % CHANNELS;
        let t = start.elapsed().as_nanos() as u64;
        let p = payloads[k].fill(i / CHANNELS as u64, t, pool, i as usize * 977);
        bytes += p.len() as u64;
        rec.record(&keys[k], p, t).unwrap();
    }
    let status = rec.finish(start.elapsed().as_nanos() as u64).unwrap();
    let gaps: u64 = status.channels.iter().map(|c| c.gaps).sum();
    assert_eq!(gaps, 0, "the bench numbers every message in order");
    Run {
        seconds: start.elapsed().as_secs_f64(),
        messages: n,
        bytes,
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let pool = pool(32 << 20);
    let rounds = if quick { 1 } else { 7 };
    println!("{rounds} paired rounds, order alternating; median rates; ratio = median of the per-round ratios (min–max)");
    println!("| payload | messages | bare mcap::Writer msg/s | bare MB/s | sayzen Recorder msg/s | Recorder MB/s | ratio |");
    println!("|---|---|---|---|---|---|---|");
    for (size, n) in [(100usize, 500_000u64), (16 * 1024, 20_000)] {
        let n = if quick { n / 10 } else { n };
        // Pairs of runs, the order swapped every round.
        let (mut b, mut r, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
        for round in 0..rounds {
            let (x, y) = if round % 2 == 0 {
                let x = bare(size, n, &pool);
                (x, recorder(size, n, &pool))
            } else {
                let y = recorder(size, n, &pool);
                (bare(size, n, &pool), y)
            };
            ratios.push(y.rate() / x.rate());
            b.push(x);
            r.push(y);
        }
        ratios.sort_by(f64::total_cmp);
        let median = |v: &mut Vec<Run>| {
            v.sort_by(|x, y| x.rate().total_cmp(&y.rate()));
            v.swap_remove(v.len() / 2)
        };
        let (b, r) = (median(&mut b), median(&mut r));
        println!(
            "| {} B | {n} | {:.0} | {:.1} | {:.0} | {:.1} | {:.2} ({:.2}–{:.2}) |",
            b.bytes / b.messages,
            b.rate(),
            b.mb_per_s(),
            r.rate(),
            r.mb_per_s(),
            ratios[ratios.len() / 2],
            ratios[0],
            ratios[ratios.len() - 1]
        );
    }
}
