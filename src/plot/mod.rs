//! plot (see the README and docs/design.md).
