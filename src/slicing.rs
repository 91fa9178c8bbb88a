//! slicing
