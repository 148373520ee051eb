//! The live view: the recording's channels served over the Foxglove WebSocket protocol by the
//! Foxglove SDK's server, so Foxglove, Lichtblick or PlotJuggler (its "Foxglove WebSocket"
//! source) plot the loop while it runs.
//!
//! The channels are those of `recording.mcap`: the same topics, the same protobuf schema
//! ([`crate::schema`]), the same bytes (the recorder thread encodes each message once and logs it
//! to both). A viewer that is slow or stalled costs the loop nothing: the SDK keeps a bounded
//! queue per client and drops its oldest messages when it is full; logging never waits.
//!
//! The server runs on a tokio runtime of its own with one worker thread (the machine this is
//! built for has two cores, and the loop's processes need them).

use crate::schema::{Encoded, ENCODING, FILE_DESCRIPTOR_SET, SCHEMAS, TOPICS};
use foxglove::{
    Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};
use std::net::SocketAddr;
use std::sync::Arc;

/// Messages queued per client before the oldest are dropped: 2.5 s of the four 1 kHz streams.
pub const CLIENT_BACKLOG: usize = 10_000;

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveViewError {
    #[error("--foxglove {0:?}: not HOST:PORT (for example 127.0.0.1:8765)")]
    Address(String),
    #[error("--foxglove {addr}: cannot serve there: {why}")]
    Serve { addr: String, why: String },
}

/// A running live view.
pub struct LiveView {
    /// The channels' context: it must live as long as they do (the server holds it weakly).
    _ctx: Arc<Context>,
    channels: Vec<Arc<RawChannel>>,
    server: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    /// Where it listens (the port is the one bound, also when 0 was asked for).
    pub addr: SocketAddr,
}

/// `HOST:PORT` → (host, port).
pub fn parse_addr(addr: &str) -> Result<(String, u16), LiveViewError> {
    let bad = || LiveViewError::Address(addr.to_string());
    let (host, port) = addr.rsplit_once(':').ok_or_else(bad)?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        return Err(bad());
    }
    Ok((host.to_string(), port.parse().map_err(|_| bad())?))
}

impl LiveView {
    /// Serves on `addr` (`HOST:PORT`; port 0 picks a free one, see [`LiveView::addr`]).
    pub fn start(addr: &str) -> Result<Self, LiveViewError> {
        let (host, port) = parse_addr(addr)?;
        // A host name (not an IP address) is shown as the loopback address it usually is.
        let ip = host
            .parse()
            .unwrap_or(std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST));
        let serve = |why: String| LiveViewError::Serve {
            addr: addr.to_string(),
            why,
        };
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("foxglove")
            .enable_all()
            .build()
            .map_err(|e| serve(e.to_string()))?;
        let ctx = Context::new();
        let mut channels = Vec::new();
        for (topic, schema) in TOPICS.iter().zip(SCHEMAS) {
            let ch = ctx
                .channel_builder(*topic)
                .message_encoding(ENCODING)
                .schema(Schema::new(schema, ENCODING, FILE_DESCRIPTOR_SET))
                .build_raw()
                .map_err(|e| serve(e.to_string()))?;
            channels.push(ch);
        }
        let server = WebSocketServer::new()
            .context(&ctx)
            .name("ramp monitor")
            .bind(host, port)
            .message_backlog_size(CLIENT_BACKLOG)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| serve(e.to_string()))?;
        let addr = SocketAddr::new(ip, server.port());
        Ok(Self {
            _ctx: ctx,
            channels,
            server: Some(server),
            runtime: Some(runtime),
            addr,
        })
    }

    /// Logs one encoded message to every subscribed client (a no-op without one).
    pub fn log(&self, e: &Encoded<'_>) {
        let ch = &self.channels[e.topic];
        if ch.has_sinks() {
            ch.log_with_meta(e.data, PartialMetadata::with_log_time(e.log_ns));
        }
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    /// Closes the connections and stops the server.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(s) = self.server.take() {
            let h = s.stop();
            if let Some(rt) = &self.runtime {
                // The shutdown completes once the clients' tasks end; a client that does not
                // read cannot hold it up for long.
                let _ = rt.block_on(async {
                    tokio::time::timeout(std::time::Duration::from_secs(2), h.wait()).await
                });
            }
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(1));
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.shutdown();
    }
}

impl crate::recording::tap::Viewer for LiveView {
    fn log(&self, e: &Encoded<'_>) {
        LiveView::log(self, e)
    }
    fn clients(&self) -> usize {
        LiveView::clients(self)
    }
    fn stop(self: Box<Self>) {
        LiveView::stop(*self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_address_is_host_and_port() {
        assert_eq!(
            parse_addr("127.0.0.1:8765").unwrap(),
            ("127.0.0.1".into(), 8765)
        );
        assert_eq!(parse_addr("[::1]:0").unwrap(), ("::1".into(), 0));
        for bad in ["8765", ":8765", "localhost:", "localhost:99999", "x:y"] {
            assert!(parse_addr(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_port_in_use_is_an_error_that_names_it() {
        let first = LiveView::start("127.0.0.1:0").unwrap();
        let taken = format!("127.0.0.1:{}", first.addr.port());
        let e = LiveView::start(&taken).err().expect("the port is taken");
        assert!(e.to_string().contains(&taken), "{e}");
        first.stop();
    }
}
