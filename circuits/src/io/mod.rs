//! Circuits in and out of text: the JSON circuit file the CLI reads ([`json`]) and OpenQASM
//! 2.0 export and import ([`qasm`]). Reads and writes the [`crate::ir`] only.

pub mod json;
pub mod qasm;
