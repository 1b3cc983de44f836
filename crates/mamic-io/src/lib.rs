//! mamic-io: drawing and writing the world's plain data.
//!
//! mamic-sim emits plain data (scene snapshots, trajectories); this crate turns it into
//! files a person or another tool opens:
//!
//! - [`render`]: a headless software renderer, snapshots to PNG frames and GIF episodes;
//! - [`record`]: episodes as MCAP files in Foxglove's scene schemas (the 3-D panel);
//! - [`demo_io`]: state-only demonstrations as MCAP, written and read back bit for bit.
//!
//! Every file is written atomically. It depends on mamic-sim's data types, never the
//! other way: an env-only user (or the Python environments) does not compile it unless
//! it draws or writes. It needs no libtorch.
pub mod demo_io;
pub mod record;
pub mod render;

pub use demo_io::{read_demos, write_demos};
pub use record::{EpisodeRecorder, RecordError};
pub use render::{write_gif, write_png, RenderOptions};
