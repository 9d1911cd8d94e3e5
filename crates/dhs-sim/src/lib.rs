//! `dhs-sim`: the thermo-hydraulic plant simulator of a district heating network and the
//! multilevel pseudo-random (MPRBS) identification data set.
//!
//! It will hold (issue "dhs-sim"): loop hydraulics with Darcy-Weisbach friction, finite-volume
//! pipes with ground losses, substations with local flow controllers and valve limits, the
//! heating station, snapshot/restore of the state, and MPRBS input generation. It builds on
//! `dhs-graph` and never depends on the learning or control crates.
