//! mamic-io: drawing and writing the world's plain data.
//!
//! mamic-sim emits plain data (scene snapshots, trajectories); this crate turns it into
//! files a person or another tool opens:
//!
//! - [`render`]: a headless software renderer, snapshots to PNG frames and GIF episodes;
//! - [`record`]: episodes as MCAP files of Foxglove's scene messages (the 3-D panel),
//!   through the Foxglove SDK;
//! - `live` (feature `live`): the same messages served live over Foxglove's WebSocket
//!   protocol on localhost;
//! - [`demo_io`]: state-only demonstrations as MCAP, written and read back bit for bit;
//! - [`goal_plot`]: a curriculum's desired, achieved and generated goals over the table
//!   (top and side views), per epoch and as an animation;
//! - [`signal_plot`]: signals over time in a grid of line plots with marked steps (the
//!   sub-goal extraction's Fig. 4).
//!
//! Every file is written atomically. It depends on mamic-sim's data types, never the
//! other way: an env-only user (or the Python environments) does not compile it unless
//! it draws or writes. It needs no libtorch.
pub mod demo_io;
pub mod goal_plot;
#[cfg(feature = "live")]
pub mod live;
mod mcap_file;
pub mod record;
pub mod render;
mod scene_messages;
pub mod signal_plot;

pub use demo_io::{read_demos, write_demos};
#[cfg(feature = "live")]
pub use live::{LiveError, LiveView};
pub use record::{EpisodeRecorder, RecordError};
pub use render::{
    write_gif, write_gif_images, write_png, write_png_image, RenderOptions, RgbImage,
};
