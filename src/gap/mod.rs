//! gap (see the README and docs/design.md).
