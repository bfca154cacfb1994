//! End-to-end tests of the ganglion binaries.
