//! A Foxglove WebSocket server (`foxglove.websocket.v1`) fed from the bus: every key
//! under `sayzen/<robot>/` becomes a channel with its JSON Schema (Foxglove's own for
//! `viz/*`), advertised as it first appears; each client gets what it subscribes to.
//! `sayzen run --viz` and `sayzen replay --viz` serve it; open Foxglove, "Open
//! connection", `ws://127.0.0.1:8765`.

use std::sync::{Arc, Mutex};

use anyhow::{anyhow, Result};
use futures_util::{SinkExt, StreamExt};
use sayzen_recorder::foxglove::{self, Channel, Channels, Subscriptions};
use sayzen_schemas::Keys;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::broadcast;
use tokio::task::JoinHandle;
use tokio_tungstenite::tungstenite::handshake::server::{Request, Response};
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::Message;
use zenoh::Session;

use crate::bus::now_ns;

/// Where `--viz` serves by default (Foxglove's usual port).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// What the bus side hands to every connection.
#[derive(Clone, Debug)]
enum Event {
    Advertise(Channel),
    Data {
        channel: u32,
        log_time: u64,
        payload: Arc<Vec<u8>>,
    },
}

/// A running server; dropping it stops it.
pub struct VizServer {
    /// The address it listens on.
    pub addr: std::net::SocketAddr,
    tasks: Vec<JoinHandle<()>>,
}

impl Drop for VizServer {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

fn schema_of(keys: &Keys, topic: &str) -> (String, String) {
    let robot = keys.prefix().trim_start_matches("sayzen/");
    let name = sayzen_recorder::schema_name(robot, topic);
    (name.to_string(), sayzen_recorder::schema_text(name))
}

/// Serves Foxglove on `addr`, relaying every sample under the robot's prefix.
pub async fn serve(session: &Session, keys: &Keys, addr: &str) -> Result<VizServer> {
    let listener = TcpListener::bind(addr)
        .await
        .map_err(|e| anyhow!("--viz {addr}: {e}"))?;
    let local = listener.local_addr()?;
    let channels = Arc::new(Mutex::new(Channels::default()));
    let (tx, _) = broadcast::channel::<Event>(4096);
    let sub = session
        .declare_subscriber(keys.all())
        .await
        .map_err(anyhow::Error::from_boxed)?;
    let bus_task = {
        let (channels, tx, keys) = (channels.clone(), tx.clone(), keys.clone());
        tokio::spawn(async move {
            while let Ok(sample) = sub.recv_async().await {
                let topic = sample.key_expr().as_str();
                let (channel, new) = match channels.lock() {
                    Ok(mut c) => c.channel(topic, |t| schema_of(&keys, t)),
                    Err(_) => return,
                };
                if new {
                    let _ = tx.send(Event::Advertise(channel.clone()));
                }
                let _ = tx.send(Event::Data {
                    channel: channel.id,
                    log_time: now_ns(),
                    payload: Arc::new(sample.payload().to_bytes().to_vec()),
                });
            }
        })
    };
    let accept_task = {
        let (channels, tx) = (channels.clone(), tx.clone());
        tokio::spawn(async move {
            while let Ok((stream, peer)) = listener.accept().await {
                let (channels, rx) = (channels.clone(), tx.subscribe());
                tokio::spawn(async move {
                    if let Err(e) = connection(stream, channels, rx).await {
                        tracing::info!("foxglove client {peer}: {e}");
                    }
                });
            }
        })
    };
    tracing::info!("Foxglove WebSocket on ws://{local}");
    Ok(VizServer {
        addr: local,
        tasks: vec![bus_task, accept_task],
    })
}

async fn connection(
    stream: TcpStream,
    channels: Arc<Mutex<Channels>>,
    mut rx: broadcast::Receiver<Event>,
) -> Result<()> {
    let ws = tokio_tungstenite::accept_hdr_async(stream, |req: &Request, mut resp: Response| {
        let asks = req
            .headers()
            .get("sec-websocket-protocol")
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.split(',').any(|p| p.trim() == foxglove::SUBPROTOCOL));
        if asks {
            resp.headers_mut().insert(
                "sec-websocket-protocol",
                HeaderValue::from_static(foxglove::SUBPROTOCOL),
            );
        }
        Ok(resp)
    })
    .await?;
    let (mut out, mut inp) = ws.split();
    out.send(Message::text(foxglove::server_info(
        "sayzen",
        &now_ns().to_string(),
    )))
    .await?;
    let known = channels
        .lock()
        .map_err(|_| anyhow!("channel table poisoned"))?
        .all();
    if !known.is_empty() {
        out.send(Message::text(foxglove::advertise(&known))).await?;
    }
    let mut subs = Subscriptions::default();
    loop {
        tokio::select! {
            msg = inp.next() => match msg {
                None => return Ok(()),
                Some(Err(e)) => return Err(e.into()),
                Some(Ok(Message::Text(t))) => {
                    if let Err(e) = subs.handle(&t) {
                        out.send(Message::text(foxglove::status(2, &e.to_string()))).await?;
                    }
                }
                Some(Ok(Message::Close(_))) => return Ok(()),
                Some(Ok(_)) => {}
            },
            ev = rx.recv() => match ev {
                Ok(Event::Advertise(c)) => out.send(Message::text(foxglove::advertise(&[c]))).await?,
                Ok(Event::Data { channel, log_time, payload }) => {
                    for s in subs.of(channel) {
                        out.send(Message::binary(foxglove::message_data(s, log_time, &payload))).await?;
                    }
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    out.send(Message::text(foxglove::status(1, &format!("{n} messages dropped: the viewer is too slow")))).await?;
                }
                Err(broadcast::error::RecvError::Closed) => return Ok(()),
            },
        }
    }
}
