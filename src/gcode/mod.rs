//! Marlin G-code: the writer (lead) and the reader [`parse`] (helper "check").

pub mod parse;
