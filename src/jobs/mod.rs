//! jobs (see the README and docs/design.md).
