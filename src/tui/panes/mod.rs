//! The five panes. Each renders from `&State` into its area and adapts to the
//! space it gets (side by side when wide, stacked or trimmed when narrow),
//! never panicking at any size.

pub mod encoders;
pub mod friction;
pub mod gains;
pub mod strike;
pub mod vision;
