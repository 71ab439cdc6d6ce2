//! The zenoh flags every actor command shares, parsed once into a `zenoh::Config`.
//!
//! Defaults need no flags: multicast scouting is always off; a host (the all-in-one
//! commands and `sayzen sim`) listens on `tcp/127.0.0.1:7447`; everything else connects
//! there and listens only on a loopback port of its own.

use std::path::PathBuf;

use anyhow::{anyhow, Context, Result};
use sayzen_schemas::Keys;

/// The default endpoint of the process that hosts the bus.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// zenoh session mode.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// A peer of a mesh.
    Peer,
    /// A client of a router or peer.
    Client,
    /// A router.
    Router,
}

/// How a command joins the bus when no flags say otherwise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Listens on the default endpoint (`run`, `demo`, `sim`).
    Host,
    /// A peer that connects to the default endpoint (`skills`, `planner`, `recorder`).
    Member,
    /// A client that connects to the default endpoint (`instruct`, `status`, …).
    Client,
}

/// zenoh flags shared by every actor command.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ZenohArgs {
    /// A zenoh json5 configuration file (flags below override it).
    #[arg(short = 'c', long = "config", global = true)]
    pub config: Option<PathBuf>,
    /// Session mode.
    #[arg(short = 'm', long = "mode", value_enum, global = true)]
    pub mode: Option<Mode>,
    /// Endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(short = 'e', long = "connect", global = true)]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(short = 'l', long = "listen", global = true)]
    pub listen: Vec<String>,
    /// Robot name: every key lives under sayzen/<robot>/.
    #[arg(long = "robot", default_value = "bot", global = true)]
    pub robot: String,
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".into())
}

impl ZenohArgs {
    /// Flags for a test or a tool: listen on `listen`, connect to `connect`.
    pub fn loopback(listen: &[&str], connect: &[&str]) -> Self {
        ZenohArgs {
            listen: listen.iter().map(|s| s.to_string()).collect(),
            connect: connect.iter().map(|s| s.to_string()).collect(),
            robot: "bot".into(),
            ..Default::default()
        }
    }

    /// The key builders of this robot.
    pub fn keys(&self) -> Result<Keys> {
        Keys::new(&self.robot).map_err(|e| anyhow!("--robot: {e}"))
    }

    /// The zenoh configuration for a command in `role`.
    pub fn to_config(&self, role: Role) -> Result<zenoh::Config> {
        let z = |e: zenoh::Error| anyhow::Error::from_boxed(e);
        let mut c = match &self.config {
            Some(p) => zenoh::Config::from_file(p)
                .map_err(z)
                .with_context(|| format!("reading zenoh configuration {}", p.display()))?,
            None => zenoh::Config::default(),
        };
        c.insert_json5("scouting/multicast/enabled", "false")
            .map_err(z)?;
        let from_file = self.config.is_some();
        // A configuration file's mode stands unless -m says otherwise.
        let file_mode = match c.get_json("mode").ok().as_deref() {
            Some("\"client\"") => Some(Mode::Client),
            Some("\"router\"") => Some(Mode::Router),
            Some("\"peer\"") => Some(Mode::Peer),
            _ => None,
        };
        let mode = self
            .mode
            .or(file_mode.filter(|_| from_file))
            .unwrap_or(match role {
                Role::Host | Role::Member => Mode::Peer,
                Role::Client => Mode::Client,
            });
        let mode_name = match mode {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        };
        c.insert_json5("mode", &format!("\"{mode_name}\""))
            .map_err(z)?;
        let listen = if !self.listen.is_empty() {
            self.listen.clone()
        } else if from_file {
            Vec::new()
        } else {
            match (role, mode) {
                (_, Mode::Client) => Vec::new(),
                (Role::Host, _) => vec![DEFAULT_ENDPOINT.to_string()],
                _ => vec!["tcp/127.0.0.1:0".to_string()],
            }
        };
        if !listen.is_empty() {
            c.insert_json5("listen/endpoints", &json_list(&listen))
                .map_err(z)?;
        }
        let connect = if !self.connect.is_empty() {
            self.connect.clone()
        } else if from_file || role == Role::Host {
            Vec::new()
        } else {
            vec![DEFAULT_ENDPOINT.to_string()]
        };
        if !connect.is_empty() {
            c.insert_json5("connect/endpoints", &json_list(&connect))
                .map_err(z)?;
        }
        Ok(c)
    }

    /// Opens a session for `role`.
    pub async fn open(&self, role: Role) -> Result<zenoh::Session> {
        let cfg = self.to_config(role)?;
        zenoh::open(cfg).await.map_err(|e| {
            let why = without_source_location(&e.to_string());
            anyhow!("cannot open the zenoh session: {why} (is another sayzen already listening on the endpoint, or none running to connect to?)")
        })
    }
}

/// zenoh's error text without the source file and line it appends (`… at /root/.cargo/…
/// /orchestrator.rs:447.`): a user reads what failed, not where in zenoh.
fn without_source_location(text: &str) -> String {
    match text.find(" at /") {
        Some(i) if text[i..].contains(".rs:") => text[..i].trim_end().to_string(),
        _ => text.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_errors_lose_their_source_location() {
        let e = "Unable to connect to any of [Single(tcp/127.0.0.1:7447)]!  at /root/.cargo/registry/src/zenoh-1.10.2/src/net/runtime/orchestrator.rs:447.";
        assert_eq!(
            without_source_location(e),
            "Unable to connect to any of [Single(tcp/127.0.0.1:7447)]!"
        );
        assert_eq!(
            without_source_location("no route at /dev/null"),
            "no route at /dev/null"
        );
    }

    #[test]
    fn defaults_turn_multicast_off_and_use_loopback() {
        let args = ZenohArgs::loopback(&[], &[]);
        for role in [Role::Host, Role::Member, Role::Client] {
            let c = args.to_config(role).unwrap();
            assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
            let eps = format!(
                "{} {}",
                c.get_json("listen/endpoints").unwrap_or_default(),
                c.get_json("connect/endpoints").unwrap_or_default()
            );
            assert!(eps.contains("127.0.0.1"), "{role:?}: {eps}");
        }
    }
}
