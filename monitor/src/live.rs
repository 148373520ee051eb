//! Watching a running loop: the join of its four streams, the peers' liveness, the live Foxglove
//! view the recorder thread ([`crate::recording::tap`]) feeds, and the terminal panel. Uses the shared layer only, never [`crate::study`].

pub mod join;
pub mod live_view;
pub mod liveness;
pub mod panel;
