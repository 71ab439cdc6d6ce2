//! Replay scheduling without the clock: which recorded message is due at a given wall
//! time, at a given rate, with pause, resume, seek and looping. The caller passes the
//! time in and publishes what [`Player::poll`] hands out.

use crate::read::RecordedMessage;

/// What to replay and how fast.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayConfig {
    /// Multiple of the recorded speed; 0 sends as fast as possible.
    pub rate: f64,
    /// Start again from the beginning at the end.
    pub looping: bool,
    /// Only topics matching one of these globs (`*` within a chunk, `**` across
    /// chunks); empty: every topic. A glob matches the whole key or the key without its
    /// `sayzen/<robot>/` prefix.
    pub topics: Vec<String>,
    /// Seconds from the recording's start to begin at.
    pub start_s: Option<f64>,
    /// Seconds from the recording's start to stop at.
    pub end_s: Option<f64>,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        ReplayConfig {
            rate: 1.0,
            looping: false,
            topics: Vec::new(),
            start_s: None,
            end_s: None,
        }
    }
}

/// Why a replay cannot start.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReplayError {
    /// A rate that is negative or not a number.
    #[error("the rate must be a number ≥ 0 (it is {0})")]
    BadRate(f64),
    /// A start or end outside the recording, or start after end.
    #[error("{0}")]
    BadRange(String),
    /// Nothing selected.
    #[error("no recorded message matches the topics and times asked for")]
    Nothing,
}

/// Whether `glob` matches `text`: `**` any run of characters, `*` any run without `/`,
/// `?` one character other than `/`.
pub fn glob_match(glob: &str, text: &str) -> bool {
    let (g, t): (Vec<char>, Vec<char>) = (glob.chars().collect(), text.chars().collect());
    // dp[j]: glob[..i] matches text[..j].
    let mut dp = vec![false; t.len() + 1];
    dp[0] = true;
    let mut i = 0;
    while i < g.len() {
        let mut next = vec![false; t.len() + 1];
        if g[i] == '*' {
            let deep = g.get(i + 1) == Some(&'*');
            let mut reach = false;
            for j in 0..=t.len() {
                // Extend a match that has been reached, unless a `/` blocks a single star.
                if j > 0 && reach && (deep || t[j - 1] != '/') {
                    next[j] = true;
                } else {
                    reach = false;
                }
                if dp[j] {
                    next[j] = true;
                    reach = true;
                }
                reach |= next[j];
            }
            i += if deep { 2 } else { 1 };
        } else {
            for j in 1..=t.len() {
                next[j] = dp[j - 1] && (g[i] == t[j - 1] || (g[i] == '?' && t[j - 1] != '/'));
            }
            i += 1;
        }
        dp = next;
    }
    dp[t.len()]
}

/// Whether a topic is selected by `globs` (empty: all).
pub fn selected(globs: &[String], topic: &str) -> bool {
    if globs.is_empty() {
        return true;
    }
    // `sayzen/<robot>/rest` → `rest`.
    let relative = topic.splitn(3, '/').nth(2).unwrap_or(topic);
    globs
        .iter()
        .any(|g| glob_match(g, topic) || glob_match(g, relative))
}

/// What to do now.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Poll {
    /// Publish message `index` (into the messages the player was built from), then poll
    /// again.
    Send(usize),
    /// Nothing due before this wall time, ns.
    WaitUntil(u64),
    /// Paused: wait for a command.
    Paused,
    /// The end (and not looping).
    Finished,
}

/// Where a replay is.
#[derive(Clone, Debug, PartialEq)]
pub struct PlayerStatus {
    /// Seconds from the recording's start of the playback clock.
    pub position_s: f64,
    /// Seconds of recording selected (start to end).
    pub duration_s: f64,
    /// Paused.
    pub paused: bool,
    /// Rate.
    pub rate: f64,
    /// Messages handed out so far (over all loops).
    pub sent: u64,
    /// Messages selected (per loop).
    pub total: usize,
    /// Loops completed.
    pub loops: u64,
    /// The end was reached (and not looping).
    pub finished: bool,
}

