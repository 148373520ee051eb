//! Watching a running loop: the join of its four streams, the peers' liveness, the recorder
//! thread and the live Foxglove view it feeds, the terminal panel, and the sink that turns
//! joined cycles into the report. Uses the shared layer only, never [`crate::study`].

pub mod join;
pub mod live_view;
pub mod liveness;
pub mod panel;
pub mod sink;
pub mod tap;
