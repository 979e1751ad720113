//! Views of a finished run: the paper's figures (PNG and SVG), the
//! self-contained HTML viewer and the MCAP export for Foxglove. Everything
//! here reads the engine's trace and summary (`swarm_sim::trace`,
//! `swarm_sim::report`); nothing here runs a simulation.

pub mod figures;
pub mod mcap_export;
pub mod viewer;
