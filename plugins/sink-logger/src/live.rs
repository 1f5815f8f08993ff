//! The live view: the logger's messages, as it writes them to the MCAP
//! (its topics, Foxglove's schemas, `/tf`, `/scene`, the camera frames,
//! `/log`), served over the Foxglove WebSocket protocol
//! (`foxglove.websocket.v1`) by Foxglove's own SDK, so that Foxglove (or
//! any client of that protocol) shows the operation while it runs.
//!
//! Off the control loop: it runs on the writer thread and a tokio runtime
//! of its own; a slow client loses messages in the SDK's per-client queue
//! (`message_backlog_size`), never the loop's time. The server is
//! view-only: it advertises no client publishing, services or parameters,
//! so nothing a client sends reaches the bus (tested). There is no
//! authentication in the protocol: serve on loopback (the default) and
//! reach it through an SSH tunnel from elsewhere.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;

use foxglove::{
    ChannelBuilder, Context, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};

/// The default address of `trocar run --foxglove`.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Messages a client may be behind before it loses some.
const BACKLOG: usize = 1024;

/// A running server.
pub struct Live {
    runtime: Option<tokio::runtime::Runtime>,
    context: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    channels: BTreeMap<String, Arc<RawChannel>>,
    /// Where it listens.
    pub addr: SocketAddr,
}

impl std::fmt::Debug for Live {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Live")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

impl Live {
    /// Serves on `addr` (`host:port`; port 0 picks a free one).
    ///
    /// # Errors
    /// A bad address, or one that cannot be bound.
    pub fn start(addr: &str, name: &str) -> Result<Self, String> {
        let parsed: SocketAddr = addr
            .parse()
            .map_err(|_| format!("live = \"{addr}\": give host:port, e.g. \"{DEFAULT_ADDR}\""))?;
        if !parsed.ip().is_loopback() {
            eprintln!(
                "sink-logger: warning: the live view on {addr} has no authentication: anyone who reaches it sees the operation (serve on 127.0.0.1 and tunnel)"
            );
        }
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("trocar-foxglove")
            .enable_all()
            .build()
            .map_err(|e| format!("cannot start the live view's runtime: {e}"))?;
        let context = Context::new();
        let server = WebSocketServer::new()
            .name(format!("trocar {name}"))
            .bind(parsed.ip().to_string(), parsed.port())
            .context(&context)
            .message_backlog_size(BACKLOG)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| format!("cannot serve the live view on {addr}: {e}"))?;
        let addr = SocketAddr::new(parsed.ip(), server.port());
        Ok(Self {
            runtime: Some(runtime),
            context,
            server: Some(server),
            channels: BTreeMap::new(),
            addr,
        })
    }

    /// Sends one message of `topic` (JSON under the JSON Schema `schema`)
    /// to the connected clients.
    /// `schema` gives the schema's name and text (asked for once a topic).
    pub fn publish(&mut self, topic: &str, schema: &dyn Fn() -> (String, String), text: &[u8]) {
        if !self.channels.contains_key(topic) {
            let (name, json) = schema();
            let built = ChannelBuilder::new(topic)
                .context(&self.context)
                .message_encoding("json")
                .schema(Schema::new(name, "jsonschema", json.into_bytes()))
                .build_raw();
            match built {
                Ok(c) => {
                    self.channels.insert(topic.to_string(), c);
                }
                Err(e) => {
                    eprintln!("sink-logger: live view: cannot add channel {topic}: {e}");
                    return;
                }
            }
        }
        if let Some(c) = self.channels.get(topic) {
            c.log(text);
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            drop(s.stop());
        }
        self.channels.clear();
        // The runtime's threads end before the plugin library may be
        // unloaded.
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(2));
        }
    }
}