/// A replay's schedule and clock.
#[derive(Clone, Debug)]
pub struct Player {
    /// Selected messages: (index into the caller's messages, log time).
    schedule: Vec<(usize, u64)>,
    /// Recording start (first log time of the whole recording), ns.
    origin: u64,
    /// Log times of the selected range.
    first: u64,
    last: u64,
    rate: f64,
    looping: bool,
    pos: usize,
    /// Playback clock: at wall time `anchor_wall`, the log time was `anchor_log`.
    anchor_wall: u64,
    anchor_log: u64,
    paused: bool,
    started: bool,
    sent: u64,
    loops: u64,
}

impl Player {
    /// A player of `messages` (in log-time order, as [`crate::Recording::by_log_time`]
    /// gives them).
    pub fn new(messages: &[&RecordedMessage], cfg: &ReplayConfig) -> Result<Player, ReplayError> {
        if !(cfg.rate.is_finite() && cfg.rate >= 0.0) {
            return Err(ReplayError::BadRate(cfg.rate));
        }
        let origin = messages.first().map(|m| m.log_time).unwrap_or(0);
        let end_all = messages.last().map(|m| m.log_time).unwrap_or(0);
        let secs = |s: Option<f64>, name: &str| -> Result<Option<u64>, ReplayError> {
            match s {
                None => Ok(None),
                Some(s) if s.is_finite() && s >= 0.0 => {
                    Ok(Some(origin.saturating_add((s * 1e9) as u64)))
                }
                Some(s) => Err(ReplayError::BadRange(format!(
                    "--{name} must be seconds ≥ 0 (it is {s})"
                ))),
            }
        };
        let start = secs(cfg.start_s, "start")?.unwrap_or(origin);
        let end = secs(cfg.end_s, "end")?.unwrap_or(end_all);
        if start > end {
            return Err(ReplayError::BadRange(format!(
                "--start {:.3} s is after --end {:.3} s",
                (start - origin) as f64 / 1e9,
                (end - origin) as f64 / 1e9
            )));
        }
        let schedule: Vec<(usize, u64)> = messages
            .iter()
            .enumerate()
            .filter(|(_, m)| m.log_time >= start && m.log_time <= end)
            .filter(|(_, m)| selected(&cfg.topics, &m.channel.topic))
            .map(|(i, m)| (i, m.log_time))
            .collect();
        if schedule.is_empty() {
            return Err(ReplayError::Nothing);
        }
        Ok(Player {
            schedule,
            origin,
            first: start,
            last: end,
            rate: cfg.rate,
            looping: cfg.looping,
            pos: 0,
            anchor_wall: 0,
            anchor_log: start,
            paused: false,
            started: false,
            sent: 0,
            loops: 0,
        })
    }

    /// The playback clock's log time at wall time `now`.
    fn clock(&self, now: u64) -> u64 {
        if self.paused || !self.started {
            return self.anchor_log;
        }
        if self.rate == 0.0 {
            return u64::MAX;
        }
        let dt = now.saturating_sub(self.anchor_wall) as f64 * self.rate;
        self.anchor_log.saturating_add(dt as u64)
    }

    /// What is due at wall time `now`.
    pub fn poll(&mut self, now: u64) -> Poll {
        if !self.started {
            self.started = true;
            self.anchor_wall = now;
        }
        if self.paused {
            return Poll::Paused;
        }
        if self.pos >= self.schedule.len() {
            if !self.looping {
                return Poll::Finished;
            }
            self.loops += 1;
            self.pos = 0;
            self.anchor_wall = now;
            self.anchor_log = self.first;
        }
        let (index, t) = self.schedule[self.pos];
        if t <= self.clock(now) {
            self.pos += 1;
            self.sent += 1;
            return Poll::Send(index);
        }
        // rate > 0 here: the clock would have passed t otherwise.
        let wait = ((t - self.clock(now)) as f64 / self.rate).ceil() as u64;
        Poll::WaitUntil(now.saturating_add(wait.max(1)))
    }

