//! Watching a running loop: the join of its four streams, the peers' liveness, the recorder
//! thread and the live Foxglove view it feeds, and the terminal panel. Uses the shared layer only, never [`crate::study`].

pub mod join;
pub mod live_view;
pub mod liveness;
pub mod panel;
pub mod tap;
