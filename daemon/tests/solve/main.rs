//! `starfix solve` end to end on recordings made by the shared test rig
//! (`starfix-testkit`): configuration errors, the leap second, campaign scale.

mod support;

mod cli;
mod leap;
mod scale;
