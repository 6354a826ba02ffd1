//! qsac-circuits
