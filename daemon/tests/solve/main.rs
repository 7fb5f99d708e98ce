//! `starfix solve` end to end on recordings made by the shared test rig
//! (`starfix-testkit`): configuration errors, the leap second, campaign scale, geodetic
//! output with a gravity model.

mod support;

mod cli;
mod geodetic;
mod leap;
mod scale;