    /// Stops the clock at wall time `now`.
    pub fn pause(&mut self, now: u64) {
        if !self.paused {
            self.anchor_log = self.clock(now).min(self.last);
            self.anchor_wall = now;
            self.paused = true;
        }
    }

    /// Starts the clock again at wall time `now`.
    pub fn resume(&mut self, now: u64) {
        if self.paused {
            self.paused = false;
            self.anchor_wall = now;
        }
    }

    /// Moves the playback clock to `seconds` from the recording's start (clamped to the
    /// selected range); the next message is the first at or after it.
    pub fn seek(&mut self, now: u64, seconds: f64) -> Result<(), ReplayError> {
        if !(seconds.is_finite() && seconds >= 0.0) {
            return Err(ReplayError::BadRange(format!(
                "seek to {seconds}: seconds must be ≥ 0"
            )));
        }
        let t = self
            .origin
            .saturating_add((seconds * 1e9) as u64)
            .clamp(self.first, self.last);
        self.pos = self.schedule.partition_point(|&(_, lt)| lt < t);
        self.anchor_log = t;
        self.anchor_wall = now;
        self.started = true;
        Ok(())
    }

    /// Where the replay is at wall time `now`.
    pub fn status(&self, now: u64) -> PlayerStatus {
        let clock = if self.rate == 0.0 && !self.paused && self.started {
            self.schedule
                .get(self.pos.saturating_sub(1))
                .map_or(self.first, |s| s.1)
        } else {
            self.clock(now).min(self.last)
        };
        PlayerStatus {
            position_s: clock.saturating_sub(self.origin) as f64 / 1e9,
            duration_s: (self.last - self.first) as f64 / 1e9,
            paused: self.paused,
            rate: self.rate,
            sent: self.sent,
            total: self.schedule.len(),
            loops: self.loops,
            finished: !self.looping && self.pos >= self.schedule.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::read::ChannelRecord;

    fn messages(times_ms: &[(u64, &str)]) -> Vec<RecordedMessage> {
        times_ms
            .iter()
            .enumerate()
            .map(|(i, &(t, topic))| RecordedMessage {
                channel: Arc::new(ChannelRecord {
                    topic: topic.to_string(),
                    message_encoding: "json".into(),
                    schema: None,
                    metadata: Default::default(),
                }),
                sequence: i as u32,
                log_time: 1_000_000_000 + t * 1_000_000,
                publish_time: 0,
                data: vec![i as u8],
            })
            .collect()
    }

    /// Runs a player to its end against a simulated clock; returns (index, wall ms).
    fn drive(p: &mut Player, mut now: u64, limit: usize) -> Vec<(usize, u64)> {
        let mut out = Vec::new();
        while out.len() < limit {
            match p.poll(now) {
                Poll::Send(i) => out.push((i, now / 1_000_000)),
                Poll::WaitUntil(t) => now = t,
                Poll::Paused | Poll::Finished => break,
            }
        }
        out
    }

    #[test]
    fn globs_match_chunks_and_runs() {
        assert!(glob_match("sayzen/*/sim/obs", "sayzen/bot/sim/obs"));
        assert!(!glob_match("sayzen/*/obs", "sayzen/bot/sim/obs"));
        assert!(glob_match("sayzen/**", "sayzen/bot/sim/obs"));
        assert!(glob_match("**/obs", "sayzen/bot/sim/obs"));
        assert!(glob_match("viz/*", "viz/scene"));
        assert!(glob_match("sk?lls/*/result/*", "skills/pick/result/g1"));
        assert!(!glob_match("viz/*", "viz/a/b"));
        assert!(glob_match("", ""));
        assert!(!glob_match("a", ""));
        assert!(selected(&["viz/*".into()], "sayzen/bot/viz/tf"));
        assert!(!selected(&["viz/*".into()], "sayzen/bot/sim/obs"));
    }

    #[test]
    fn spacing_is_kept_and_scaled_with_ties_in_file_order() {
        let msgs = messages(&[(0, "a"), (100, "b"), (100, "c"), (300, "a")]);
        let refs: Vec<&RecordedMessage> = msgs.iter().collect();
        let mut p = Player::new(
            &refs,
            &ReplayConfig {
                rate: 2.0,
                ..Default::default()
            },
        )
        .unwrap();
        let sent = drive(&mut p, 5_000_000_000, 100);
        assert_eq!(sent, vec![(0, 5000), (1, 5050), (2, 5050), (3, 5150)]);
        assert_eq!(p.poll(6_000_000_000), Poll::Finished);
        assert!(p.status(0).finished);
    }

    #[test]
    fn rate_zero_sends_everything_at_once_and_loops() {
        let msgs = messages(&[(0, "a"), (500, "b"), (900, "c")]);
        let refs: Vec<&RecordedMessage> = msgs.iter().collect();
        let cfg = ReplayConfig {
            rate: 0.0,
            looping: true,
            ..Default::default()
        };
        let mut p = Player::new(&refs, &cfg).unwrap();
        let sent = drive(&mut p, 7, 7);
        assert_eq!(
            sent.iter().map(|s| s.0).collect::<Vec<_>>(),
            vec![0, 1, 2, 0, 1, 2, 0]
        );
        assert_eq!(p.status(7).loops, 2);
    }

    #[test]
    fn topics_start_and_end_select() {
        let msgs = messages(&[
            (0, "sayzen/bot/sim/obs"),
            (100, "sayzen/bot/viz/tf"),
            (200, "sayzen/bot/sim/obs"),
            (300, "sayzen/bot/sim/obs"),
        ]);
        let refs: Vec<&RecordedMessage> = msgs.iter().collect();
        let cfg = ReplayConfig {
            rate: 0.0,
            topics: vec!["sim/*".into()],
            start_s: Some(0.05),
            end_s: Some(0.25),
            ..Default::default()
        };
        let mut p = Player::new(&refs, &cfg).unwrap();
        assert_eq!(drive(&mut p, 0, 10), vec![(2, 0)]);
        let bad = ReplayConfig {
            start_s: Some(0.3),
            end_s: Some(0.1),
            ..Default::default()
        };
        assert!(matches!(
            Player::new(&refs, &bad),
            Err(ReplayError::BadRange(_))
        ));
        let none = ReplayConfig {
            topics: vec!["nothing/*".into()],
            ..Default::default()
        };
        assert_eq!(Player::new(&refs, &none).unwrap_err(), ReplayError::Nothing);
        let rate = ReplayConfig {
            rate: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(
            Player::new(&refs, &rate),
            Err(ReplayError::BadRate(_))
        ));
    }

    #[test]
    fn pause_resume_and_seek_move_the_clock() {
        let msgs = messages(&[(0, "a"), (1000, "b"), (2000, "c"), (3000, "d")]);
        let refs: Vec<&RecordedMessage> = msgs.iter().collect();
        let mut p = Player::new(&refs, &ReplayConfig::default()).unwrap();
        let s = 1_000_000_000u64;
        assert_eq!(p.poll(10 * s), Poll::Send(0));
        assert_eq!(p.poll(10 * s), Poll::WaitUntil(11 * s));
        p.pause(10 * s + s / 2);
        assert_eq!(p.poll(20 * s), Poll::Paused);
        assert!((p.status(20 * s).position_s - 0.5).abs() < 1e-9);
        p.resume(20 * s);
        // Half a second of recording is left before message 1.
        assert_eq!(p.poll(20 * s), Poll::WaitUntil(20 * s + s / 2));
        assert_eq!(p.poll(20 * s + s / 2), Poll::Send(1));
        p.seek(21 * s, 2.5).unwrap();
        assert_eq!(p.poll(21 * s), Poll::WaitUntil(21 * s + s / 2));
        assert_eq!(p.poll(21 * s + s / 2), Poll::Send(3));
        p.seek(22 * s, 0.0).unwrap();
        assert_eq!(p.poll(22 * s), Poll::Send(0));
        assert!(p.seek(0, -1.0).is_err());
    }
}
