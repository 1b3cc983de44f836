//! `--live`: the scene served to Foxglove over its WebSocket protocol while a command runs.
use anyhow::Result;
use clap::Args;
use mamic_io::live::{LiveView, DEFAULT_LIVE_PORT};
use mamic_sim::snapshot::SceneSnapshot;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Args, Clone)]
pub(crate) struct LiveArgs {
    /// Serve the scene live on 127.0.0.1 over Foxglove's WebSocket protocol (in Foxglove:
    /// Open connection > Foxglove WebSocket, then a 3D panel).
    #[arg(long)]
    pub live: bool,
    /// Port of the live view (0: any free port; the one chosen is printed).
    #[arg(long, value_name = "PORT", default_value_t = DEFAULT_LIVE_PORT, requires = "live")]
    pub live_port: u16,
}

impl LiveArgs {
    /// Starts the live view if `--live` was given, printing where to connect.
    pub(crate) fn start(&self) -> Result<Option<Arc<LiveView>>> {
        if !self.live {
            return Ok(None);
        }
        let view = LiveView::start(self.live_port)?;
        // Tests and scripts read the URL from this line.
        println!(
            "live view: {} (in Foxglove: Open connection > Foxglove WebSocket)",
            view.url()
        );
        Ok(Some(Arc::new(view)))
    }
}

/// Shows one snapshot; a frame the view refuses (a non-finite number) is reported once.
pub(crate) fn show(view: &LiveView, snapshot: &SceneSnapshot, warned: &mut bool) {
    if let Err(what) = view.show(snapshot) {
        if !*warned {
            eprintln!("live view: a frame was not sent: {what}");
            *warned = true;
        }
    }
}

/// Plays `frames` to the view at their own pace (their `time` stamps), once a viewer is
/// subscribed.
pub(crate) fn play(view: &LiveView, frames: &[SceneSnapshot]) {
    println!("live view: waiting for a viewer to subscribe (Ctrl-C to stop)");
    view.wait_for_viewer(None);
    let (start, first_time) = (Instant::now(), frames.first().map_or(0.0, |f| f.time));
    let mut warned = false;
    for frame in frames {
        let due = Duration::from_secs_f64((frame.time - first_time).max(0.0));
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        show(view, frame, &mut warned);
    }
    println!("live view: played {} frames", frames.len());
}

/// Shuts the view down once nothing else holds it (its clients see the connection close).
pub(crate) fn stop(view: Option<Arc<LiveView>>) {
    if let Some(view) = view.and_then(Arc::into_inner) {
        view.stop();
    }
}
