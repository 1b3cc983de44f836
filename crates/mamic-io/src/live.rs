//! Watching the scene live in Foxglove: the SDK's WebSocket server on localhost, fed the
//! same `/scene` and `/tf` messages a recording holds (see [`crate::scene_messages`]).
//!
//! In Foxglove: *Open connection*, *Foxglove WebSocket*, the URL [`LiveView::url`] gives,
//! then a 3-D panel. Messages are stamped with the wall clock, since a run's episodes each
//! start their simulated time at zero again.
//!
//! Nothing is encoded unless a client has subscribed ([`LiveView::is_watched`]), so a live
//! view nobody watches costs a check per frame.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use foxglove::{Context, WebSocketServer, WebSocketServerHandle};

use mamic_sim::snapshot::SceneSnapshot;

use crate::scene_messages::SceneChannels;

/// The address the server binds: this machine only.
pub const LIVE_HOST: &str = "127.0.0.1";
/// Foxglove's usual WebSocket port.
pub const DEFAULT_LIVE_PORT: u16 = 8765;
/// How long a stopping view waits before it closes the connections: the SDK's shutdown
/// drops messages still queued for a client, so without it the last frames can be lost.
const LINGER: Duration = Duration::from_millis(250);

/// The WebSocket server could not start.
#[derive(Debug, thiserror::Error)]
#[error("live view: could not serve on {LIVE_HOST}:{port}: {cause}")]
pub struct LiveError {
    port: u16,
    cause: foxglove::FoxgloveError,
}

/// A Foxglove WebSocket server showing one scene. Cheap to share (`&self` everywhere);
/// dropping it (or [`LiveView::stop`]) shuts the server down and closes the clients'
/// connections.
pub struct LiveView {
    channels: Mutex<Feed>,
    server: Option<WebSocketServerHandle>,
    // Last: the channels and the server detach from it first.
    _context: Arc<Context>,
}

struct Feed {
    channels: SceneChannels,
    last_time_ns: u64,
}

impl LiveView {
    /// Serves on `LIVE_HOST:port` (0: any free port, see [`Self::port`]).
    pub fn start(port: u16) -> Result<Self, LiveError> {
        let context = Context::new();
        let channels = SceneChannels::new(&context);
        let server = WebSocketServer::new()
            .name("mamic")
            .context(&context)
            .bind(LIVE_HOST, port)
            .start_blocking()
            .map_err(|cause| LiveError { port, cause })?;
        Ok(Self {
            channels: Mutex::new(Feed {
                channels,
                last_time_ns: 0,
            }),
            server: Some(server),
            _context: context,
        })
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, |s| s.port())
    }

    /// `ws://127.0.0.1:<port>`, what Foxglove's *Open connection* asks for.
    pub fn url(&self) -> String {
        format!("ws://{LIVE_HOST}:{}", self.port())
    }

    /// Whether a client is subscribed to the scene.
    pub fn is_watched(&self) -> bool {
        self.feed().channels.has_receivers()
    }

    /// Waits until a client subscribes, or `timeout` passes (`None`: forever). Returns
    /// whether one did.
    pub fn wait_for_viewer(&self, timeout: Option<Duration>) -> bool {
        let start = Instant::now();
        while !self.is_watched() {
            if timeout.is_some_and(|t| start.elapsed() >= t) {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        true
    }

    /// Sends `snapshot` to the subscribed clients, stamped now; does nothing (not even the
    /// encoding) when nobody watches. An invalid snapshot is not sent and says why.
    pub fn show(&self, snapshot: &SceneSnapshot) -> Result<(), String> {
        let mut feed = self.feed();
        if !feed.channels.has_receivers() {
            return Ok(());
        }
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        // Never backwards, whatever the wall clock does: clients order messages by time.
        let time_ns = now.max(feed.last_time_ns);
        feed.last_time_ns = time_ns;
        feed.channels.log(snapshot, time_ns)
    }

    /// Shuts the server down, waiting until every client connection is closed (after a
    /// moment's linger, so that the frames just sent reach them).
    pub fn stop(mut self) {
        self.shut_down();
    }

    fn shut_down(&mut self) {
        if let Some(server) = self.server.take() {
            if server.client_count() > 0 {
                std::thread::sleep(LINGER);
            }
            server.stop().wait_blocking();
        }
    }

    fn feed(&self) -> std::sync::MutexGuard<'_, Feed> {
        self.channels
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.shut_down();
    }
}
