//! `lab-native`'s command line end to end, one test binary (issue 16: one binary per theme, each
//! module a former `native/tests/*.rs` file): every test runs the built binary
//! (`CARGO_BIN_EXE_lab-native`) on scratch files — `params`/`simulate`/`collect`, `swingup`, the DeLaN
//! subcommands, `table1 --quick`, and the regression tests of hostile command lines.

mod bad_input_cli;
mod cli_plants;
mod cli_swingup;
mod delan_cli;
mod table1;
