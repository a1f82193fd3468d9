//! Many trains on a line network: the network as a graph, routes as track profiles, and
//! (later) the multi-train simulation.

pub mod graph;
pub mod legs;
pub mod sim;
