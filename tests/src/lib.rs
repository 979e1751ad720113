//! Cross-crate test helpers live in the test files.
