//! doe (see the README and docs/design.md).
