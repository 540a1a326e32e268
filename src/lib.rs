//! Test-only root package: the end-to-end tests live in `tests/`.
