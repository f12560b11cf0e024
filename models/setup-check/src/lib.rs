//! Build-time check only; see build.rs.
