//! Holds the cross-crate integration tests in `tests/`; no library code.
